//! Loading a task or problem file into a validated problem.

use std::path::Path;

use std::path::PathBuf;

use sbcd_io::files::{FileError, FileKind, ProblemFile, SolutionFile, parse_json, read_text};
use sbcd_io::task::Task;
use sbcd_model::state::validate_flat_state;
use sbcd_ocp::{OcpError, SbcdProblem, Trajectory};

use crate::error::CliError;

/// A loaded problem and where it came from.
pub struct Loaded {
    /// The validated problem.
    pub problem: SbcdProblem,
    /// The task's name, or the problem file's stem.
    pub name: String,
    /// The files it was read from (a task and its robot, or a problem).
    pub inputs: Vec<PathBuf>,
}

/// Reads `file` as a task (`sbcd-task/2` or `/1`) or a problem
/// (`sbcd-problem/2` or `/1`), by its `format` tag: a broken file is
/// reported as the kind it says it is.
pub fn load(file: &Path) -> Result<Loaded, CliError> {
    let text = read_text(file)?;
    let (definition, name, inputs) = match FileKind::of(file, &text)? {
        FileKind::Task => {
            let (task, robot) = Task::load(file)?;
            let definition = task
                .instantiate(&robot)
                .map_err(|e| FileError::invalid(file, e))?;
            let robot_file = task.robot_path(file);
            (definition, task.name, vec![file.to_path_buf(), robot_file])
        }
        FileKind::Problem => {
            let problem: ProblemFile = parse_json(file, &text)?;
            let definition = problem
                .to_definition()
                .map_err(|e| FileError::invalid(file, e))?;
            let name = file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (definition, name, vec![file.to_path_buf()])
        }
        other => {
            return Err(CliError::Input(format!(
                "{}: format: a {other:?} file; expected a task or a problem file",
                file.display()
            )));
        }
    };
    let problem = SbcdProblem::new(definition).map_err(|e| FileError::invalid(file, e))?;
    Ok(Loaded {
        problem,
        name,
        inputs,
    })
}

/// Reads a solution file's states and inputs for `problem`.
pub fn load_solution(file: &Path, problem: &SbcdProblem) -> Result<Trajectory, CliError> {
    let text = read_text(file)?;
    if FileKind::of(file, &text)? != FileKind::Solution {
        return Err(CliError::Input(format!(
            "{}: format: expected a solution file (\"sbcd-solution/2\")",
            file.display()
        )));
    }
    let solution: SolutionFile = parse_json(file, &text)?;
    let (states, inputs) = solution
        .to_flat(&problem.layout())
        .map_err(|e| FileError::invalid(file, e))?;
    let n_ends = problem.layout().n_ends;
    for (k, x) in states.iter().enumerate() {
        validate_flat_state(x.as_slice(), n_ends).map_err(|e| {
            FileError::invalid(
                file,
                OcpError {
                    field: format!("states[{k}]"),
                    value: String::new(),
                    reason: e.to_string(),
                },
            )
        })?;
    }
    for (k, u) in inputs.iter().enumerate() {
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(CliError::Input(format!(
                "{}: inputs[{k}][{i}] = {}: must be finite",
                file.display(),
                u[i]
            )));
        }
    }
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
