//! Guards: a replan inside an interval (e.g. right after a push) warm-starts
//! its first interval with the forces the old plan had at the interval's
//! start, where its wrench rows (friction, sole moments) were checked,
//! rather than the old plan's mid-interval forces, which no row checked.

use nalgebra::{DVector, Vector3};
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{input, point};
use sbcd_ocp::constraint;
use sbcd_planner::plant::{Plant, Push};
use sbcd_planner::{Planner, PlannerSettings};
use sbcd_solver::{IterationInfo, ObserverAction, Problem, Rollout};

/// The friction and moment rows of the ends in contact at knot 0.
fn wrench_rows(planner: &Planner, x: &DVector<f64>, u: &DVector<f64>) -> Vec<f64> {
    let problem = planner.problem();
    let mut g = DVector::zeros(problem.num_constraints(0));
    let mut data = problem.create_knot_data(0);
    problem.constraints(0, x, u, &mut data, &mut g);
    let mut rows = Vec::new();
    for l in 0..problem.layout().n_ends {
        if planner.contacts().in_contact(0, l) {
            let first = constraint::end_row(l) + constraint::FRICTION;
            rows.extend_from_slice(&g.as_slice()[first..first + 7]);
        }
    }
    rows
}

#[test]
fn a_replan_inside_an_interval_starts_with_the_interval_start_forces() {
    let (task, robot) = (Task::seed_walk(4), RobotFile::seed_biped());
    let mut planner = crate::common::planner(&task, &robot, PlannerSettings::default()).unwrap();
    planner.solve_cold().unwrap();
    let d = planner.problem().definition();
    let ends = d.ends.len();
    let plant = Plant::new(d.robot, d.params.epsilon, ends, 1e-3).unwrap();
    let (x0, u0) = (planner.states()[0].clone(), planner.inputs()[0].clone());
    let at_start = wrench_rows(&planner, &x0, &u0);
    assert!(
        !at_start.is_empty() && at_start.iter().all(|g| *g >= 0.0),
        "{at_start:?}"
    );

    // Run 60 % of the first interval and push sideways, as `sbcd mpc` does.
    let elapsed = 0.6 * u0[input::DURATION];
    let mut applied = u0.clone();
    applied[input::DURATION] = elapsed;
    let mut x = DVector::zeros(x0.len());
    plant.simulate_interval(
        x0.as_slice(),
        applied.as_slice(),
        Some(Push {
            at: elapsed,
            velocity_change: Vector3::new(0.0, 0.3, 0.0),
        }),
        x.as_mut_slice(),
    );
    // The old plan's forces there differ from those at the interval start.
    let mid_interval = wrench_rows(&planner, &x, &u0);
    let moved = at_start
        .iter()
        .zip(&mid_interval)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved > 0.1, "the forces move inside the interval: {moved}");

    let mut guess: Option<(DVector<f64>, DVector<f64>)> = None;
    let mut first = |info: &IterationInfo, rollout: Rollout<'_>| {
        if info.iteration == 0 {
            guess = Some((rollout.states[0].clone(), rollout.inputs[0].clone()));
        }
        ObserverAction::Continue
    };
    let report = planner
        .replan_with_observer(x.as_slice(), elapsed, &mut first)
        .unwrap();
    assert_eq!(report.dropped_intervals, 0);
    let (gx, gu) = guess.unwrap();
    let warm = wrench_rows(&planner, &gx, &gu);
    // The interval-start forces, with the feet where they are now (a stance
    // foot creeps by its residual velocity, about 1e-4 m/s at the optimum).
    let mut start_feet_now = x0.clone();
    for l in 0..ends {
        let end = point::ENDS + l * point::PER_END + point::END_POSITION;
        for axis in 0..3 {
            start_feet_now[end + axis] = x[end + axis];
        }
    }
    let expected = wrench_rows(&planner, &start_feet_now, &u0);
    for (i, ((a, b), s)) in expected.iter().zip(&warm).zip(&at_start).enumerate() {
        assert!(
            (a - b).abs() < 1e-9 * a.abs().max(1.0),
            "row {i}: {a} expected, {b} in the warm start"
        );
        assert!(
            (a - s).abs() < 0.05,
            "row {i}: the feet crept: {a} against {s}"
        );
    }
}
