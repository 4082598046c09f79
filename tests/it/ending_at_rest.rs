//! Guards: every task of `data/tasks/` that says it ends standing
//! (`"end": "rest"`), solved cold, ends at rest at its reference end: the
//! final CoM speed at most 0.02 m/s, the final angular momentum at most
//! 0.02 kg m²/s, and the final CoM within 2.5 cm of the reference's.

use std::path::PathBuf;

use sbcd_io::task::{Task, TaskEnd};
use sbcd_model::layout::StateView;
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{NoObserver, Problem, Solver};

#[test]
fn tasks_that_end_standing_end_at_rest() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/tasks");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    let mut at_rest = 0;
    for path in &paths {
        let (task, robot) = Task::load(path).unwrap();
        if task.reference.end != TaskEnd::Rest {
            continue;
        }
        at_rest += 1;
        let problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
        let (states, inputs) = problem.reference_guess();
        let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
        let report = solver
            .solve(&problem, &states, &inputs, &mut NoObserver)
            .unwrap();
        assert!(
            report.status.is_converged(),
            "{}: {}",
            task.name,
            report.status
        );
        let n = problem.horizon();
        let last = StateView::new(solver.states()[n].as_slice());
        let reference = StateView::new(problem.definition().reference_states[n].as_slice());
        let (speed, momentum) = (last.com_velocity().norm(), last.angular_momentum().norm());
        let off = (last.com() - reference.com()).norm();
        eprintln!(
            "{}: final speed {speed:.2e} m/s, momentum {momentum:.2e} kg m²/s, {off:.4} m from the reference end",
            task.name
        );
        assert!(speed <= 0.02, "{}: ends at {speed} m/s", task.name);
        assert!(
            momentum <= 0.02,
            "{}: ends with momentum {momentum}",
            task.name
        );
        assert!(
            off <= 0.025,
            "{}: ends {off} m from its reference end",
            task.name
        );
    }
    // The shipped scenes that end on their feet: backflip, gallop, both gaps,
    // long jump, stairs, still, turn-90.
    assert!(at_rest >= 8, "only {at_rest} tasks end at rest");
}
