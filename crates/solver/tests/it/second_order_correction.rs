//! Guards: second-order corrections of the multiple-shooting forward pass
//! let curved dynamics take longer steps. On a scalar system whose step
//! `x' = x + u + c u²` bends away from its linearisation, the solve with
//! corrections reaches the same optimum as the one without, with closed
//! gaps, in fewer iterations; with corrections disabled the solver behaves
//! as before (no correction is ever tried).

use crate::common::ScalarProblem;
use nalgebra::DVector;
use sbcd_solver::{ForwardPass, NoObserver, Settings, Solver, Status};

fn solve(corrections: usize) -> (sbcd_solver::SolveReport, f64) {
    // x' = x + u + ½u².
    let problem = ScalarProblem {
        horizon: 10,
        carry: 1.0,
        f: |u| u + 0.5 * u * u,
        df: |u| 1.0 + u,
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
