//! Guards: with `ReplanBarrier::WarmInteriorPoint` a replan starts at the
//! problem's final barrier weight, from the previous plan's multipliers
//! shifted with the window, and reaches the constrained optimum that a
//! replan running the whole barrier schedule reaches, in fewer iterations.

use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{input, point};
use sbcd_planner::{Planner, PlannerSettings, ReplanBarrier};
use sbcd_solver::{IterationInfo, ObserverAction, Rollout, Status};

fn planner(barrier: ReplanBarrier) -> Planner {
    let settings = PlannerSettings {
        barrier,
        decrease_tolerance: 1e-9,
        gap_tolerance: 1e-9,
        ..PlannerSettings::default()
    };
    let mut p =
        crate::common::planner(&Task::seed_walk(6), &RobotFile::seed_biped(), settings).unwrap();
    assert!(p.solve_cold().unwrap().status.is_converged());
    p
}

#[test]
fn a_warm_replan_reaches_the_scheduled_replans_optimum() {
    let (mut warm, mut scheduled) = (
        planner(ReplanBarrier::WarmInteriorPoint),
        planner(ReplanBarrier::Schedule),
    );
    assert_eq!(warm.states(), scheduled.states(), "the same cold plan");
    let measured = warm.states()[1].as_slice().to_vec();
    let elapsed = warm.inputs()[0][input::DURATION];

    let mut weights = Vec::new();
    let mut record = |info: &IterationInfo, _: Rollout<'_>| {
        weights.push(info.barrier_weight);
        ObserverAction::Continue
    };
    let a = warm
        .replan_with_observer(&measured, elapsed, &mut record)
        .unwrap();
    let b = scheduled.replan(&measured, elapsed).unwrap();
    assert_eq!((a.status, b.status), (Status::Converged, Status::Converged));
    assert!(!a.retried);
    let last = warm.problem().solver_settings().barrier.final_weight;
    assert!(
        weights.iter().all(|w| w.to_bits() == last.to_bits()),
        "{weights:?}"
    );
    assert!(
        a.iterations < b.iterations,
        "{} vs {}",
        a.iterations,
        b.iterations
    );
    assert!(
        (a.cost - b.cost).abs() <= 1e-6 * b.cost.abs(),
        "{} vs {}",
        a.cost,
        b.cost
    );
    for (k, (xa, xb)) in warm.states().iter().zip(scheduled.states()).enumerate() {
        for axis in 0..3 {
            let (pa, pb) = (xa[point::COM + axis], xb[point::COM + axis]);
            assert!((pa - pb).abs() < 1e-4, "knot {k} axis {axis}: {pa} vs {pb}");
        }
    }
}
