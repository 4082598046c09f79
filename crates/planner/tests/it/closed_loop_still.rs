//! Guards: the receding horizon is consistent. Standing still in closed
//! loop (the plant is the RK4 simulation), with every replan solved to
//! convergence, each replan drops exactly the interval that elapsed,
//! converges, and the robot stays where it stands; the reference time
//! follows the measured time.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{StateView, input, point};
use sbcd_planner::PlannerSettings;
use sbcd_planner::plant::Plant;

#[test]
fn standing_still_in_closed_loop_stays_put() {
    let settings = PlannerSettings {
        max_iterations: 3000,
        decrease_tolerance: 1e-9,
        gap_tolerance: 1e-9,
        ..PlannerSettings::default()
    };
    let mut planner =
        crate::common::planner(&Task::seed_still(), &RobotFile::seed_biped(), settings).unwrap();
    assert!(planner.solve_cold().unwrap().status.is_converged());
    let d = planner.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, 2, 1e-3).unwrap();
    let start = d.initial_state.clone();
    let mut x = start.clone();
    let mut next = DVector::zeros(x.len());
    for r in 0..4 {
        let u = planner.input_now().clone();
        let segment =
            plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        assert!(
            (segment.min_com_height - 0.72).abs() < 1e-3,
            "replan {r}: {segment:?}"
        );
        x.copy_from(&next);
        let report = planner.replan(x.as_slice(), u[input::DURATION]).unwrap();
        assert!(report.status.is_converged(), "replan {r}: {report:?}");
        assert_eq!(report.dropped_intervals, 1);
        assert_eq!(report.first_interval, r + 1);
        assert!(
            report.max_gap <= 1e-9 && report.min_constraint > 0.0,
            "{report:?}"
        );
        let s = StateView::new(x.as_slice());
        let s0 = StateView::new(start.as_slice());
        assert!(
            (s.com() - s0.com()).norm() < 1e-3,
            "replan {r}: CoM {:?}",
            s.com()
        );
        assert!(s.com_velocity().norm() < 1e-3, "replan {r}");
        // The plan starts at the measured state, the reference at its time.
        assert_eq!(planner.states()[0], x);
        let reference = &planner.problem().definition().reference_states[0];
        assert!((reference[point::TIME] - x[point::TIME]).abs() < 1e-12);
    }
}

/// Guards: a tick longer than the whole plan stops the run with
/// `Stop::PlanRanOut` (the step and what the plan covered), not as a fall
/// or a bad duration.
#[test]
fn a_tick_longer_than_the_plan_stops_the_run() {
    use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, RunLength, Schedule, Stop};
    let mut planner = crate::common::planner(
        &Task::seed_still(),
        &RobotFile::seed_biped(),
        PlannerSettings::default(),
    )
    .unwrap();
    assert!(planner.solve_cold().unwrap().status.is_converged());
    let planned: f64 = planner.inputs().iter().map(|u| u[input::DURATION]).sum();
    let d = planner.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, 2, 1e-3).unwrap();
    let settings = LoopSettings {
        schedule: Schedule::Rate(0.5 / planned),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).unwrap();
    let (ticks, stop) = closed_loop
        .run(RunLength::Replans(1), || false, |_| {})
        .unwrap();
    assert!(ticks.is_empty());
    match stop {
        Some(Stop::PlanRanOut { step_s, planned_s }) => {
            assert!((step_s - 2.0 * planned).abs() < 1e-9, "{step_s}");
            assert!(
                (planned_s - planned).abs() < 1e-9,
                "{planned_s} of {planned}"
            );
        }
        other => panic!("{other:?}"),
    }
}
