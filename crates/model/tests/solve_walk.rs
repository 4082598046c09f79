//! Guards: the walk task (N = 24) solves from its reference guess without
//! tuning: converged, no dynamics gaps, every constraint satisfied, swing
//! feet unloaded, the CoM walking forward and swaying toward each stance
//! foot (SPEC section 7). The seed's force balance at every interval start
//! is checked by an ignored test: the optimum of SPEC's problem misses it.

mod common;

use sbcd_model::layout::StateView;
use sbcd_model::ocp::SbcdProblem;
use sbcd_model::task::Task;
use sbcd_solver::Solver;

fn solve_walk() -> (SbcdProblem, Solver<SbcdProblem>) {
    common::solve_seed_task(&Task::seed_walk(12))
}

#[test]
fn walk_task_converges_to_a_feasible_walk() {
    let (problem, solver) = solve_walk();
    common::assert_feasible_plan(&problem, &solver);
    // The CoM walks forward to near its reference end and sways toward the stance foot.
    let com = |k: usize| StateView::new(solver.states()[k].as_slice()).com();
    let reference_end = StateView::new(problem.definition().reference_states[24].as_slice()).com();
    assert!(com(0).x.abs() < 1e-12);
    for k in 0..24 {
        assert!(com(k + 1).x > com(k).x, "CoM x goes back at knot {k}");
        assert!(
            (com(k).z - 0.72).abs() < 0.01,
            "knot {k}: CoM z = {:.4}",
            com(k).z
        );
    }
    assert!(
        (com(24).x - reference_end.x).abs() < 0.1,
        "CoM ends at x = {:.3}, reference {:.3}",
        com(24).x,
        reference_end.x
    );
    for k in 0..24 {
        // Knots starting a right (left) stance lie toward the right (left) foot.
        match k % 4 {
            1 => assert!(
                com(k).y < -0.1,
                "knot {k}: CoM y = {:.3} not toward the right foot",
                com(k).y
            ),
            3 => assert!(
                com(k).y > 0.1,
                "knot {k}: CoM y = {:.3} not toward the left foot",
                com(k).y
            ),
            _ => {}
        }
    }
}

/// The seed's table 7 balances gravity at the start of every interval
/// (Σf_z and a single stance foot within 1.5 % of m g). The optimum of
/// SPEC's problem does not: the unbounded log barrier rewards the slack of
/// the force rows, which grows with the normal force where the rows are
/// checked, so the CoM bounces inside the intervals (only knots are
/// tracked) and the interval-start vertical force runs from about 89.0 N
/// (single support) to 108.9 N (double support). With the barrier
/// saturated the balance holds (`bounded_barrier_walk.rs`). Kept as a
/// record of that finding; run with `cargo test -- --ignored`.
#[test]
#[ignore = "the optimum of SPEC's walk problem misses the seed's 1.5 % force balance (89.0–108.9 N)"]
fn walk_task_balances_gravity_at_every_interval_start() {
    let (problem, solver) = solve_walk();
    common::assert_force_balance(&problem, &solver, 0.015);
}
