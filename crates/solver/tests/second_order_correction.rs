//! Guards: second-order corrections of the multiple-shooting forward pass
//! let curved dynamics take longer steps. On a scalar system whose step
//! `x' = x + u + c u²` bends away from its linearisation, the solve with
//! corrections reaches the same optimum as the one without, with closed
//! gaps, in fewer iterations; with corrections disabled the solver behaves
//! as before (no correction is ever tried).

use nalgebra::DVector;
use sbcd_solver::{ForwardPass, KnotDerivatives, NoObserver, Problem, Settings, Solver, Status};

/// `x_{k+1} = x_k + u_k + c u_k²`, cost `Σ ½ w_u u_k² + ½ w_T (x_N − target)²`.
struct CurvedScalar {
    horizon: usize,
    curvature: f64,
    input_weight: f64,
    terminal_weight: f64,
    target: f64,
}

impl Problem for CurvedScalar {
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
    fn num_constraints(&self, _knot: usize) -> usize {
        0
    }
    fn create_knot_data(&self, _knot: usize) {}
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = x[0] + dx[0];
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        out[0] = x1[0] - x0[0];
    }
    fn step(
        &self,
        _k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _d: &mut (),
        next: &mut DVector<f64>,
    ) {
        next[0] = x[0] + u[0] + self.curvature * u[0] * u[0];
    }
    fn cost(&self, k: usize, x: &DVector<f64>, u: &DVector<f64>, _d: &mut ()) -> f64 {
        if k < self.horizon {
            0.5 * self.input_weight * u[0] * u[0]
        } else {
            0.5 * self.terminal_weight * (x[0] - self.target).powi(2)
        }
    }
    fn constraints(
        &self,
        _k: usize,
        _x: &DVector<f64>,
        _u: &DVector<f64>,
        _d: &mut (),
        _g: &mut DVector<f64>,
    ) {
    }
    fn linearize(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _d: &mut (),
        out: &mut KnotDerivatives,
    ) {
        out.cost_ux.as_mut_slice().fill(0.0);
        out.cost_xx.as_mut_slice().fill(0.0);
        out.cost_x.as_mut_slice().fill(0.0);
        if k < self.horizon {
            out.fx[(0, 0)] = 1.0;
            out.fu[(0, 0)] = 1.0 + 2.0 * self.curvature * u[0];
            out.cost_u[0] = self.input_weight * u[0];
            out.cost_uu[(0, 0)] = self.input_weight;
        } else {
            out.cost_x[0] = self.terminal_weight * (x[0] - self.target);
            out.cost_xx[(0, 0)] = self.terminal_weight;
        }
    }
}

fn solve(corrections: usize) -> (sbcd_solver::SolveReport, f64) {
    let problem = CurvedScalar {
        horizon: 10,
        curvature: 0.5,
        input_weight: 1.0,
        terminal_weight: 100.0,
        target: 4.0,
    };
    let settings = Settings {
        forward_pass: ForwardPass::MultipleShooting,
        second_order_corrections: corrections,
        second_order_correction_min_step: 1.0 / 16.0,
        max_iterations: 200,
        // A merit that weighs gaps heavily: a step whose dynamics bend away
        // from their linearisation is then rejected (9 iterations without
        // corrections, 5 with, when this test was written).
        gap_merit_weight: 1e4,
        ..Settings::default()
    };
    let mut solver = Solver::new(&problem, settings).unwrap();
    let xs = vec![DVector::zeros(1); 11];
    let us = vec![DVector::zeros(1); 10];
    let report = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    // By symmetry every input of the optimum is equal.
    let u = solver.inputs()[0][0];
    (report, u)
}

#[test]
fn corrections_reach_the_same_optimum_in_fewer_iterations() {
    let (plain, u_plain) = solve(0);
    let (corrected, u_corrected) = solve(2);
    for r in [&plain, &corrected] {
        assert_eq!(r.status, Status::Converged);
        assert!(r.max_gap <= 1e-9, "max gap {:e}", r.max_gap);
    }
    assert!(
        (plain.cost - corrected.cost).abs() < 1e-9,
        "{} vs {}",
        plain.cost,
        corrected.cost
    );
    assert!((u_plain - u_corrected).abs() < 1e-6);
    // The optimum's stationarity: w_u u = −w_T (x_N − target)(1 + 2 c u).
    let x_end = 10.0 * (u_corrected + 0.5 * u_corrected * u_corrected);
    let residual = u_corrected + 100.0 * (x_end - 4.0) * (1.0 + u_corrected);
    assert!(residual.abs() < 1e-5, "stationarity residual {residual:e}");
    assert!(
        corrected.iterations < plain.iterations,
        "with corrections {} iterations, without {}",
        corrected.iterations,
        plain.iterations
    );
}
