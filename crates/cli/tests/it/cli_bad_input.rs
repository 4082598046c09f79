//! Guards: bad input to `sbcd` exits with status 2 and a message naming the
//! file, the field and the value; it never panics.

use std::path::{Path, PathBuf};

use crate::common::{data, sbcd};

fn scratch(name: &str) -> PathBuf {
    crate::common::scratch("bad", name)
}

/// Exports the still task's problem, edits its JSON, writes it, and solves it.
fn solve_edited(name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> (i32, String) {
    let exported = scratch(&format!("{name}-exported.json"));
    let (code, _, err) = sbcd(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--max-iter",
        "1",
        "--export-problem",
        exported.to_str().unwrap(),
    ]);
    assert!(code == 0 || code == 3, "export failed ({code}): {err}");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&exported).unwrap()).unwrap();
    edit(&mut v);
    let path = scratch(&format!("{name}.json"));
    std::fs::write(&path, v.to_string()).unwrap();
    let (code, _, err) = sbcd(&["solve", path.to_str().unwrap(), "--max-iter", "1"]);
    (code, err)
}

fn assert_names(code: i32, err: &str, needles: &[&str]) {
    assert_eq!(code, 2, "expected exit 2, stderr:\n{err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}:\n{err}");
    }
}

#[test]
fn missing_truncated_and_malformed_files() {
    let (code, _, err) = sbcd(&["solve", "no/such/task.json"]);
    assert_names(code, &err, &["no/such/task.json"]);
    let text = std::fs::read_to_string(data("tasks/walk.json")).unwrap();
    let truncated = scratch("truncated.json");
    std::fs::write(&truncated, &text[..text.len() / 3]).unwrap();
    let (code, _, err) = sbcd(&["solve", truncated.to_str().unwrap()]);
    assert_names(code, &err, &["truncated.json"]);
}

#[test]
fn wrong_types_and_bad_values_name_the_field() {
    let (code, err) = solve_edited("wrong-type", |v| {
        v["limits"]["stiffness_max"] = "fifty".into()
    });
    assert_names(
        code,
        &err,
        &["wrong-type.json", "limits.stiffness_max", "fifty"],
    );
    let (code, err) = solve_edited("durations", |v| {
        v["limits"]["duration"] = serde_json::json!([3.0, 1.0])
    });
    assert_names(code, &err, &["durations.json", "limits.duration", "3.0"]);
    let (code, err) = solve_edited("weights", |v| {
        v["weights"]["input"]["duration"] = (-2.0).into()
    });
    assert_names(code, &err, &["weights.json", "weights.input", "-2"]);
    let (code, err) = solve_edited("surface", |v| v["contacts"][2][1] = 7.into());
    assert_names(code, &err, &["surface.json", "contacts[2][1]", "7"]);
    let (code, err) = solve_edited("horizon", |v| {
        v["contacts"]
            .as_array_mut()
            .unwrap()
            .push(serde_json::json!([0, 0]));
    });
    assert_names(code, &err, &["horizon.json", "reference"]);
}

#[test]
fn bad_task_fields_and_flags() {
    let mut task: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("tasks/walk.json")).unwrap()).unwrap();
    task["reference"]["phase_count"] = (-3).into();
    task["robot"] = data("robots/seed-biped.json").to_str().unwrap().into();
    let path = scratch("bad-phase-count.json");
    std::fs::write(&path, task.to_string()).unwrap();
    let (code, _, err) = sbcd(&["solve", path.to_str().unwrap()]);
    assert_names(
        code,
        &err,
        &["bad-phase-count.json", "reference.phase_count", "-3"],
    );

    let (code, _, err) = sbcd(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--threads",
        "0",
    ]);
    assert_names(code, &err, &["threads"]);
    let (code, _, err) = sbcd(&[
        "linearize",
        data("tasks/still.json").to_str().unwrap(),
        "--knot",
        "9",
    ]);
    assert_names(code, &err, &["--knot", "9"]);
    let (code, _, _) = sbcd(&["solve"]);
    assert_eq!(code, 2);
    let out_dir = Path::new("/no/such/folder/solution.json");
    let (code, _, err) = sbcd(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_names(code, &err, &["/no/such/folder"]);
}
