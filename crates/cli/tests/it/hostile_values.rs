//! Guards: hostile numbers and counts (1e308, 1e-300, 2⁶⁴ − 1, duplicate
//! names, a FIFO, a version-1 gait of 10⁹ steps) are refused with exit 2
//! within seconds, naming the file, the field as the user wrote it and the
//! value; never a panic, never `non_finite` (exit 3), never a bogus
//! `robot = ""`. Valid extremes (10 000 phases, a 245-byte output name) are
//! accepted.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::{data, run};

fn scratch(name: &str) -> PathBuf {
    crate::common::scratch("hostile", name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn read(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A copy of the seed biped, with `edit` applied, in the scratch folder.
fn robot(name: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut v = read(&data("robots/seed-biped.json"));
    edit(&mut v);
    let path = scratch(name);
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

/// A copy of the walk task on `robot` (default the seed biped), with `edit` applied.
fn task(name: &str, robot: Option<&Path>, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut v = read(&data("tasks/walk.json"));
    let seed = data("robots/seed-biped.json");
    v["robot"] = s(robot.unwrap_or(&seed)).into();
    edit(&mut v);
    let path = scratch(name);
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

/// A named edit of a file and a needle its error must hold.
type Case = (&'static str, fn(&mut Value), &'static str);

/// `sbcd ARGS` exits 2 within 5 s (1 s in release builds, see the report
/// of issue 30) and its message holds every needle.
fn refused(args: &[&str], needles: &[&str]) {
    let start = Instant::now();
    let done = run(args);
    let elapsed = start.elapsed();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        elapsed < Duration::from_secs(5),
        "{args:?} took {elapsed:?}"
    );
    assert!(!stderr.contains("robot = \"\""), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{args:?}: stderr lacks {n:?}: {stderr}");
    }
}

#[test]
fn phase_durations_past_their_bounds_are_refused_by_name() {
    for (name, value) in [("long", 1e308), ("short", 1e-300), ("overflowing", 300.0)] {
        let t = task(&format!("duration-{name}.json"), None, |v| {
            v["reference"]["phases"][1]["duration"] = value.into()
        });
        refused(
            &["solve", s(&t)],
            &[
                &format!("duration-{name}.json"),
                "reference.phases[1].duration",
            ],
        );
    }
}

#[test]
fn robot_numbers_of_1e308_name_the_robot_file_and_field() {
    let cases: [Case; 5] = [
        ("mass", |v| v["mass"] = 1e308.into(), "mass = 1e308"),
        (
            "momentum",
            |v| v["momentum_offset"] = serde_json::json!([1e308, 0.0, 0.0]),
            "momentum_offset[0] = 1e308",
        ),
        (
            "cmp",
            |v| v["ends"][0]["cmp_offset"] = serde_json::json!([1e308, 0.0, 0.0]),
            "ends[0].cmp_offset",
        ),
        ("inertia", |v| v["inertia"][0][0] = 1e308.into(), "inertia"),
        (
            "duplicate",
            |v| v["ends"][1]["name"] = "right_foot".into(),
            "ends[1].name = \"right_foot\"",
        ),
    ];
    for (name, edit, needle) in cases {
        let r = robot(&format!("robot-{name}.json"), edit);
        let t = task(&format!("on-robot-{name}.json"), Some(&r), |_| {});
        refused(&["solve", s(&t)], &[&format!("robot-{name}.json"), needle]);
    }
}

#[test]
fn task_and_problem_numbers_of_1e308_name_the_field() {
    let cases: [Case; 3] = [
        (
            "friction",
            |v| v["limits"]["friction"] = 1e308.into(),
            "limits.friction",
        ),
        (
            "extent",
            |v| {
                v["surfaces"][0]["extent"] =
                    serde_json::json!([[-1e308, -1.0], [1.0, -1.0], [1.0, 1.0]])
            },
            "surfaces[0].extent[0]",
        ),
        (
            "weight",
            |v| v["complementarity_weight"] = 1e308.into(),
            "complementarity_weight",
        ),
    ];
    for (name, edit, needle) in cases {
        let t = task(&format!("task-{name}.json"), None, edit);
        refused(&["solve", s(&t)], &[needle, "1e308"]);
    }
    // The initial CoM of a problem file.
    let problem = scratch("still-problem.json");
    let done = run(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--max-iter",
        "1",
        "--export-problem",
        s(&problem),
        "--force",
    ]);
    assert!(
        problem.exists(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let mut v = read(&problem);
    v["initial_state"]["com"][0] = 1e308.into();
    std::fs::write(&problem, v.to_string()).unwrap();
    refused(&["solve", s(&problem)], &["initial_state.com[0]", "1e308"]);
}

#[test]
fn counts_past_their_bounds_are_refused_by_flag() {
    let max = "18446744073709551615";
    refused(&["bench", "--repeats", max], &["--repeats", max, "10000"]);
    refused(
        &["check-derivatives", "--samples", max],
        &["--samples", max],
    );
    refused(&["bench", "--horizon", "10001"], &["--horizon", "10001"]);
    refused(&["bench", "--threads", "100000"], &["--threads", "100000"]);
    let still = data("tasks/still.json");
    refused(
        &["solve", s(&still), "--threads", "100000"],
        &["--threads", "100000"],
    );
}

#[test]
fn a_version_1_gait_is_checked_by_its_own_names_before_it_is_listed() {
    let mut v = read(&data("../crates/io/tests/data/walk-v1.json"));
    v["robot"] = s(&data("robots/seed-biped.json")).into();
    v["reference"]["steps"] = 1_000_000_000u64.into();
    let path = scratch("walk-v1-huge.json");
    std::fs::write(&path, v.to_string()).unwrap();
    refused(&["solve", s(&path)], &["reference.steps", "1000000000"]);
    v["reference"]["steps"] = 12.into();
    v["reference"]["phase_duration"] = 1e308.into();
    std::fs::write(&path, v.to_string()).unwrap();
    refused(&["solve", s(&path)], &["reference.phase_duration", "1e308"]);
}

#[test]
fn a_fifo_is_refused_as_an_input_and_as_an_output() {
    let fifo = scratch("input.fifo");
    let _ = std::fs::remove_file(&fifo);
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    refused(&["solve", s(&fifo)], &["input.fifo", "FIFO"]);
    let still = data("tasks/still.json");
    refused(
        &["solve", s(&still), "--mcap", s(&fifo), "--force"],
        &["--mcap", "FIFO"],
    );
    refused(
        &[
            "linearize",
            s(&still),
            "--knot",
            "0",
            "--solution",
            s(&fifo),
        ],
        &["FIFO"],
    );
}

#[test]
fn valid_extremes_are_accepted() {
    // A 245-byte output name: its temporary name stays below 255 bytes.
    let out = scratch(&format!("{}.json", "a".repeat(240)));
    let _ = std::fs::remove_file(&out);
    let still = data("tasks/still.json");
    let done = run(&["solve", s(&still), "--out", s(&out)]);
    assert_eq!(
        done.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    assert!(out.exists());
    // 10 000 phases of the walk pass the interval limit (a cycle of whole
    // phases; counted exactly, not in whole repetitions).
    let t = task("walk-10000.json", None, |v| {
        v["reference"]["phase_count"] = 10_000.into()
    });
    let done = run(&["linearize", s(&t), "--knot", "9999", "--json"]);
    assert_eq!(
        done.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let t = task("walk-10001.json", None, |v| {
        v["reference"]["phase_count"] = 10_001.into()
    });
    refused(
        &["linearize", s(&t), "--knot", "0"],
        &["phase_count", "10001 intervals"],
    );
}

#[test]
fn a_solution_entry_of_1e308_is_named_not_just_its_knot() {
    let still = data("tasks/still.json");
    let solution = scratch("still-solution.json");
    let done = run(&["solve", s(&still), "--out", s(&solution), "--force"]);
    assert_eq!(done.status.code(), Some(0));
    let mut v = read(&solution);
    v["inputs"][3]["ends"][0]["cmp_offset"][1] = 1e308.into();
    std::fs::write(&solution, v.to_string()).unwrap();
    refused(
        &[
            "linearize",
            s(&still),
            "--knot",
            "3",
            "--solution",
            s(&solution),
        ],
        &[
            "still-solution.json",
            "inputs[3].ends[0].cmp_offset[1] = 1e308",
        ],
    );
}

#[test]
fn lists_and_strings_past_their_limits_are_refused_while_parsing() {
    // 20 000 phases of a few bytes each: refused at the entry past the
    // limit, not collected first (a 64 MiB file of them took 511 MB).
    let phases = task("many-phases.json", None, |v| {
        let phase = serde_json::json!({"duration": 1.0, "contacts": [0, 0]});
        v["reference"]["phases"] = Value::Array(vec![phase; 20_000]);
    });
    refused(
        &["solve", s(&phases)],
        &["reference.phases", "more than 10001 entries"],
    );
    let contacts = task("long-contacts.json", None, |v| {
        v["reference"]["phases"][0]["contacts"] = Value::Array(vec![0.into(); 1000]);
    });
    refused(
        &["solve", s(&contacts)],
        &["reference.phases[0].contacts", "more than 16 entries"],
    );
    let name = task("long-name.json", None, |v| {
        v["name"] = "x".repeat(100_000).into()
    });
    refused(
        &["solve", s(&name)],
        &["long-name.json", "string longer than 64 KiB"],
    );
}
