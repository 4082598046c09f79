//! Guards: the shipped task and robot files are the seed's (docs/problem.md, section 7),
//! and a task instantiates into a problem that round-trips through the
//! problem file format unchanged.

use std::path::PathBuf;

use sbcd_io::files::{ProblemFile, parse_json};
use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::SbcdProblem;

fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(path)
}

#[test]
fn shipped_files_hold_the_seed_parameters() {
    let (still, robot) = Task::load(&data("tasks/still.json")).unwrap();
    assert_eq!(still, Task::seed_still());
    assert_eq!(robot, RobotFile::seed_biped());
    let (walk, _) = Task::load(&data("tasks/walk.json")).unwrap();
    assert_eq!(walk, Task::seed_walk(12));
    let (walk100, _) = Task::load(&data("tasks/walk-100.json")).unwrap();
    assert_eq!(walk100.reference.steps, Some(100));
}

#[test]
fn walk_task_instantiates_the_seed_problem() {
    let (task, robot) = Task::load(&data("tasks/walk.json")).unwrap();
    let definition = task.instantiate(&robot).unwrap();
    assert_eq!(definition.contacts.len(), 24);
    let problem = SbcdProblem::new(definition).unwrap();
    assert_eq!(problem.layout().nx(), 28);
    assert_eq!(problem.layout().ndx(), 25);
    assert_eq!(problem.layout().nu(), 27);
}

#[test]
fn problem_files_round_trip() {
    for name in ["tasks/walk.json", "tasks/still.json"] {
        round_trip(name);
    }
}

fn round_trip(task_file: &str) {
    let (task, robot) = Task::load(&data(task_file)).unwrap();
    let definition = task.instantiate(&robot).unwrap();
    let file = ProblemFile::from_definition(&definition);
    let text = serde_json::to_string(&file).unwrap();
    let parsed: ProblemFile = parse_json(&PathBuf::from("memory.json"), &text).unwrap();
    assert!(
        parsed == file,
        "the parsed problem file differs from the written one"
    );
    let back = parsed.to_definition().unwrap();
    assert_eq!(back.reference_states, definition.reference_states);
    assert_eq!(back.reference_inputs, definition.reference_inputs);
    assert_eq!(back.weights, definition.weights);
    assert_eq!(back.contacts, definition.contacts);
    assert_eq!(back.initial_state, definition.initial_state);
    assert_eq!(back.barrier, definition.barrier);
}
