//! Guards: a replan inside a phase neither postpones nor restarts it. The
//! phase clock counts the time the running interval has run, interval 0's
//! duration is its remainder, the reference keeps the task's clock, and the
//! warm start is the last plan advanced by the elapsed time.

#![allow(clippy::float_cmp)] // the phase clock is exact arithmetic: compared bitwise

use nalgebra::DVector;
use sbcd_model::layout::{input, point};
use sbcd_ocp::{SHORTEST_REMAINDER, duration_range};
use sbcd_planner::PlannerSettings;
use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, RunLength, Schedule};
use sbcd_planner::plant::Plant;
use sbcd_solver::{IterationInfo, ObserverAction, Problem, Rollout};

#[test]
fn the_remainder_of_a_phase_has_the_phase_limits_less_its_elapsed_time() {
    let limits = [0.4, 10.0];
    assert_eq!(duration_range(limits, 0.0), limits);
    assert_eq!(duration_range(limits, 0.1), [0.4 - 0.1, 10.0 - 0.1]);
    // Past the shortest duration the phase may end at once.
    assert_eq!(duration_range(limits, 0.5), [SHORTEST_REMAINDER, 9.5]);
    // Past the longest it must end within 2 r.
    assert_eq!(
        duration_range(limits, 10.5),
        [SHORTEST_REMAINDER, 2.0 * SHORTEST_REMAINDER]
    );
}

#[test]
fn a_replan_inside_a_phase_keeps_its_clock_and_advances_the_plan() {
    let mut planner = crate::common::cold_walk_planner(PlannerSettings::default());
    let (x0, u0) = (planner.states()[0].clone(), planner.inputs()[0].clone());
    let (x1, tau) = (planner.states()[1].clone(), u0[input::DURATION]);
    let reference_next_time = planner.problem().definition().reference_states[1][point::TIME];
    // The model itself runs 30 % of the phase.
    let elapsed = 0.3 * tau;
    let problem = planner.problem();
    let mut applied = u0.clone();
    applied[input::DURATION] = elapsed;
    let mut x = DVector::zeros(x0.len());
    problem.step(0, &x0, &applied, &mut problem.create_knot_data(0), &mut x);

    let mut guess = None;
    let mut first = |info: &IterationInfo, rollout: Rollout<'_>| {
        if info.iteration == 0 && guess.is_none() {
            guess = Some((rollout.states[1].clone(), rollout.inputs[0].clone()));
        }
        ObserverAction::Continue
    };
    let report = planner
        .replan_with_observer(x.as_slice(), elapsed, &mut first)
        .unwrap();
    assert_eq!(report.dropped_intervals, 0, "{report:?}");
    assert_eq!(report.time_into_interval_s, elapsed);
    assert_eq!(planner.problem().first_interval_elapsed(), elapsed);
    // The reference keeps the task's clock: knot 1 is where it was.
    let d = planner.problem().definition();
    assert_eq!(d.reference_states[1][point::TIME], reference_next_time);
    // The warm start is the old plan advanced: same input, τ less the time
    // run, and the next knot where the model takes the measured state
    // (within the discretisation's 1e-4 of the old plan's).
    let (next, u) = guess.unwrap();
    assert!((u[input::DURATION] - (tau - elapsed)).abs() < 1e-12);
    for i in 1..u.len() {
        assert_eq!(u[i], u0[i], "input entry {i}");
    }
    let problem = planner.problem();
    let mut stepped = DVector::zeros(x0.len());
    problem.step(0, &x, &u, &mut problem.create_knot_data(0), &mut stepped);
    assert_eq!(next, stepped, "no gap at knot 1");
    assert!((&next - &x1).amax() < 1e-4, "{}", (&next - &x1).amax());
    // The phase's whole duration, not its remainder, is within the limits.
    let [lo, hi] = planner.problem().duration_range(0);
    assert_eq!([lo, hi], [0.4 - elapsed, 10.0 - elapsed]);
    assert!(report.status.is_converged(), "{report:?}");
    assert!(
        (report.phase_duration_s - tau).abs() < 0.05 * tau,
        "the phase is neither restarted nor postponed: {} s planned, {tau} s before",
        report.phase_duration_s
    );
}

