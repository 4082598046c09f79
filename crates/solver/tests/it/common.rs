//! Test problems shared by the solver's integration tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use sbcd_solver::{KnotDerivatives, Problem};

/// The required [`Problem`] methods of a test wrapper `struct W(Inner, …)`,
/// each handed to `self.0` (`Inner` its type), so that a wrapper writes only
/// the provided methods it changes (`Inner; but linearize`: all but
/// `linearize`, which the wrapper writes).
// Not every test binary that includes this module wraps a problem.
#[allow(unused_macros)]
macro_rules! delegate_problem {
    ($inner:ty) => {
        crate::common::delegate_problem!($inner; but linearize);
        fn linearize(
            &self,
            k: usize,
            x: &nalgebra::DVector<f64>,
            u: &nalgebra::DVector<f64>,
            d: &mut Self::KnotData,
            out: &mut sbcd_solver::KnotDerivatives,
        ) {
            self.0.linearize(k, x, u, d, out)
        }
    };
    ($inner:ty; but linearize) => {
        type KnotData = <$inner as sbcd_solver::Problem>::KnotData;
        fn horizon(&self) -> usize {
            self.0.horizon()
        }
        fn state_size(&self) -> usize {
            self.0.state_size()
        }
        fn tangent_size(&self) -> usize {
            self.0.tangent_size()
        }
        fn input_size(&self) -> usize {
            self.0.input_size()
        }
        fn num_constraints(&self, k: usize) -> usize {
            self.0.num_constraints(k)
        }
        fn create_knot_data(&self, k: usize) -> Self::KnotData {
            self.0.create_knot_data(k)
        }
        fn integrate(
            &self,
            x: &nalgebra::DVector<f64>,
            dx: &nalgebra::DVector<f64>,
            out: &mut nalgebra::DVector<f64>,
        ) {
            self.0.integrate(x, dx, out)
        }
        fn difference(
            &self,
            x0: &nalgebra::DVector<f64>,
            x1: &nalgebra::DVector<f64>,
            out: &mut nalgebra::DVector<f64>,
        ) {
            self.0.difference(x0, x1, out)
        }
        fn step(
            &self,
            k: usize,
            x: &nalgebra::DVector<f64>,
            u: &nalgebra::DVector<f64>,
            d: &mut Self::KnotData,
            x_next: &mut nalgebra::DVector<f64>,
        ) {
            self.0.step(k, x, u, d, x_next)
        }
        fn cost(
            &self,
            k: usize,
            x: &nalgebra::DVector<f64>,
            u: &nalgebra::DVector<f64>,
            d: &mut Self::KnotData,
        ) -> f64 {
            self.0.cost(k, x, u, d)
        }
        fn constraints(
            &self,
            k: usize,
            x: &nalgebra::DVector<f64>,
            u: &nalgebra::DVector<f64>,
            d: &mut Self::KnotData,
            g: &mut nalgebra::DVector<f64>,
        ) {
            self.0.constraints(k, x, u, d, g)
        }
    };
}
#[allow(unused_imports)]
pub(crate) use delegate_problem;

/// A double integrator `p' = p + dt v`, `v' = v + dt u` driven from rest at
/// 0 to rest at `target`, with the input boxed `|u| ≤ u_max` (two rows per
/// running knot, none at the terminal knot). The target is far enough that
/// the unconstrained optimum violates the box, so the box is active.
#[derive(Debug, Clone, Copy)]
pub struct BoxedDoubleIntegrator {
    pub horizon: usize,
    pub dt: f64,
    pub target: f64,
    pub input_weight: f64,
    pub terminal_weight: f64,
    pub u_max: f64,
    /// The upper bounds `u_max − u ≥ 0` are late rows ([`Problem::late_constraint_row`]).
    pub late_upper_bounds: bool,
}

impl BoxedDoubleIntegrator {
    pub fn standard() -> Self {
        Self {
            horizon: 20,
            dt: 0.1,
            target: 2.0,
            input_weight: 0.01,
            terminal_weight: 100.0,
            u_max: 1.5,
            late_upper_bounds: false,
        }
    }

