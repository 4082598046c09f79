//! Loading a task or problem file into a validated problem.

use std::path::Path;

use sbcd_io::files::{FileError, ProblemFile, SolutionFile, parse_json, read_text};
use sbcd_io::task::{Task, is_task};
use sbcd_ocp::{SbcdProblem, Trajectory};

use crate::error::CliError;

/// A loaded problem and where it came from.
pub struct Loaded {
    /// The validated problem.
    pub problem: SbcdProblem,
    /// The task's name, or the problem file's stem.
    pub name: String,
}

/// Reads `file` as a task (`sbcd-task/2` or `/1`) or a problem (`sbcd-problem/2` or `/1`).
pub fn load(file: &Path) -> Result<Loaded, CliError> {
    let text = read_text(file)?;
    let (definition, name) = if is_task(&text) {
        let (task, robot) = Task::load(file)?;
        let definition = task
            .instantiate(&robot)
            .map_err(|e| FileError::invalid(file, e))?;
        (definition, task.name)
    } else {
        let problem: ProblemFile = parse_json(file, &text)?;
        let definition = problem
            .to_definition()
            .map_err(|e| FileError::invalid(file, e))?;
        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        (definition, name)
    };
    let problem = SbcdProblem::new(definition).map_err(|e| FileError::invalid(file, e))?;
    Ok(Loaded { problem, name })
}

/// Reads a solution file's states and inputs for `problem`.
pub fn load_solution(file: &Path, problem: &SbcdProblem) -> Result<Trajectory, CliError> {
    let solution: SolutionFile = parse_json(file, &read_text(file)?)?;
    let (states, inputs) = solution
        .to_flat(&problem.layout())
        .map_err(|e| FileError::invalid(file, e))?;
    let horizon = problem.definition().contacts.len();
    if states.len() != horizon + 1 || inputs.len() != horizon {
        return Err(CliError::Input(format!(
            "{}: states/inputs: has {} states and {} inputs, the problem needs {} and {}",
            file.display(),
            states.len(),
            inputs.len(),
            horizon + 1,
            horizon
        )));
    }
    Ok((states, inputs))
}
