//! Second-order optimality of a point: whether a solution is a strict local
//! minimum of the horizon's problem, checked with the exact Hessians that
//! the solver's Gauss-Newton model leaves out.
//!
//! With `φ_k = ℓ_k + w_b Σ_i B(g_k,i)` (the barrier at the final weight), a
//! point with zero gaps is a KKT point of the problem when the Lagrangian
//!
//! ```text
//! 𝓛 = Σ_{k<N} [ φ_k(x_k, u_k) + λ_{k+1}ᵀ (f_k(x_k, u_k) ⊖ x_{k+1}) ] + φ_N(x_N)
//! ```
//!
//! is stationary, and a strict local minimum when, besides, the Hessian of
//! `𝓛` is positive definite on the directions that keep the linearised
//! dynamics, `δx_0 = 0`, `δx_{k+1} = F_x δx_k + F_u δu_k` (the second-order
//! sufficient condition; Nocedal & Wright, Numerical Optimization, Theorem
//! 12.6). That Hessian is block diagonal over the knots,
//! `H_k = ∇²_{(x,u)} [φ_k + λ_{k+1}ᵀ (f_k ⊖ x_{k+1})]`, and it is positive
//! definite on those directions exactly when the Riccati recursion with the
//! blocks `H_k` finds every `Q_uu,k` positive definite (the recursion is a
//! block elimination of the reduced Hessian, whose pivots the `Q_uu,k` are).
//!
//! The blocks come from central differences of the analytic gradient
//! `∇φ_k + G_kᵀ λ_{k+1}`, with steps [`DIFFERENCE_STEP`] along the tangent
//! coordinates of `x_k` and the entries of `u_k`, symmetrised. Here
//! `G_k = D_k F_k` and `D_k` is the derivative of `y ↦ y ⊖ x_{k+1}` at
//! `y = f_k(x_k, u_k)`: the identity at a gap-free point, but its change
//! between the difference points is the manifold's share of the curvature
//! (for a rotation, half the cross product of the rotation's Jacobian with
//! itself), so it is differenced too rather than assumed.
//!
//! The barrier's share is split by the product rule,
//! `∇²(w B(g)) = w B″ ∇g ∇gᵀ + w B′ ∇²g`: the first term is added as it
//! stands, and only the second is differenced, with the multipliers
//! `w B′(g)` held at the point's. Differencing `w B′(g)` itself would not
//! do near the interior-point optimum, where an active row's `g` is ~1e-10
//! and a step of [`DIFFERENCE_STEP`] crosses its threshold.
//!
//! The costates are the Gauss-Newton recursion's
//! `λ_k = Q_x − Q_uxᵀ Q_uu⁻¹ Q_u` (with the gap term `V_xx f̄` as in the
//! solver), which relies on stationarity in `u`: the plain adjoint
//! `λ_k = ∇_x φ_k + F_xᵀ λ_{k+1}` multiplies any residual by `F_xᵀ` per
//! knot, which on unstable dynamics (a walk's stance phases) grows without
//! bound (to 1e32 over the seed walk's 24 intervals).
//!
//! The check allocates and evaluates the problem `2 (n_dx + n_u)` times per
//! knot: it is a diagnostic, not part of a solve.

use nalgebra::{DMatrix, DVector};

use crate::barrier::RelaxedLogBarrier;
use crate::problem::{KnotDerivatives, Problem};
use crate::settings::Settings;
use crate::solver::{check_problem, check_sequences};
use crate::status::SolverError;

/// Step of the central differences, relative to `max(1, |entry|)` for the
/// inputs and absolute along the state's tangent coordinates. The seed
/// walk's smallest eigenvalues agree to three digits for steps from 1e-7
/// to 1e-4.
pub const DIFFERENCE_STEP: f64 = 1e-6;

