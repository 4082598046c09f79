//! Shared by the planner's tests: a planner for a task file's problem.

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
