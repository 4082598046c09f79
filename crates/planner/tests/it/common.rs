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
