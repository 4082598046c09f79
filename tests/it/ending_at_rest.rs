//! Guards: every task of `data/tasks/` that says it ends standing
//! (`"end": "rest"`), solved cold, ends at rest at its reference end: the
//! final CoM speed at most 0.02 m/s, the final angular momentum at most
//! 0.02 kg m²/s, and the final CoM within 2.5 cm of the reference's.

use sbcd_io::task::{Task, TaskEnd};
use sbcd_model::layout::StateView;
use sbcd_solver::Problem;

#[test]
fn tasks_that_end_standing_end_at_rest() {
    let mut at_rest = 0;
    for path in &crate::common::shipped_tasks() {
        let (task, robot) = Task::load(path).unwrap();
        if task.reference.end != TaskEnd::Rest {
            continue;
        }
        at_rest += 1;
        let (problem, solver) = crate::common::solve_task(&task, &robot);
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
