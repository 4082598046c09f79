//! The second-order check tells a strict local minimum from a stationary
//! point the Gauss-Newton model mistakes for one: on a quadratic problem
//! its exact blocks are the Gauss-Newton ones, and on a problem whose
//! transition curves against its costate it finds the negative curvature
//! that the solver, converged there, cannot see.

use crate::common::ScalarProblem;
use nalgebra::DVector;
use sbcd_solver::benchmarks::LqrProblem;
use sbcd_solver::{NoObserver, Settings, Solver, Status, second_order_check};

#[test]
fn lqr_optimum_is_a_strict_minimum_with_gauss_newton_curvature() {
    let problem = LqrProblem::benchmark(25, 27, 24);
    let (xs, us) = problem.initial_guess();
    let settings = Settings::default();
    let mut solver = Solver::new(&problem, settings).unwrap();
    let report = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(report.status, Status::Converged);
    let check = second_order_check(&problem, &settings, solver.states(), solver.inputs()).unwrap();
    assert_eq!(check.knots.len(), 24);
    assert!(check.max_gap < 1e-9, "gap {}", check.max_gap);
    assert!(check.stationarity.abs() < 1e-9, "{}", check.stationarity);
    assert!(check.positive_definite());
    // Linear dynamics and quadratic costs: nothing is left out, and both
    // recursions see the same pivots.
    for (k, c) in check.knots.iter().enumerate() {
        assert!(c.curvature_left_out < 1e-5, "knot {k}: {c:?}");
        let scale = c.min_eigenvalue_gauss_newton.abs().max(1.0);
        assert!(
            (c.min_eigenvalue - c.min_eigenvalue_gauss_newton).abs() < 1e-6 * scale,
            "knot {k}: {c:?}"
        );
    }
}

/// `x_{k+1} = x_k + u_k²`, `ℓ_k = ½ ε u_k²`, `ℓ_N = ½ (x_N − a)²`: every
/// `u = 0` is stationary (`∂J/∂u_k = (ε + 2λ) u_k` with costate
/// `λ = x_N − a = −a`), the Gauss-Newton curvature is `ε > 0`, the true one
/// `ε − 2a < 0` for `a > ε/2`: a maximum in each input, not a minimum.
fn curved_integrator(reward: f64) -> ScalarProblem {
    ScalarProblem {
        horizon: 3,
        carry: 1.0,
        f: |u| u * u,
        df: |u| 2.0 * u,
        input_weight: 1.0,
        terminal_weight: 1.0,
        target: reward,
    }
}

#[test]
fn a_gauss_newton_stationary_point_with_negative_curvature_is_not_a_minimum() {
    let problem = curved_integrator(2.0);
    let settings = Settings::default();
    let states = vec![DVector::zeros(1); 4];
    let inputs = vec![DVector::zeros(1); 3];
    // The solver, blind to the curvature, stops where it starts.
    let mut solver = Solver::new(&problem, settings).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert_eq!(report.status, Status::Converged);
    assert!(
        solver
            .inputs()
            .iter()
            .all(|u| u[0].to_bits() == 0.0f64.to_bits())
    );
    let check = second_order_check(&problem, &settings, solver.states(), solver.inputs()).unwrap();
    assert!(!check.positive_definite());
    assert!(
        (check.max_costate - 2.0).abs() < 1e-12,
        "{}",
        check.max_costate
    );
    for (k, c) in check.knots.iter().enumerate() {
        // ε − 2a = −3 exactly (a quadratic, so central differences are exact
        // up to rounding); the Gauss-Newton pivot is ε = 1.
        assert!((c.min_eigenvalue + 3.0).abs() < 1e-6, "knot {k}: {c:?}");
        assert!(
            (c.min_eigenvalue_gauss_newton - 1.0).abs() < 1e-12,
            "knot {k}: {c:?}"
        );
        assert!((c.curvature_left_out - 4.0).abs() < 1e-6, "knot {k}: {c:?}");
    }
    let (knot, smallest) = check.min_eigenvalue();
    assert_eq!(
        smallest.to_bits(),
        check.knots[knot].min_eigenvalue.to_bits()
    );
    // With a small reward the curvature stays positive: a strict minimum.
    let mild = curved_integrator(0.25);
    let check = second_order_check(&mild, &settings, &states, &inputs).unwrap();
    assert!(check.positive_definite());
    assert!((check.min_eigenvalue().1 - 0.5).abs() < 1e-6);
}

#[test]
fn bad_sequences_are_errors() {
    let problem = LqrProblem::benchmark(3, 2, 4);
    let (xs, us) = problem.initial_guess();
    let settings = Settings::default();
    assert!(second_order_check(&problem, &settings, &xs[..4], &us).is_err());
    let mut bad = us.clone();
    bad[2][1] = f64::NAN;
    assert!(second_order_check(&problem, &settings, &xs, &bad).is_err());
    // An empty horizon is the problem's error, not a panic.
    let empty = ScalarProblem {
        horizon: 0,
        ..curved_integrator(1.0)
    };
    let one = vec![DVector::zeros(1)];
    assert!(second_order_check(&empty, &settings, &one, &[]).is_err());
}