    /// Zero initial state; the guess holds `x_0` with inputs `u_guess`.
    pub fn guess(&self, u_guess: f64) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
        (
            vec![DVector::zeros(2); self.horizon + 1],
            vec![DVector::from_element(1, u_guess); self.horizon],
        )
    }

    /// Terminal state reached from rest at 0 with `inputs`.
    pub fn simulate(&self, inputs: &[f64]) -> (f64, f64) {
        let (mut p, mut v) = (0.0, 0.0);
        for &u in inputs {
            p += self.dt * v;
            v += self.dt * u;
        }
        (p, v)
    }

    /// The problem's cost (no barrier) of `inputs` from rest at 0.
    pub fn input_cost(&self, inputs: &[f64]) -> f64 {
        let (p, v) = self.simulate(inputs);
        0.5 * self.terminal_weight * ((p - self.target).powi(2) + v * v)
            + inputs
                .iter()
                .map(|u| 0.5 * self.input_weight * u * u)
                .sum::<f64>()
    }

    /// The barrier-free objective as a quadratic `½ uᵀ H u + cᵀ u` in the
    /// inputs (states eliminated: `p_N = Σ a_k u_k`, `v_N = Σ b_k u_k`).
    pub fn input_quadratic(&self) -> (DMatrix<f64>, DVector<f64>) {
        let n = self.horizon;
        let a: Vec<f64> = (0..n)
            .map(|k| self.dt * self.dt * (n - 1 - k) as f64)
            .collect();
        let b = self.dt;
        let mut h = DMatrix::zeros(n, n);
        let mut c = DVector::zeros(n);
        for i in 0..n {
            for j in 0..n {
                h[(i, j)] = self.terminal_weight * (a[i] * a[j] + b * b);
            }
            h[(i, i)] += self.input_weight;
            c[i] = -self.terminal_weight * self.target * a[i];
        }
        (h, c)
    }
}

impl Problem for BoxedDoubleIntegrator {
    type KnotData = ();
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn state_size(&self) -> usize {
        2
    }
    fn tangent_size(&self) -> usize {
        2
    }
    fn input_size(&self) -> usize {
        1
    }
    fn num_constraints(&self, knot: usize) -> usize {
        if knot < self.horizon { 2 } else { 0 }
    }
    fn create_knot_data(&self, _knot: usize) {}
    fn late_constraint_row(&self, _knot: usize, row: usize) -> bool {
        self.late_upper_bounds && row == 0
    }
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x);
        *out += dx;
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x1);
        *out -= x0;
    }
    fn step(
        &self,
        _k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _d: &mut (),
        x_next: &mut DVector<f64>,
    ) {
        x_next[0] = x[0] + self.dt * x[1];
        x_next[1] = x[1] + self.dt * u[0];
    }
    fn cost(&self, k: usize, x: &DVector<f64>, u: &DVector<f64>, _d: &mut ()) -> f64 {
        if k < self.horizon {
            0.5 * self.input_weight * u[0] * u[0]
        } else {
            let e = x[0] - self.target;
            0.5 * self.terminal_weight * (e * e + x[1] * x[1])
        }
    }
    fn constraints(
        &self,
        _k: usize,
        _x: &DVector<f64>,
        u: &DVector<f64>,
        _d: &mut (),
        g: &mut DVector<f64>,
    ) {
        g[0] = self.u_max - u[0];
        g[1] = self.u_max + u[0];
    }
    fn linearize(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut (),
        out: &mut KnotDerivatives,
    ) {
        out.cost_xx.as_mut_slice().fill(0.0);
        out.cost_x.as_mut_slice().fill(0.0);
        if k < self.horizon {
            out.fx.fill_with_identity();
            out.fx[(0, 1)] = self.dt;
            out.fu[(0, 0)] = 0.0;
            out.fu[(1, 0)] = self.dt;
            out.cost_u[0] = self.input_weight * u[0];
            out.cost_uu[(0, 0)] = self.input_weight;
            out.cost_ux.as_mut_slice().fill(0.0);
            self.constraints(k, x, u, d, &mut out.constraint);
            out.constraint_x.as_mut_slice().fill(0.0);
            out.constraint_u[(0, 0)] = -1.0;
            out.constraint_u[(1, 0)] = 1.0;
        } else {
            out.cost_x[0] = self.terminal_weight * (x[0] - self.target);
            out.cost_x[1] = self.terminal_weight * x[1];
            out.cost_xx[(0, 0)] = self.terminal_weight;
            out.cost_xx[(1, 1)] = self.terminal_weight;
        }
    }
}

