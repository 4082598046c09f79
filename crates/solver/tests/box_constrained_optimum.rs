//! A double integrator whose input box is active at the optimum is solved
//! to the relaxed-barrier problem's own optimum (computed independently by a
//! dense Newton method on the inputs), with the box satisfied.

mod common;

use common::{BoxedDoubleIntegrator, dense_barrier_optimum};
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn boxed_double_integrator_reaches_the_barrier_optimum_with_the_box_active() {
    let problem = BoxedDoubleIntegrator::standard();
    let weight = 1e-3;
    let settings = Settings {
        barrier_weight: weight,
        decrease_tolerance: 1e-13,
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);

    let expected = dense_barrier_optimum(&problem, weight, settings.barrier_threshold);
    for (k, u) in solver.inputs().iter().enumerate() {
        assert!(
            (u[0] - expected[k]).abs() < 1e-7,
            "u[{k}] = {} vs {}",
            u[0],
            expected[k]
        );
    }
    // Satisfied, and active: the first inputs sit within 1e-2 of the bound.
    assert!(
        r.min_constraint > 0.0,
        "min constraint {}",
        r.min_constraint
    );
    assert!(
        r.min_constraint < 1e-2,
        "box not active: min constraint {}",
        r.min_constraint
    );
    assert!((solver.inputs()[0][0] - problem.u_max).abs() < 1e-2);
}

#[test]
fn continuation_to_a_small_weight_tightens_the_optimum_onto_the_bound() {
    let problem = BoxedDoubleIntegrator::standard();
    let settings = Settings {
        barrier_continuation: Some(sbcd_solver::BarrierContinuation {
            initial_weight: 1.0,
            factor: 0.1,
            final_weight: 1e-3,
        }),
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert!((r.barrier_weight - 1e-3).abs() < 1e-15);
    let expected = dense_barrier_optimum(&problem, 1e-3, settings.barrier_threshold);
    for (k, u) in solver.inputs().iter().enumerate() {
        assert!(
            (u[0] - expected[k]).abs() < 1e-7,
            "u[{k}] = {} vs {}",
            u[0],
            expected[k]
        );
    }
}