#[test]
fn a_loop_at_50_hz_finishes_every_phase() {
    let planner = crate::common::cold_walk_planner(PlannerSettings::default());
    let start = planner.problem().definition().initial_state[point::COM];
    let plant = Plant::of_problem(planner.problem().definition()).unwrap();
    let settings = LoopSettings {
        schedule: Schedule::Rate(50.0),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).unwrap();
    let (ticks, stop) = closed_loop
        .run(RunLength::Duration(4.0), || false, |_| {})
        .unwrap();
    assert_eq!(stop, None);
    assert_eq!(ticks.len(), 200);
    assert!(ticks.iter().all(|t| t.replan.status.is_converged()));
    let finished = ticks.last().unwrap().phases_finished;
    assert!(
        finished >= 3,
        "phases finished in 4 s of 1 s phases: {finished}"
    );
    assert!(
        closed_loop.state()[point::COM] - start > 0.1,
        "the walk moves on"
    );
    // A committed phase solves its phase-start problem again: an
    // undisturbed tick inside it is converged at its first backward pass.
    let inside: Vec<usize> = ticks
        .iter()
        .filter(|t| t.replan.dropped_intervals == 0)
        .map(|t| t.replan.iterations)
        .collect();
    let first_pass = inside.iter().filter(|&&i| i == 1).count();
    assert!(
        first_pass * 10 >= inside.len() * 9,
        "{first_pass} of {} ticks inside a phase converged at once: {inside:?}",
        inside.len()
    );
}

#[test]
fn a_committed_phase_leaves_out_its_start_wrench_rows_and_a_free_one_keeps_them() {
    use sbcd_ocp::constraint::{FRICTION, WRENCH_ROWS};
    let mut planner = crate::common::cold_walk_planner(PlannerSettings::default());
    let (x0, u0) = (planner.states()[0].clone(), planner.inputs()[0].clone());
    let elapsed = 0.3 * u0[input::DURATION];
    let problem = planner.problem();
    let mut applied = u0.clone();
    applied[input::DURATION] = elapsed;
    let mut x = DVector::zeros(x0.len());
    problem.step(0, &x0, &applied, &mut problem.create_knot_data(0), &mut x);
    let stance = (0..problem.layout().n_ends)
        .find(|&l| planner.contacts().in_contact(0, l))
        .expect("an end in stance");
    let wrench = |planner: &sbcd_planner::Planner| {
        let p = planner.problem();
        let first = p.constraint_context().row_layout().end_row(stance) + FRICTION;
        (first..first + WRENCH_ROWS)
            .map(|row| p.constraint_row_active(0, row))
            .collect::<Vec<_>>()
    };
    assert!(wrench(&planner).iter().all(|&a| a), "at the phase start");
    planner.replan(x.as_slice(), elapsed).unwrap();
    assert!(
        wrench(&planner).iter().all(|&a| !a),
        "committed: the rows held at the phase start"
    );
    planner
        .replan_after_event(x.as_slice(), 0.0, &mut sbcd_solver::NoObserver)
        .unwrap();
    assert!(
        wrench(&planner).iter().all(|&a| a),
        "free to re-choose its input: the rows at the instant"
    );
}

#[test]
fn a_tick_that_shifts_into_a_phase_commits_it_and_takes_one_step() {
    use sbcd_ocp::constraint::{FRICTION, WRENCH_ROWS};
    let planner = crate::common::cold_walk_planner(PlannerSettings::default());
    let plant = Plant::of_problem(planner.problem().definition()).unwrap();
    let settings = LoopSettings {
        schedule: Schedule::Rate(10.0),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).unwrap();
    let mut shifts = Vec::new();
    while closed_loop.time_s() < 7.0 {
        let tick = closed_loop.tick().unwrap().unwrap();
        let report = tick.replan;
        assert!(report.status.is_converged(), "{report:?}");
        if report.dropped_intervals == 0 {
            continue;
        }
        // Shifted some tens of ms into the next phase, which has run the
        // last plan's input since: its wrench rows at x_0 are placeholders.
        assert!(report.time_into_interval_s > 0.01, "{report:?}");
        let planner = closed_loop.planner();
        let p = planner.problem();
        for l in (0..p.layout().n_ends).filter(|&l| planner.contacts().in_contact(0, l)) {
            let first = p.constraint_context().row_layout().end_row(l) + FRICTION;
            assert!(
                (first..first + WRENCH_ROWS).all(|row| !p.constraint_row_active(0, row)),
                "at {:.2} s: end {l}'s start wrench rows",
                tick.time_s
            );
        }
        shifts.push((tick.time_s, report.iterations));
    }
    // One step and its confirmation, after the start-up's first two phases
    // (measured: 3 and 4 iterations there, then 2 each; before the new phase
    // was committed and the periodic tail's inputs paired with its states,
    // 2–4 each, the step cut to 1/32–1/2 by the rows of the tail's first
    // interval or made to repair the new phase's start rows at x_0).
    assert!(shifts.len() >= 6, "{shifts:?}");
    assert!(shifts[2..].iter().all(|&(_, it)| it <= 2), "{shifts:?}");
}