/// The relaxed-barrier objective of [`BoxedDoubleIntegrator`] as a function
/// of the inputs alone (states eliminated by simulation), minimised by a
/// damped dense Newton method: an optimum computed independently of the
/// solver. Dynamics and constraints are linear, so the objective is convex
/// and the Newton Hessian exact.
pub fn dense_barrier_optimum(p: &BoxedDoubleIntegrator, weight: f64, threshold: f64) -> Vec<f64> {
    let n = p.horizon;
    let barrier = sbcd_solver::RelaxedLogBarrier::new(weight, threshold);
    let (h, c) = p.input_quadratic();
    let objective = |u: &[f64]| -> f64 {
        p.input_cost(u)
            + u.iter()
                .map(|ui| barrier.value(p.u_max - ui) + barrier.value(p.u_max + ui))
                .sum::<f64>()
    };
    let mut u = vec![0.0; n];
    for _ in 0..200 {
        let mut grad = &h * DVector::from_column_slice(&u) + &c;
        let mut hess = h.clone();
        for i in 0..n {
            grad[i] += -barrier.first_derivative(p.u_max - u[i])
                + barrier.first_derivative(p.u_max + u[i]);
            hess[(i, i)] += barrier.second_derivative(p.u_max - u[i])
                + barrier.second_derivative(p.u_max + u[i]);
        }
        if grad.amax() < 1e-13 {
            break;
        }
        let step = hess
            .lu()
            .solve(&(-grad))
            .expect("positive definite Hessian");
        let j0 = objective(&u);
        let mut t = 1.0;
        loop {
            let trial: Vec<f64> = u
                .iter()
                .zip(step.iter())
                .map(|(ui, si)| ui + t * si)
                .collect();
            if objective(&trial) <= j0 || t < 1e-12 {
                u = trial;
                break;
            }
            t *= 0.5;
        }
    }
    u
}

/// A scalar system `x_{k+1} = carry·x_k + f(u_k)` (NaN where `f`
/// "overflows") with cost `Σ ½ w_u u_k² + ½ w_T (x_N − target)²`: small
/// problems for the line search and its corrections.
#[derive(Clone, Copy)]
pub struct ScalarProblem {
    pub horizon: usize,
    /// 1: `x` carries over; 0: `x_{k+1} = f(u_k)`.
    pub carry: f64,
    /// The input's effect and its derivative.
    pub f: fn(f64) -> f64,
    pub df: fn(f64) -> f64,
    pub input_weight: f64,
    pub terminal_weight: f64,
    pub target: f64,
}

/// `x₁ = u³` with cost `½(x₁ − 1)² + ½·10⁻³u²`, and a transition that
/// "overflows" (returns NaN) when `|x₁| > 100`, as cosh does in a stiff
/// problem. From u = 0.1 the Gauss-Newton step overshoots to u ≈ 33.
pub const OVERFLOWING: ScalarProblem = ScalarProblem {
    horizon: 1,
    carry: 0.0,
    f: |u| {
        let v = u.powi(3);
        if v.abs() > 100.0 { f64::NAN } else { v }
    },
    df: |u| 3.0 * u * u,
    input_weight: 1e-3,
    terminal_weight: 1.0,
    target: 1.0,
};

/// `x₁ = sin u` aimed at the unreachable 2: the optimum keeps a residual of
/// about 1, whose curvature (`−(sin u − 2) sin u ≈ 1`) Gauss-Newton leaves
/// out while its own (`cos² u`) vanishes there, so its model overrates
/// steps near the optimum.
pub const UNREACHABLE_SINE: ScalarProblem = ScalarProblem {
    f: f64::sin,
    df: f64::cos,
    target: 2.0,
    ..OVERFLOWING
};