/// Curvature figures of one running knot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnotCurvature {
    /// Smallest eigenvalue of `Q_uu,k` in the Riccati recursion with the
    /// exact blocks: all positive at a strict local minimum.
    pub min_eigenvalue: f64,
    /// The same with the solver's Gauss-Newton blocks (positive wherever
    /// the solver's factorisation succeeds without regularisation).
    pub min_eigenvalue_gauss_newton: f64,
    /// Smallest eigenvalue of the knot's own exact input block `H_uu,k`,
    /// before the cost-to-go adds `F_uᵀ V_xx F_u`: may well be negative at
    /// a minimum.
    pub min_eigenvalue_knot_block: f64,
    /// Largest entry of `|H_k − H_k^GN|`: the curvature the Gauss-Newton
    /// model leaves out at this knot.
    pub curvature_left_out: f64,
}

/// What [`second_order_check`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct SecondOrderReport {
    /// One entry per running knot `0 … N−1`.
    pub knots: Vec<KnotCurvature>,
    /// Largest gap `‖f_k(x_k, u_k) ⊖ x_{k+1}‖∞` at the point: the check
    /// speaks of a KKT point only when this is ≈ 0.
    pub max_gap: f64,
    /// `Σ_k Q_uᵀ Q_uu⁻¹ Q_u` with the Gauss-Newton blocks, twice the cost
    /// decrease a Newton step would predict: ≈ 0 at a stationary point.
    pub stationarity: f64,
    /// Largest costate entry `‖λ_k‖∞`.
    pub max_costate: f64,
}

impl SecondOrderReport {
    /// The knot and value of the smallest exact `Q_uu` eigenvalue.
    pub fn min_eigenvalue(&self) -> (usize, f64) {
        Self::smallest(self.knots.iter().map(|k| k.min_eigenvalue))
    }

    /// The knot and value of the smallest Gauss-Newton `Q_uu` eigenvalue.
    pub fn min_eigenvalue_gauss_newton(&self) -> (usize, f64) {
        Self::smallest(self.knots.iter().map(|k| k.min_eigenvalue_gauss_newton))
    }

    /// The largest entry of `|H_k − H_k^GN|` over the knots: the most
    /// curvature the Gauss-Newton model leaves out anywhere.
    pub fn max_curvature_left_out(&self) -> f64 {
        self.knots
            .iter()
            .map(|k| k.curvature_left_out)
            .fold(0.0, f64::max)
    }

    /// Whether every exact `Q_uu,k` is positive definite: with zero gaps
    /// and stationarity, the point is a strict local minimum.
    pub fn positive_definite(&self) -> bool {
        self.knots
            .iter()
            .all(|k| k.min_eigenvalue.is_finite() && k.min_eigenvalue > 0.0)
    }

    fn smallest(values: impl Iterator<Item = f64>) -> (usize, f64) {
        values
            .enumerate()
            // NaN (a singular pivot) counts as the smallest.
            .fold((0, f64::INFINITY), |(kb, vb), (k, v)| {
                if v.is_nan() || v < vb {
                    (k, v)
                } else {
                    (kb, vb)
                }
            })
    }
}

/// A knot's first and Gauss-Newton second derivatives, barrier included,
/// and the barrier's own share of the Hessian.
struct KnotModel {
    gradient_x: DVector<f64>,
    gradient_u: DVector<f64>,
    fx: DMatrix<f64>,
    fu: DMatrix<f64>,
    hxx: DMatrix<f64>,
    huu: DMatrix<f64>,
    hux: DMatrix<f64>,
    /// The barrier's multipliers `w B′(g_i)` at the point.
    multipliers: Vec<f64>,
    /// `Σ_i w B″(g_i) ∇g_i ∇g_iᵀ` over `(x, u)`.
    barrier_hessian: DMatrix<f64>,
}

/// The derivatives of knot `knot` at `(x, u)`, in freshly allocated buffers.
fn linearized<P: Problem>(
    problem: &P,
    knot: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
    data: &mut P::KnotData,
) -> KnotDerivatives {
    let mut d = KnotDerivatives::zeros(
        problem.tangent_size(),
        problem.input_size(),
        problem.num_constraints(knot),
    );
    problem.linearize(knot, x, u, data, &mut d);
    d
}

