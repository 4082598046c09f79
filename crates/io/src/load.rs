//! Reading a task or problem file into a validated problem, and a solution
//! file's plan for one: what `sbcd solve`, `sbcd linearize` and the Python
//! package share, so that they accept and reject the same files with the
//! same messages.

use std::path::{Path, PathBuf};

use sbcd_model::state::validate_flat_state;
use sbcd_ocp::{OcpError, SbcdProblem, Trajectory, check_input_bounds, check_state_bounds};

use crate::files::{FileError, FileKind, ProblemFile, SolutionFile, parse_json, read_text};
use crate::task::{RobotFile, Task};

/// A validated problem and where it came from.
pub struct LoadedProblem {
    /// The validated problem.
    pub problem: SbcdProblem,
    /// The task's name, or the problem file's stem.
    pub name: String,
    /// The files it was read from (a task and its robot, or a problem).
    pub inputs: Vec<PathBuf>,
    /// The task and its robot, when `file` was a task.
    pub task: Option<(Task, RobotFile)>,
}

/// Reads `file` as a task (`sbcd-task/2` or `/1`) or a problem
/// (`sbcd-problem/2` or `/1`), by its `format` tag: a broken file is
/// reported as the kind it says it is.
pub fn load_problem(file: &Path) -> Result<LoadedProblem, FileError> {
    let text = read_text(file)?;
    match FileKind::of(file, &text)? {
        FileKind::Task => {
            let (task, robot) = Task::parse(file, &text)?;
            drop(text);
            let definition = task
                .instantiate(&robot)
                .map_err(|e| FileError::invalid(file, e))?;
            let problem = SbcdProblem::new(definition).map_err(|e| FileError::invalid(file, e))?;
            Ok(LoadedProblem {
                problem,
                name: task.name.clone(),
                inputs: vec![file.to_path_buf(), task.robot_path(file)],
                task: Some((task, robot)),
            })
        }
        FileKind::Problem => {
            let parsed: ProblemFile = parse_json(file, &text)?;
            let problem = parsed
                .to_problem()
                .map_err(|e| FileError::invalid(file, e))?;
            let name = file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Ok(LoadedProblem {
                problem,
                name,
                inputs: vec![file.to_path_buf()],
                task: None,
            })
        }
        found => Err(FileError::WrongKind {
            file: file.to_path_buf(),
            found,
            expected: "a task or a problem file",
        }),
    }
}

/// Reads a solution file's states and inputs for `problem`: every state a
/// valid point, every input finite, the problem's horizon.
pub fn load_solution(file: &Path, problem: &SbcdProblem) -> Result<Trajectory, FileError> {
    let text = read_text(file)?;
    let found = FileKind::of(file, &text)?;
    if found != FileKind::Solution {
        return Err(FileError::WrongKind {
            file: file.to_path_buf(),
            found,
            expected: "a solution file (\"sbcd-solution/2\")",
        });
    }
    let solution: SolutionFile = parse_json(file, &text)?;
    let (states, inputs) = solution
        .to_flat(&problem.layout())
        .map_err(|e| FileError::invalid(file, e))?;
    let invalid = |field: String, value: String, reason: String| {
        FileError::invalid(
            file,
            OcpError {
                field,
                value,
                reason,
            },
        )
    };
    let layout = problem.layout();
    let bad = |e: OcpError| FileError::invalid(file, e);
    for (k, x) in states.iter().enumerate() {
        let field = format!("states[{k}]");
        validate_flat_state(x.as_slice(), layout.n_ends)
            .map_err(|e| bad(OcpError::from(e).within(&field)))?;
        check_state_bounds(&field, x.as_slice(), &layout).map_err(bad)?;
    }
    for (k, u) in inputs.iter().enumerate() {
        check_input_bounds(&format!("inputs[{k}]"), u.as_slice()).map_err(bad)?;
    }
    let horizon = problem.definition().contacts.len();
    if states.len() != horizon + 1 || inputs.len() != horizon {
        return Err(invalid(
            "states/inputs".into(),
            format!("{} states and {} inputs", states.len(), inputs.len()),
            format!("the problem needs {} and {horizon}", horizon + 1),
        ));
    }
    Ok((states, inputs))
}
