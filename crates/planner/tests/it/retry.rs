//! Guards: a replan whose solve fails (or whose warm-barrier solve reaches
//! its cap) is solved once more from the same warm start with the problem's
//! own barrier schedule (`PlannerSettings::retry_regularization`) and says
//! so in its report, with both solves' iterations; a retry that fails too
//! is solved from the reference (`PlannerSettings::reference_retry`), which
//! recovers a push that neither warm solve absorbs; a replan that
//! converges, or a planner without the retry, solves once.

use nalgebra::Vector3;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::point;
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings};
use sbcd_solver::Status;

fn planner(retry: Option<f64>) -> Planner {
    let settings = PlannerSettings {
        retry_regularization: retry,
        ..PlannerSettings::default()
    };
    let mut planner =
        crate::common::planner(&Task::seed_walk(2), &RobotFile::seed_biped(), settings).unwrap();
    planner.solve_cold().unwrap();
    planner
}

/// The plan's own next state with a CoM velocity that overflows the
/// transition: finite, so accepted, but no solve can evaluate it.
fn overflowing_state(planner: &Planner) -> Vec<f64> {
    let mut x = planner.states()[1].as_slice().to_vec();
    x[point::COM_VELOCITY] = 1e300;
    x
}

#[test]
fn a_failed_replan_is_retried() {
    let mut p = planner(Some(1e2));
    let tau = p.input_now()[0];
    let x = overflowing_state(&p);
    let report = p.replan(&x, tau).unwrap();
    assert!(
        matches!(report.status, Status::NonFinite { .. }),
        "{report:?}"
    );
    assert!(report.retried && report.from_reference);

    let mut p = planner(None);
    let x = overflowing_state(&p);
    let report = p.replan(&x, tau).unwrap();
    assert!(
        matches!(report.status, Status::NonFinite { .. }),
        "{report:?}"
    );
    assert!(!report.retried);
}

#[test]
fn a_converging_replan_is_not_retried() {
    let mut p = planner(Some(1e2));
    let tau = p.input_now()[0];
    let x = p.states()[1].as_slice().to_vec();
    let report = p.replan(&x, tau).unwrap();
    assert_eq!(report.status, Status::Converged);
    assert!(!report.retried);
}

#[test]
fn a_capped_warm_replan_is_retried_with_the_barrier_schedule() {
    let settings = PlannerSettings {
        max_iterations: 1,
        ..PlannerSettings::default()
    };
    let mut p =
        crate::common::planner(&Task::seed_walk(2), &RobotFile::seed_biped(), settings).unwrap();
    p.solve_cold().unwrap();
    let tau = p.input_now()[0];
    let mut x = p.states()[1].as_slice().to_vec();
    x[point::COM_VELOCITY + 1] += 0.3;
    let mut first_weights = Vec::new();
    let mut record = |info: &sbcd_solver::IterationInfo, _: sbcd_solver::Rollout<'_>| {
        if info.iteration == 0 {
            first_weights.push(info.barrier_weight);
        }
        sbcd_solver::ObserverAction::Continue
    };
    let report = p.replan_with_observer(&x, tau, &mut record).unwrap();
    // One iteration cannot solve the retry either: it goes on from the reference.
    assert!(report.retried && report.from_reference, "{report:?}");
    let barrier = p.problem().solver_settings().barrier;
    assert_eq!(
        first_weights,
        [barrier.final_weight, barrier.weight, barrier.weight],
        "the warm start, then the whole schedule from it and from the reference"
    );
}

/// Walks the seed walk through the plant, pushed sideways by 0.25 m/s at
/// 5 s (late in an interval: the next one starts at the pushed state), for
/// four replans after the push; returns the pushed replan's report and the
/// lowest CoM height after it.
fn pushed_walk(reference_retry: bool) -> (sbcd_planner::ReplanReport, f64) {
    use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, RunLength, ScheduledPush};
    let settings = PlannerSettings {
        reference_retry,
        ..PlannerSettings::default()
    };
    let (task, robot) = (Task::seed_walk(12), RobotFile::seed_biped());
    let mut p = crate::common::planner(&task, &robot, settings).unwrap();
    p.solve_cold().unwrap();
    let plant = Plant::of_problem(p.problem().definition()).unwrap();
    let push = ScheduledPush {
        at_s: 5.0,
        // 0.25 m/s: with the midpoint base rotation (16 sub-steps), a
        // 0.3 m/s push here is recovered by no retry (the reference retry
        // stops at its cap, and does not converge in 2000).
        velocity_change: Vector3::new(0.0, -0.25, 0.0),
    };
    let loop_settings = LoopSettings {
        push: Some(push),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(p, plant, loop_settings).unwrap();
    let (ticks, _) = closed_loop
        .run(RunLength::Replans(9), || false, |_| {})
        .unwrap();
    let at = ticks
        .iter()
        .position(|t| t.pushed)
        .expect("the push lands within the run");
    let lowest = ticks[at + 1..]
        .iter()
        .map(|t| t.segment.min_com_height)
        .fold(f64::INFINITY, f64::min);
    (ticks[at].replan, lowest)
}

#[test]
fn a_push_the_warm_replans_cannot_absorb_is_recovered_from_the_reference() {
    let (without, _) = pushed_walk(false);
    assert!(
        without.retried && !without.status.is_converged(),
        "{without:?}"
    );
    let (with, lowest) = pushed_walk(true);
    assert!(
        with.from_reference && with.status.is_converged(),
        "{with:?}"
    );
    // Still walking: the CoM within the push bench's 10 cm of 0.72 m.
    assert!(lowest > 0.62, "lowest CoM height {lowest}");
}