/// Evaluates a knot's derivatives with the barrier terms of the solver's
/// model (dense: the check's speed does not matter).
fn knot_model<P: Problem>(
    problem: &P,
    knot: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
    data: &mut P::KnotData,
    barrier: RelaxedLogBarrier,
) -> KnotModel {
    let d = linearized(problem, knot, x, u, data);
    let (ndx, nu, nc) = (d.cost_x.len(), d.cost_u.len(), d.constraint.len());
    let slope: Vec<f64> = d
        .constraint
        .iter()
        .map(|&g| barrier.first_derivative(g))
        .collect();
    let curvature = DMatrix::from_diagonal(&DVector::from_iterator(
        nc,
        d.constraint.iter().map(|&g| barrier.second_derivative(g)),
    ));
    let s = DVector::from_column_slice(&slope);
    let (gx, gu) = (&d.constraint_x, &d.constraint_u);
    let mut jacobian = DMatrix::zeros(nc, ndx + nu);
    jacobian.columns_mut(0, ndx).copy_from(gx);
    jacobian.columns_mut(ndx, nu).copy_from(gu);
    let barrier_hessian = jacobian.transpose() * &curvature * &jacobian;
    let mut out = d.clone();
    out.cost_x += gx.transpose() * &s;
    out.cost_u += gu.transpose() * &s;
    out.cost_xx += gx.transpose() * &curvature * gx;
    out.cost_uu += gu.transpose() * &curvature * gu;
    out.cost_ux += gu.transpose() * &curvature * gx;
    problem.add_constraint_curvature(knot, x, u, data, &slope, &mut out);
    KnotModel {
        gradient_x: out.cost_x,
        gradient_u: out.cost_u,
        fx: out.fx,
        fu: out.fu,
        hxx: out.cost_xx,
        huu: out.cost_uu,
        hux: out.cost_ux,
        multipliers: slope,
        barrier_hessian,
    }
}

/// `∇ℓ_k + ∇g_kᵀ μ + G_kᵀ λ` at `(x, u)` with the multipliers `μ` held
/// (the base point's), `G_k = D F` with `D` the derivative of
/// `y ↦ y ⊖ x_next` at `y = f_k(x, u)`, by central differences of `⊖`
/// (running knots; the terminal knot has no `λ`).
#[allow(
    clippy::too_many_arguments,
    reason = "the knot's point, its successor and costate, and the held multipliers"
)]
fn lagrangian_gradient<P: Problem>(
    problem: &P,
    knot: usize,
    x: &DVector<f64>,
    u: &DVector<f64>,
    next: Option<(&DVector<f64>, &DVector<f64>)>,
    data: &mut P::KnotData,
    multipliers: &[f64],
) -> DVector<f64> {
    let d = linearized(problem, knot, x, u, data);
    let (ndx, nu) = (d.cost_x.len(), d.cost_u.len());
    let mu = DVector::from_column_slice(multipliers);
    let gradient_x = &d.cost_x + d.constraint_x.transpose() * &mu;
    let gradient_u = &d.cost_u + d.constraint_u.transpose() * &mu;
    let Some((x_next, costate)) = next else {
        return gradient_x;
    };
    // Dᵀλ, column by column of D.
    let mut y = DVector::zeros(problem.state_size());
    problem.step(knot, x, u, data, &mut y);
    let mut dt_lambda = DVector::zeros(ndx);
    let (mut e, mut yp, mut diff) = (
        DVector::zeros(ndx),
        DVector::zeros(y.len()),
        DVector::zeros(ndx),
    );
    let h = DIFFERENCE_STEP;
    for i in 0..ndx {
        let mut column = 0.0;
        for sign in [1.0, -1.0] {
            e.as_mut_slice().fill(0.0);
            e[i] = sign * h;
            problem.integrate(&y, &e, &mut yp);
            problem.difference(x_next, &yp, &mut diff);
            column += sign * costate.dot(&diff);
        }
        dt_lambda[i] = column / (2.0 * h);
    }
    let mut g = DVector::zeros(ndx + nu);
    g.rows_mut(0, ndx)
        .copy_from(&(gradient_x + d.fx.transpose() * &dt_lambda));
    g.rows_mut(ndx, nu)
        .copy_from(&(gradient_u + d.fu.transpose() * &dt_lambda));
    g
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return f64::INFINITY;
    }
    let symmetric = (m + m.transpose()) * 0.5;
    symmetric.symmetric_eigen().eigenvalues.min()
}