impl Problem for ScalarProblem {
    type KnotData = ();
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn state_size(&self) -> usize {
        1
    }
    fn tangent_size(&self) -> usize {
        1
    }
    fn input_size(&self) -> usize {
        1
    }
    fn num_constraints(&self, _: usize) -> usize {
        0
    }
    fn create_knot_data(&self, _: usize) {}
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = x[0] + dx[0];
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = x1[0] - x0[0];
    }
    fn step(
        &self,
        _: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _: &mut (),
        xn: &mut DVector<f64>,
    ) {
        xn[0] = self.carry * x[0] + (self.f)(u[0]);
    }
    fn cost(&self, k: usize, x: &DVector<f64>, u: &DVector<f64>, _: &mut ()) -> f64 {
        if k < self.horizon {
            0.5 * self.input_weight * u[0] * u[0]
        } else {
            0.5 * self.terminal_weight * (x[0] - self.target).powi(2)
        }
    }
    fn constraints(
        &self,
        _: usize,
        _: &DVector<f64>,
        _: &DVector<f64>,
        _: &mut (),
        _: &mut DVector<f64>,
    ) {
    }
    fn linearize(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _: &mut (),
        out: &mut KnotDerivatives,
    ) {
        out.cost_x[0] = 0.0;
        out.cost_xx[(0, 0)] = 0.0;
        if k < self.horizon {
            out.fx[(0, 0)] = self.carry;
            out.fu[(0, 0)] = (self.df)(u[0]);
            out.cost_u[0] = self.input_weight * u[0];
            out.cost_uu[(0, 0)] = self.input_weight;
            out.cost_ux[(0, 0)] = 0.0;
        } else {
            out.cost_x[0] = self.terminal_weight * (x[0] - self.target);
            out.cost_xx[(0, 0)] = self.terminal_weight;
        }
    }
}

/// The constrained optimum of [`BoxedDoubleIntegrator`] (`min J` subject to
/// `|u_k| ≤ u_max`, no barrier), by a primal active-set method on the
/// inputs: the objective is a convex quadratic `½ uᵀ H u + cᵀ u`, so each
/// working set's optimum solves a linear system, and the loop ends when
/// every free input is inside the box and every bound's multiplier has the
/// right sign. An oracle independent of the solver and of any barrier.
pub fn box_constrained_optimum(p: &BoxedDoubleIntegrator) -> Vec<f64> {
    let n = p.horizon;
    let (h, c) = p.input_quadratic();
    // bound[i]: None (free) or Some(±u_max).
    let mut bound: Vec<Option<f64>> = vec![None; n];
    for _ in 0..4 * n {
        let free: Vec<usize> = (0..n).filter(|&i| bound[i].is_none()).collect();
        let mut u = DVector::from_iterator(n, bound.iter().map(|b| b.unwrap_or(0.0)));
        if !free.is_empty() {
            let hf = DMatrix::from_fn(free.len(), free.len(), |r, q| h[(free[r], free[q])]);
            let rhs = DVector::from_fn(free.len(), |r, _| {
                let i = free[r];
                -c[i]
                    - (0..n)
                        .filter(|j| bound[*j].is_some())
                        .map(|j| h[(i, j)] * u[j])
                        .sum::<f64>()
            });
            let uf = hf.cholesky().expect("positive definite").solve(&rhs);
            for (r, &i) in free.iter().enumerate() {
                u[i] = uf[r];
            }
        }
        // The most violated free input joins its bound.
        if let Some((i, v)) = free
            .iter()
            .map(|&i| (i, u[i].abs() - p.u_max))
            .filter(|(_, v)| *v > 1e-12)
            .max_by(|x, y| x.1.total_cmp(&y.1))
        {
            let _ = v;
            bound[i] = Some(p.u_max.copysign(u[i]));
            continue;
        }
        // A bound whose multiplier has the wrong sign is released.
        let gradient = &h * &u + &c;
        let wrong = (0..n)
            .filter_map(|i| bound[i].map(|b| (i, gradient[i] * b.signum())))
            .filter(|(_, m)| *m > 1e-12)
            .max_by(|x, y| x.1.total_cmp(&y.1));
        match wrong {
            Some((i, _)) => bound[i] = None,
            None => return u.iter().copied().collect(),
        }
    }
    panic!("the active-set method did not settle");
}

/// Asserts that every input's first entry is within `tolerance` of `expected`.
pub fn assert_inputs_near(inputs: &[DVector<f64>], expected: &[f64], tolerance: f64) {
    assert_eq!(inputs.len(), expected.len());
    for (k, (u, e)) in inputs.iter().zip(expected).enumerate() {
        assert!((u[0] - e).abs() < tolerance, "u[{k}] = {} vs {e}", u[0]);
    }
}
