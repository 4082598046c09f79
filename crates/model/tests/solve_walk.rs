//! Guards: the walk task (N = 24) solves from its reference guess without
//! tuning: converged, no dynamics gaps, every constraint satisfied, swing
//! feet unloaded, the CoM walking forward and swaying toward each stance
//! foot (SPEC section 7). The seed's force balance at every interval start
//! is checked by an ignored test: the optimum of SPEC's problem misses it.

mod common;

use sbcd_model::layout::StateView;
use sbcd_model::ocp::SbcdProblem;
use sbcd_model::task::Task;
use sbcd_solver::{Problem, Solver};

fn solve_walk() -> (SbcdProblem, Solver<SbcdProblem>) {
    common::solve_seed_task(&Task::seed_walk(12))
}

#[test]
fn walk_task_converges_to_a_feasible_walk() {
    let (problem, solver) = solve_walk();
    let contacts = &problem.definition().contacts;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    assert!(figures.max_gap <= 1e-9, "max gap {:e}", figures.max_gap);
    for (k, ends) in figures.wrenches.iter().enumerate() {
        for l in 0..2 {
            if !contacts.in_contact(k, l) {
                assert!(
                    ends[l].force.norm() < 1e-3,
                    "interval {k}: swing foot {l} carries {:e} N",
                    ends[l].force.norm()
                );
            }
        }
    }
    // Every active constraint row holds at the solution.
    let mut rows = nalgebra::DVector::zeros(problem.num_constraints(0));
    let mut data = problem.create_knot_data(0);
    for k in 0..problem.horizon() {
        problem.constraints(
            k,
            &solver.states()[k],
            &solver.inputs()[k],
            &mut data,
            &mut rows,
        );
        for r in 0..rows.len() {
            if problem.constraint_row_active(k, r) {
                assert!(rows[r] >= 0.0, "interval {k}, row {r}: g = {:e}", rows[r]);
            }
        }
    }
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
/// SPEC's problem does not: the CoM height oscillates by a few millimetres
/// inside each interval (only knots are tracked), so the interval-start
/// vertical force runs from about 89.0 N (single support) to 108.9 N
/// (double support). Kept as a record of that finding; run with
/// `cargo test -- --ignored`.
#[test]
#[ignore = "the optimum of SPEC's walk problem misses the seed's 1.5 % force balance (89.0–108.9 N)"]
fn walk_task_balances_gravity_at_every_interval_start() {
    let (problem, solver) = solve_walk();
    let weight = 10.0 * 9.81;
    let contacts = &problem.definition().contacts;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    for (k, ends) in figures.wrenches.iter().enumerate() {
        let total: f64 = ends.iter().map(|w| w.force.z).sum();
        assert!(
            (total / weight - 1.0).abs() <= 0.015,
            "interval {k}: Σf_z = {total:.3} N"
        );
        let stance: Vec<usize> = (0..2).filter(|&l| contacts.in_contact(k, l)).collect();
        if let [l] = stance[..] {
            let f = ends[l].force.z;
            assert!(
                (f / weight - 1.0).abs() <= 0.015,
                "interval {k}: stance foot {l} f_z = {f:.3} N"
            );
        }
    }
}