/// What eliminating one knot's input leaves: the next `V_xx` and `Q_uu⁻¹`.
struct Elimination {
    vxx: DMatrix<f64>,
    quu_inverse: DMatrix<f64>,
}

/// One step of the Riccati recursion: `Q_uu` from the knot's blocks and
/// `V_xx'`, and the elimination (`None` where `Q_uu` is singular).
fn riccati_step(
    hxx: &DMatrix<f64>,
    huu: &DMatrix<f64>,
    hux: &DMatrix<f64>,
    fx: &DMatrix<f64>,
    fu: &DMatrix<f64>,
    vxx_next: &DMatrix<f64>,
) -> (DMatrix<f64>, Option<Elimination>) {
    let qxx = hxx + fx.transpose() * vxx_next * fx;
    let quu = huu + fu.transpose() * vxx_next * fu;
    let qux = hux + fu.transpose() * vxx_next * fx;
    let elimination = quu.clone().try_inverse().map(|quu_inverse| {
        let vxx = &qxx - qux.transpose() * &quu_inverse * &qux;
        Elimination {
            vxx: (&vxx + vxx.transpose()) * 0.5,
            quu_inverse,
        }
    });
    (quu, elimination)
}

/// Checks the second-order optimality of `(states, inputs)` (see the module
/// docs): exact Hessian blocks by central differences, costates from the
/// Gauss-Newton recursion, and the Riccati recursion with either set of
/// blocks. `settings` gives the barrier (threshold and final weight).
///
/// Errors are for bad input only (an empty horizon or state, sizes,
/// non-finite entries, settings).
pub fn second_order_check<P: Problem>(
    problem: &P,
    settings: &Settings,
    states: &[DVector<f64>],
    inputs: &[DVector<f64>],
) -> Result<SecondOrderReport, SolverError> {
    settings.validate()?;
    check_problem(problem)?;
    let n = problem.horizon();
    let (nx, ndx, nu) = (
        problem.state_size(),
        problem.tangent_size(),
        problem.input_size(),
    );
    check_sequences(states, inputs, n, nx, nu)?;
    let barrier = settings.barrier.last();
    let input_at = |k: usize| &inputs[k.min(n - 1)];
    let mut data: Vec<P::KnotData> = (0..=n).map(|k| problem.create_knot_data(k)).collect();

    // The Gauss-Newton model and the gaps.
    let models: Vec<KnotModel> = (0..=n)
        .map(|k| knot_model(problem, k, &states[k], input_at(k), &mut data[k], barrier))
        .collect();
    let mut gaps = vec![DVector::zeros(ndx); n + 1];
    let mut max_gap: f64 = 0.0;
    let mut y = DVector::zeros(nx);
    for k in 0..n {
        problem.step(k, &states[k], &inputs[k], &mut data[k], &mut y);
        problem.difference(&states[k + 1], &y, &mut gaps[k + 1]);
        max_gap = max_gap.max(gaps[k + 1].amax());
    }

    // Costates and stationarity from the Gauss-Newton recursion.
    let mut costates = vec![DVector::zeros(ndx); n + 1];
    let mut gauss_newton_eigenvalues = vec![f64::NAN; n];
    let mut stationarity = 0.0;
    {
        let mut vxx = models[n].hxx.clone();
        costates[n] = models[n].gradient_x.clone();
        for k in (0..n).rev() {
            let m = &models[k];
            let v = &costates[k + 1] + &vxx * &gaps[k + 1];
            let qx = &m.gradient_x + m.fx.transpose() * &v;
            let qu = &m.gradient_u + m.fu.transpose() * &v;
            let (quu, next) = riccati_step(&m.hxx, &m.huu, &m.hux, &m.fx, &m.fu, &vxx);
            gauss_newton_eigenvalues[k] = min_eigenvalue(&quu);
            let qux = &m.hux + m.fu.transpose() * &vxx * &m.fx;
            match next {
                Some(e) => {
                    let step = &e.quu_inverse * &qu;
                    stationarity += qu.dot(&step);
                    costates[k] = &qx - qux.transpose() * step;
                    vxx = e.vxx;
                }
                None => {
                    stationarity = f64::NAN;
                    costates[k] = qx;
                }
            }
        }
    }
    let max_costate = costates.iter().map(|l| l.amax()).fold(0.0, f64::max);

    // Exact blocks by central differences of the Lagrangian gradient.
    let exact: Vec<DMatrix<f64>> = (0..=n)
        .map(|k| {
            let running = k < n;
            let size = if running { ndx + nu } else { ndx };
            let next = running.then(|| (&states[k + 1], &costates[k + 1]));
            let mut hessian = DMatrix::zeros(size, size);
            let (mut xp, mut e) = (states[k].clone(), DVector::zeros(ndx));
            for j in 0..size {
                let mut up = input_at(k).clone();
                let h = if j < ndx {
                    DIFFERENCE_STEP
                } else {
                    DIFFERENCE_STEP * up[j - ndx].abs().max(1.0)
                };
                for sign in [1.0, -1.0] {
                    if j < ndx {
                        e.as_mut_slice().fill(0.0);
                        e[j] = sign * h;
                        problem.integrate(&states[k], &e, &mut xp);
                    } else {
                        xp.copy_from(&states[k]);
                        up.copy_from(input_at(k));
                        up[j - ndx] += sign * h;
                    }
                    let multipliers = &models[k].multipliers;
                    let g =
                        lagrangian_gradient(problem, k, &xp, &up, next, &mut data[k], multipliers);
                    hessian.column_mut(j).axpy(sign / (2.0 * h), &g, 1.0);
                }
            }
            let barrier_part = models[k].barrier_hessian.view((0, 0), (size, size));
            (&hessian + hessian.transpose()) * 0.5 + barrier_part
        })
        .collect();

    // The Riccati recursion with the exact blocks.
    let mut knots = vec![
        KnotCurvature {
            min_eigenvalue: f64::NAN,
            min_eigenvalue_gauss_newton: f64::NAN,
            min_eigenvalue_knot_block: f64::NAN,
            curvature_left_out: f64::NAN,
        };
        n
    ];
    let mut vxx = Some(exact[n].clone());
    for k in (0..n).rev() {
        let m = &models[k];
        let h = &exact[k];
        let hxx = h.view((0, 0), (ndx, ndx)).into_owned();
        let huu = h.view((ndx, ndx), (nu, nu)).into_owned();
        let hux = h.view((ndx, 0), (nu, ndx)).into_owned();
        let left_out = (&hxx - &m.hxx)
            .amax()
            .max((&huu - &m.huu).amax())
            .max((&hux - &m.hux).amax());
        let mut eigenvalue = f64::NAN;
        if let Some(v) = vxx.take() {
            let (quu, next) = riccati_step(&hxx, &huu, &hux, &m.fx, &m.fu, &v);
            eigenvalue = min_eigenvalue(&quu);
            vxx = next.map(|e| e.vxx);
        }
        knots[k] = KnotCurvature {
            min_eigenvalue: eigenvalue,
            min_eigenvalue_gauss_newton: gauss_newton_eigenvalues[k],
            min_eigenvalue_knot_block: min_eigenvalue(&huu),
            curvature_left_out: left_out,
        };
    }
    Ok(SecondOrderReport {
        knots,
        max_gap,
        stationarity,
        max_costate,
    })
}
