//! Guards: malformed, truncated, wrong-typed or inconsistent problem and task
//! files are rejected with a message naming the file, the field and the
//! value; nothing panics.

use std::path::{Path, PathBuf};

use sbcd_io::files::{FileError, ProblemFile, parse_json};
use sbcd_io::task::Task;
use sbcd_ocp::SbcdProblem;

fn walk_problem_json() -> serde_json::Value {
    let definition = Task::seed_walk(2)
        .instantiate(&sbcd_io::task::RobotFile::seed_biped())
        .unwrap();
    serde_json::to_value(ProblemFile::from_definition(&definition)).unwrap()
}

/// Parses and validates `text` as a problem file; the error's message.
fn problem_error(text: &str) -> String {
    let file = Path::new("bad.json");
    let result: Result<SbcdProblem, FileError> = parse_json::<ProblemFile>(file, text)
        .and_then(|p| p.to_problem().map_err(|e| FileError::invalid(file, e)));
    match result {
        Ok(_) => panic!("accepted a bad problem"),
        Err(e) => e.to_string(),
    }
}

fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v = walk_problem_json();
    edit(&mut v);
    problem_error(&v.to_string())
}

#[test]
fn truncated_and_malformed_json() {
    let text = walk_problem_json().to_string();
    let e = problem_error(&text[..text.len() / 2]);
    assert!(e.starts_with("bad.json"), "{e}");
    assert!(e.contains("EOF"), "{e}");
    let e = problem_error("{ not json");
    assert!(e.contains("bad.json"), "{e}");
}

#[test]
fn wrong_types_and_unknown_fields_name_the_path() {
    let e = edited(|v| v["limits"]["friction"] = "high".into());
    assert!(
        e.contains("limits.friction") && e.contains("\"high\""),
        "{e}"
    );
    let e = edited(|v| v["reference"]["states"][1]["com"][2] = serde_json::Value::Bool(true));
    assert!(e.contains("reference.states[1].com[2]"), "{e}");
    let e = edited(|v| v["limits"]["frict"] = 0.5.into());
    assert!(e.contains("frict"), "{e}");
}

#[test]
fn inconsistent_values_name_the_field_and_value() {
    let e = edited(|v| v["limits"]["duration"] = serde_json::json!([2.0, 1.0]));
    assert!(e.contains("limits.duration") && e.contains("2.0"), "{e}");
    let e = edited(|v| v["weights"]["state"]["com"][1] = (-1.0).into());
    assert!(e.contains("weights.state[1]") && e.contains("-1"), "{e}");
    let e = edited(|v| v["contacts"][1][0] = 3.into());
    assert!(e.contains("contacts[1][0]") && e.contains('3'), "{e}");
    let e = edited(|v| {
        v["contacts"].as_array_mut().unwrap().pop();
    });
    assert!(
        e.contains("reference.inputs") || e.contains("reference.states"),
        "{e}"
    );
    let e = edited(|v| v["initial_state"]["base"] = serde_json::json!([2.0, 0.0, 0.0, 0.0]));
    assert!(e.contains("initial_state"), "{e}");
    let e = edited(|v| v["robot"]["mass"] = (-10.0).into());
    assert!(e.contains("mass"), "{e}");
    let e = edited(|v| v["format"] = "sbcd-problem/9".into());
    assert!(e.contains("format"), "{e}");
    // Version 1's bounded barrier is gone: the field is refused by name.
    let e = edited(|v| v["barrier"]["saturation"] = 0.3.into());
    assert!(e.contains("barrier.saturation") && e.contains("0.3"), "{e}");
    let e = edited(|v| v["barrier"]["mode"] = "penalty".into());
    assert!(e.contains("barrier.mode") && e.contains("penalty"), "{e}");
    let e = edited(|v| v["barrier"]["final_weight"] = 1.0.into());
    assert!(e.contains("barrier.final_weight") && e.contains('1'), "{e}");
    let e = edited(|v| v["model"]["swing_height"] = (-0.1).into());
    assert!(
        e.contains("model.swing_height") && e.contains("-0.1"),
        "{e}"
    );
    let e = edited(|v| v["model"]["rotation_scheme"] = "rk4".into());
    assert!(
        e.contains("model.rotation_scheme") && e.contains("rk4") && e.contains("midpoint"),
        "{e}"
    );
    // Version 1 has no scheme (it is first order): the field is refused by name.
    let e = edited(|v| {
        v["format"] = "sbcd-problem/1".into();
        v["barrier"] = serde_json::json!({"weight": 1.0, "threshold": 1e-4});
    });
    assert!(
        e.contains("model.rotation_scheme") && e.contains("midpoint") && e.contains("version 2"),
        "{e}"
    );
    let e = edited(|v| v["interior_rows"] = "yes".into());
    assert!(
        e.contains("interior_rows") && e.contains("\"yes\"") && e.contains("boolean"),
        "{e}"
    );
    // Version 1 has no rows inside the intervals: the field is refused by name.
    let e = edited(|v| {
        v["format"] = "sbcd-problem/1".into();
        v["barrier"] = serde_json::json!({"weight": 1.0, "threshold": 1e-4});
        v["model"]
            .as_object_mut()
            .unwrap()
            .remove("rotation_scheme");
        v["interior_rows"] = true.into();
    });
    assert!(
        e.contains("interior_rows") && e.contains("true") && e.contains("version 2"),
        "{e}"
    );
}

#[test]
fn task_files_report_missing_robot_and_bad_phases() {
    let dir = std::env::temp_dir().join(format!("sbcd-bad-task-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut task = serde_json::to_value(Task::seed_walk(2)).unwrap();
    task["robot"] = "missing-robot.json".into();
    let path: PathBuf = dir.join("task.json");
    std::fs::write(&path, task.to_string()).unwrap();
    let e = Task::load(&path).unwrap_err().to_string();
    assert!(e.contains("missing-robot.json"), "{e}");

    let mut task = serde_json::to_value(Task::seed_walk(2)).unwrap();
    task["reference"]["end"] = "stop".into();
    std::fs::write(&path, task.to_string()).unwrap();
    let e = Task::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("reference.end") && e.contains("stop") && e.contains("rest"),
        "{e}"
    );

    let robot = sbcd_io::task::RobotFile::seed_biped();
    let mut task = Task::seed_walk(2);
    task.reference.phases[1].contacts[0] = Some(3);
    let e = task.instantiate(&robot).unwrap_err().to_string();
    assert!(
        e.contains("reference.phases[1].contacts[0]") && e.contains('3'),
        "{e}"
    );
    let mut task = Task::seed_walk(2);
    task.reference.phases[2].duration = -1.0;
    let e = task.instantiate(&robot).unwrap_err().to_string();
    assert!(
        e.contains("reference.phases[2].duration") && e.contains("-1"),
        "{e}"
    );
    let mut task = Task::seed_walk(2);
    task.reference.phase_count = Some(1_000_000_000);
    let e = task.instantiate(&robot).unwrap_err().to_string();
    assert!(e.contains("reference.phase_count"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
