//! Guards: a replan whose solve fails (or whose warm-barrier solve reaches
//! its cap) is solved once more from the same warm start with the problem's
//! own barrier schedule (`PlannerSettings::retry_regularization`) and says
//! so in its report, with both solves' iterations; a replan that converges,
//! or a planner without the retry, solves once.

use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::point;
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
fn a_failed_replan_is_retried_once() {
    let mut p = planner(Some(1e2));
    let tau = p.input_now()[0];
    let x = overflowing_state(&p);
    let report = p.replan(&x, tau).unwrap();
    assert!(
        matches!(report.status, Status::NonFinite { .. }),
        "{report:?}"
    );
    assert!(report.retried);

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
    assert!(report.retried, "{report:?}");
    let barrier = p.problem().solver_settings().barrier;
    assert_eq!(
        first_weights,
        [barrier.final_weight, barrier.weight],
        "the warm start, then the whole schedule"
    );
}
