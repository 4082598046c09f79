//! Guards: the walk task (N = 24) solves from its reference guess without
//! tuning to the constrained optimum: converged, no dynamics gaps, every
//! row at least −1e-6, swing feet unloaded, the CoM walking forward and
//! swaying toward each stance foot, gravity balanced at every interval
//! start and the CoM height within 1 cm of 0.72 m at every instant (the
//! seed's table 7).

use crate::common;
use sbcd_io::task::Task;
use sbcd_model::layout::StateView;
use sbcd_ocp::SbcdProblem;
use sbcd_solver::Problem;
use sbcd_solver::Solver;

/// Closed-form samples per interval for the CoM height.
const SAMPLES_PER_INTERVAL: usize = 50;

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
                com(k).y < -0.08,
                "knot {k}: CoM y = {:.3} not toward the right foot",
                com(k).y
            ),
            3 => assert!(
                com(k).y > 0.08,
                "knot {k}: CoM y = {:.3} not toward the left foot",
                com(k).y
            ),
            _ => {}
        }
    }
}

/// The seed's table 7: Σf_z, and a single stance foot's f_z, within 2 %
/// of m g at the start of every interval.
#[test]
fn walk_task_balances_gravity_at_every_interval_start() {
    let (problem, solver) = solve_walk();
    common::assert_force_balance(&problem, &solver, 0.02);
}

/// The CoM stays within 1 cm of its 0.72 m reference inside every
/// interval, not only at the knots: the closed form sampled in time.
#[test]
fn walk_com_height_stays_within_a_centimetre_inside_every_interval() {
    let (problem, solver) = solve_walk();
    let model = problem.model();
    for k in 0..problem.horizon() {
        let (x, u) = (solver.states()[k].as_slice(), solver.inputs()[k].as_slice());
        let tau = u[sbcd_model::layout::input::DURATION];
        for i in 0..=SAMPLES_PER_INTERVAL {
            let t = tau * i as f64 / SAMPLES_PER_INTERVAL as f64;
            let z = model.centroidal_at(x, u, t).com.z;
            assert!(
                (z - 0.72).abs() <= 0.01,
                "interval {k}, {t:.3} s in: CoM z = {z:.4} m"
            );
        }
    }
}
