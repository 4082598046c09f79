//! Guards: the interior-point plans of the seed tasks are strict local
//! minima of the barrier problem at the final weight (the exact Hessians of
//! the Lagrangian make every `Q_uu` of the Riccati recursion positive
//! definite), the second-order sufficient condition of the constrained
//! problem with its active rows held.

use crate::common;
use sbcd_io::task::Task;
use sbcd_solver::{SecondOrderReport, second_order_check};

/// Solves `task` and checks its plan.
fn solve_and_check(task: &Task) -> SecondOrderReport {
    let (problem, solver) = common::solve_seed_task(task);
    second_order_check(
        &problem,
        &problem.solver_settings(),
        solver.states(),
        solver.inputs(),
    )
    .unwrap()
}

#[test]
fn solved_walk_is_a_strict_local_minimum() {
    let check = solve_and_check(&Task::seed_walk(12));
    assert!(check.max_gap < 1e-9, "gap {}", check.max_gap);
    assert!(
        check.stationarity < 1e-6,
        "stationarity {}",
        check.stationarity
    );
    assert!(check.positive_definite(), "{:?}", check.min_eigenvalue());
    // The knots' own input blocks are indefinite: the cost-to-go's
    // `F_uᵀ V_xx F_u` is what makes the pivots positive.
    assert!(
        check
            .knots
            .iter()
            .any(|k| k.min_eigenvalue_knot_block < 0.0)
    );
}

#[test]
fn solved_still_is_a_strict_local_minimum() {
    let check = solve_and_check(&Task::seed_still());
    assert!(check.positive_definite(), "{:?}", check.min_eigenvalue());
    assert!(
        check.stationarity < 1e-9,
        "stationarity {}",
        check.stationarity
    );
}
