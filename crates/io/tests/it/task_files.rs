//! Guards: the shipped task and robot files are the seed's (docs/problem.md,
//! section 7); the shipped still and walk, written as phases, give exactly
//! the problems of the earlier named-gait generator (frozen problem files);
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
    assert_eq!(walk100.reference.phase_count, Some(200));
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
    assert_eq!(back.params, definition.params);
}

#[test]
fn the_rows_inside_the_intervals_round_trip_and_default_off() {
    let (task, robot) = Task::load(&data("tasks/walk.json")).unwrap();
    let mut problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
    let file = |problem: &SbcdProblem| {
        let text = serde_json::to_string(&ProblemFile::of_problem(problem)).unwrap();
        parse_json::<ProblemFile>(&PathBuf::from("memory.json"), &text).unwrap()
    };
    assert_eq!(file(&problem).interior_rows, Some(false));
    problem.set_interior_rows(true);
    let on = file(&problem);
    assert_eq!(on.interior_rows, Some(true));
    assert!(on.to_problem().unwrap().interior_rows());
    let without = ProblemFile {
        interior_rows: None,
        ..on
    };
    assert!(!without.to_problem().unwrap().interior_rows());
}

#[test]
fn the_rotation_scheme_defaults_to_midpoint_and_first_order_is_kept() {
    use sbcd_model::RotationScheme;
    let robot = sbcd_io::task::RobotFile::seed_biped();
    let mut task = Task::seed_walk(2);
    assert!(task.model.rotation_scheme.is_none());
    let scheme = |t: &Task| t.instantiate(&robot).unwrap().params.rotation_scheme;
    assert_eq!(scheme(&task), RotationScheme::Midpoint);
    let mut value = serde_json::to_value(&task).unwrap();
    value["model"]["rotation_scheme"] = "first-order".into();
    task = serde_json::from_value(value).unwrap();
    assert_eq!(scheme(&task), RotationScheme::FirstOrder);
    // And the problem file says so.
    let file = ProblemFile::from_definition(&task.instantiate(&robot).unwrap());
    let text = serde_json::to_value(&file).unwrap();
    assert_eq!(text["model"]["rotation_scheme"], "first-order");
}

/// The problem a task instantiates, against a frozen problem file written
/// by the named-gait generator the phases replaced (every number to 1e-12).
fn assert_gives_frozen_problem(task_file: &str, frozen: &str) {
    let (task, robot) = Task::load(&data(task_file)).unwrap();
    let ours = ProblemFile::from_definition(&task.instantiate(&robot).unwrap());
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(frozen);
    let text = std::fs::read_to_string(&path).unwrap();
    let frozen: serde_json::Value = serde_json::from_str(&text).unwrap();
    let ours = serde_json::to_value(&ours).unwrap();
    assert_close(&ours, &frozen, "");
}

fn assert_close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: fields");
            for (k, v) in x {
                assert_close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: length");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_close(p, q, &format!("{at}[{i}]"));
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(1.0),
                "{at}: {x} vs {y}"
            );
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn shipped_walk_and_still_give_the_named_gait_problems() {
    assert_gives_frozen_problem("tasks/walk.json", "walk-problem.json");
    assert_gives_frozen_problem("tasks/still.json", "still-problem.json");
}

#[test]
fn a_task_that_ends_at_rest_weighs_its_final_velocity_and_momentum() {
    use sbcd_io::task::{REST_MOMENTUM_WEIGHT, REST_VELOCITY_WEIGHT, TaskEnd};
    use sbcd_model::layout::tangent;
    let robot = sbcd_io::task::RobotFile::seed_biped();
    let moving = Task::seed_walk(2);
    assert_eq!(moving.reference.end, TaskEnd::Moving);
    let mut value = serde_json::to_value(&moving).unwrap();
    assert!(
        value["reference"].get("end").is_none(),
        "the default is not written"
    );
    value["reference"]["end"] = "rest".into();
    let rest: Task = serde_json::from_value(value).unwrap();
    let (a, b) = (
        moving.instantiate(&robot).unwrap().weights,
        rest.instantiate(&robot).unwrap().weights,
    );
    for i in 0..3 {
        assert_eq!(
            b.terminal_state[tangent::COM_VELOCITY + i].to_bits(),
            REST_VELOCITY_WEIGHT.to_bits()
        );
        assert_eq!(
            b.terminal_state[tangent::ANGULAR_MOMENTUM + i].to_bits(),
            REST_MOMENTUM_WEIGHT.to_bits()
        );
    }
    // Nothing else changes: the running weights and the other terminal ones.
    assert_eq!(a.state, b.state);
    assert_eq!(a.input, b.input);
    let others = (0..a.terminal_state.len()).filter(|&r| {
        !(tangent::COM_VELOCITY..tangent::COM_VELOCITY + 3).contains(&r)
            && !(tangent::ANGULAR_MOMENTUM..tangent::ANGULAR_MOMENTUM + 3).contains(&r)
    });
    for r in others {
        assert_eq!(
            a.terminal_state[r].to_bits(),
            b.terminal_state[r].to_bits(),
            "row {r}"
        );
    }
}
