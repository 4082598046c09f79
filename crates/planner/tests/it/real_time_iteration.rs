//! Guards: in real-time-iteration mode every replan at an interval's end
//! takes one accepted step (status `step_limit`, or `converged` when its
//! first backward pass finds the plan converged), a walk driven through the
//! plant keeps its CoM height with it, a replan inside an interval (event
//! triggered, or a tick whose measured state the plan did not predict) is
//! solved to convergence, a tick inside a phase takes one step, and the
//! mode refuses the whole-schedule barrier.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::input;
use sbcd_planner::plant::Plant;
use sbcd_planner::{PlannerError, PlannerSettings, ReplanBarrier};
use sbcd_solver::{IterationInfo, ObserverAction, Rollout, Status};

fn rti(barrier: ReplanBarrier) -> PlannerSettings {
    PlannerSettings {
        real_time_iteration: true,
        barrier,
        ..PlannerSettings::default()
    }
}

/// The fixed barrier of `sbcd mpc --rti`.
const FIXED: ReplanBarrier = ReplanBarrier::Fixed {
    weight: 1e-5,
    threshold: 1e-7,
};

#[test]
fn each_real_time_replan_takes_one_step() {
    let fixed = FIXED;
    let (task, robot) = (Task::seed_walk(6), RobotFile::seed_biped());
    let mut planner = crate::common::planner(&task, &robot, rti(fixed)).unwrap();
    planner.solve_cold().unwrap();
    let d = planner.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, d.ends.len(), 1e-3).unwrap();
    let height = planner.reference().com_height();
    let mut x = d.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    for r in 0..16 {
        let u = planner.input_now().clone();
        let segment =
            plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        assert!(
            (segment.min_com_height - height).abs() < 0.02
                && (segment.max_com_height - height).abs() < 0.02,
            "replan {r}: {segment:?}"
        );
        x.copy_from(&next);
        let mut steps = 0;
        let mut count = |info: &IterationInfo, _: Rollout<'_>| {
            steps += usize::from(info.step > 0.0);
            ObserverAction::Continue
        };
        let report = planner
            .replan_with_observer(x.as_slice(), u[input::DURATION], &mut count)
            .unwrap();
        match report.status {
            Status::StepLimit => assert_eq!(steps, 1, "replan {r}: {report:?}"),
            Status::Converged => assert_eq!(steps, 0, "replan {r}: {report:?}"),
            other => panic!("replan {r}: {other:?}"),
        }
        assert!(!report.retried);
        assert_eq!(
            planner.states()[0],
            x,
            "the plan starts at the measured state"
        );
    }
}

#[test]
fn an_event_triggered_replan_converges() {
    let (task, robot) = (Task::seed_walk(6), RobotFile::seed_biped());
    let mut planner = crate::common::planner(&task, &robot, rti(FIXED)).unwrap();
    planner.solve_cold().unwrap();
    let mut measured = planner.states()[0].as_slice().to_vec();
    measured[sbcd_model::layout::point::COM_VELOCITY + 1] += 0.05;
    let elapsed = 0.5 * planner.inputs()[0][input::DURATION];
    let report = planner
        .replan_after_event(&measured, elapsed, &mut sbcd_solver::NoObserver)
        .unwrap();
    assert_eq!(report.dropped_intervals, 0);
    assert_eq!(report.status, Status::Converged, "{report:?}");
}

#[test]
fn a_tick_inside_a_phase_takes_one_step() {
    // An undisturbed tick: one step. A push seen at the tick converges.
    let (task, robot) = (Task::seed_walk(6), RobotFile::seed_biped());
    let mut planner = crate::common::planner(&task, &robot, rti(FIXED)).unwrap();
    planner.solve_cold().unwrap();
    // 1 cm/s off the model's prediction: below the disturbance threshold.
    let mut measured = crate::common::model_state_after(&planner, 0.02);
    measured[sbcd_model::layout::point::COM_VELOCITY + 1] += 0.01;
    let report = planner.replan(&measured, 0.02).unwrap();
    assert_eq!(report.dropped_intervals, 0);
    assert_eq!(report.iterations, 1, "{report:?}");
    let mut pushed = crate::common::model_state_after(&planner, 0.02);
    pushed[sbcd_model::layout::point::COM_VELOCITY + 1] += 0.3;
    let report = planner.replan(&pushed, 0.02).unwrap();
    assert_eq!(report.status, Status::Converged, "{report:?}");
}

#[test]
fn real_time_iteration_refuses_the_whole_schedule() {
    assert!(matches!(
        rti(ReplanBarrier::Schedule).validate(),
        Err(PlannerError::InvalidSetting {
            field: "real_time_iteration",
            ..
        })
    ));
    assert!(rti(ReplanBarrier::WarmInteriorPoint).validate().is_ok());
}
