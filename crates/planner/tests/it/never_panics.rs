//! Guards: a replan that cannot converge (a tiny deadline, a one-iteration
//! cap, a measured state far from anything the plan expected) returns its
//! best plan with a status saying so, never a panic and never an error.

use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::point;
use sbcd_planner::{Planner, PlannerSettings};
use sbcd_solver::Status;

fn planner(settings: PlannerSettings) -> Planner {
    let mut p =
        crate::common::planner(&Task::seed_walk(2), &RobotFile::seed_biped(), settings).unwrap();
    p.solve_cold().unwrap();
    p
}

#[test]
fn a_tiny_deadline_stops_the_replan_with_a_status() {
    let mut p = planner(PlannerSettings {
        cold_max_iterations: Some(10),
        deadline_s: Some(1e-9),
        ..PlannerSettings::default()
    });
    let x = p.states()[1].clone();
    let tau = p.inputs()[0][0];
    let report = p.replan(x.as_slice(), tau).unwrap();
    assert_eq!(report.status, Status::Deadline, "{report:?}");
    assert_eq!(report.dropped_intervals, 1);
    assert!(p.states().iter().all(|s| s.iter().all(|v| v.is_finite())));
}

#[test]
fn wild_measured_states_give_a_status_not_a_panic() {
    let mut p = planner(PlannerSettings {
        max_iterations: 3,
        cold_max_iterations: Some(10),
        ..PlannerSettings::default()
    });
    let tau = p.inputs()[0][0];
    let cases: [(usize, f64); 4] = [
        (point::COM + 2, 5.0),       // 5 m above the ground
        (point::COM_VELOCITY, 50.0), // 50 m/s forward
        (point::ANGULAR_MOMENTUM, 1e3),
        (point::COM + 1, -3.0), // 3 m to the side of the feet
    ];
    for (entry, value) in cases {
        let mut x = p.states()[1].clone();
        x[entry] += value;
        let report = p.replan(x.as_slice(), tau).unwrap();
        assert!(!report.status.is_converged(), "entry {entry}: {report:?}");
        // The cap holds for the first solve and for each of its two
        // retries (from the warm start and from the reference).
        assert!(report.iterations <= 3 * 3, "{report:?}");
        // The plan handed back starts at the measured state.
        assert_eq!(p.states()[0], x);
    }
}
