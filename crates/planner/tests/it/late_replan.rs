//! Guards: a replan inside an interval warm-starts that interval with what
//! is left of its duration, however little (a push late in it): the phase
//! clock lets a phase that has run its shortest duration end at once, so
//! nothing is dropped before its time.

use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::input;
use sbcd_planner::PlannerSettings;
use sbcd_solver::{IterationInfo, ObserverAction, Rollout};

#[test]
fn a_replan_inside_an_interval_starts_with_what_is_left_of_it() {
    let (task, robot) = (Task::seed_walk(4), RobotFile::seed_biped());
    let shortest = task.instantiate(&robot).unwrap().limits.duration[0];
    for left in [0.5 * shortest, 1.5 * shortest] {
        let dropped = 0;
        let mut p = crate::common::planner(&task, &robot, PlannerSettings::default()).unwrap();
        p.solve_cold().unwrap();
        let tau = p.inputs()[0][input::DURATION];
        assert!(tau > 1.5 * shortest);
        // The model's own state that far into the interval: no disturbance.
        let measured = crate::common::model_state_after(&p, tau - left);
        let mut first = None;
        let mut record = |info: &IterationInfo, rollout: Rollout<'_>| {
            if info.iteration == 0 && first.is_none() {
                first = Some(rollout.inputs[0][input::DURATION]);
            }
            ObserverAction::Continue
        };
        let report = p
            .replan_with_observer(&measured, tau - left, &mut record)
            .unwrap();
        assert_eq!(
            report.dropped_intervals, dropped,
            "{left} s left: {report:?}"
        );
        assert_eq!(p.first_interval(), dropped);
        let (into, warm) = (tau - left, left);
        assert!(
            (report.time_into_interval_s - into).abs() < 1e-12,
            "{report:?}"
        );
        let first = first.unwrap();
        assert!(
            (first - warm).abs() < 1e-12,
            "{left} s left: {first} vs {warm}"
        );
    }
}
