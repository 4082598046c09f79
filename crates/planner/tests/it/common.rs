//! Shared by the planner's tests: a planner for a task file's problem, and
//! the seed walk's, cold-solved.

use sbcd_io::task::{RobotFile, Task};
use sbcd_planner::{Planner, PlannerError, PlannerSettings};

/// A planner over `task`'s instantiated problem and its unbounded reference.
pub fn planner(
    task: &Task,
    robot: &RobotFile,
    settings: PlannerSettings,
) -> Result<Planner, PlannerError> {
    let definition = task.instantiate(robot)?;
    let reference = task.unbounded_reference(robot).expect("a valid gait");
    Planner::new(definition, reference, settings)
}

/// A planner over the seed's 8-step walk with `settings`, its first window
/// solved cold.
pub fn cold_walk_planner(settings: PlannerSettings) -> Planner {
    let (task, robot) = (Task::seed_walk(8), RobotFile::seed_biped());
    let mut planner = planner(&task, &robot, settings).unwrap();
    planner.solve_cold().unwrap();
    planner
}

/// The state the planner's model reaches `elapsed` seconds into its plan's
/// first interval (the plant a replan inside it would measure, undisturbed).
pub fn model_state_after(planner: &Planner, elapsed: f64) -> Vec<f64> {
    use sbcd_solver::Problem;
    let problem = planner.problem();
    let mut u = planner.inputs()[0].clone();
    u[sbcd_model::layout::input::DURATION] = elapsed;
    let mut x = nalgebra::DVector::zeros(problem.state_size());
    let mut data = problem.create_knot_data(0);
    problem.step(0, &planner.states()[0], &u, &mut data, &mut x);
    x.as_slice().to_vec()
}
