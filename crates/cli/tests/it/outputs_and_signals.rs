//! Guards: no output ever replaces an input or another output, an existing
//! one is replaced only with `--force`, and every output path is checked
//! before the solve (nothing is left behind when one is bad); SIGTERM,
//! SIGHUP and a repeated SIGINT all end the solve at the next iteration with
//! the log finished and the solution and the JSON written; malformed inputs
//! (an endless file, an unknown format tag, a negative gravity, sizes past
//! their limits) exit 2 naming the file, the field and the value.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::{data, interrupted_run, run};

fn scratch(name: &str) -> PathBuf {
    crate::common::scratch("outputs", name)
}
use std::time::{Duration, Instant};

fn refused(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "stderr lacks {n:?}:\n{stderr}");
    }
}

/// A copy of the walk task whose robot path works from the scratch folder,
/// with `edit` applied.
fn task(name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("tasks/walk.json")).unwrap()).unwrap();
    v["robot"] = data("robots/seed-biped.json").to_str().unwrap().into();
    edit(&mut v);
    let path = scratch(name);
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn an_output_never_replaces_an_input_or_another_output() {
    let input = task("input.json", |_| {});
    let before = std::fs::read(&input).unwrap();
    let out = run(&["solve", s(&input), "--out", s(&input), "--force"]);
    refused(&out, &["--out", "is the input"]);
    assert_eq!(std::fs::read(&input).unwrap(), before, "the input changed");
    // The robot file is an input too.
    let robot = data("robots/seed-biped.json");
    let out = run(&["solve", s(&input), "--export-problem", s(&robot), "--force"]);
    refused(&out, &["--export-problem", "is the input"]);
    let x = scratch("x.out");
    let out = run(&["solve", s(&input), "--out", s(&x), "--mcap", s(&x)]);
    refused(&out, &["--mcap", "is also the --out output"]);
    let out = run(&[
        "solve",
        s(&input),
        "--mcap",
        s(&x),
        "--animation",
        s(&x),
        "--force",
    ]);
    refused(&out, &["--animation", "is also the --mcap output"]);
    // The same file under another name.
    let folder = x.parent().unwrap();
    let other = folder.join(".").join("x.out");
    let out = run(&[
        "solve",
        s(&input),
        "--out",
        s(&x),
        "--export-problem",
        s(&other),
    ]);
    refused(&out, &["--export-problem", "is also the --out output"]);
}

#[test]
fn existing_and_impossible_outputs_are_refused_before_the_solve() {
    let input = task("input2.json", |_| {});
    let existing = scratch("existing.json");
    std::fs::write(&existing, "keep").unwrap();
    let out = run(&["solve", s(&input), "--out", s(&existing)]);
    refused(&out, &["--out", "already exists", "--force"]);
    assert_eq!(std::fs::read_to_string(&existing).unwrap(), "keep");
    let dangling = scratch("dangling.json");
    let _ = std::fs::remove_file(&dangling);
    std::os::unix::fs::symlink("/no/such/target", &dangling).unwrap();
    let out = run(&["solve", s(&input), "--out", s(&dangling), "--force"]);
    refused(&out, &["--out", "dangling symbolic link"]);
    // A folder as the output, and a folder that does not exist: refused at
    // once, and the valid log next to them is not left behind.
    let log = scratch("not-left-behind.mcap");
    let _ = std::fs::remove_file(&log);
    let folder = scratch("a-folder");
    std::fs::create_dir_all(&folder).unwrap();
    let start = Instant::now();
    let out = run(&[
        "solve",
        s(&input),
        "--mcap",
        s(&log),
        "--out",
        s(&folder),
        "--force",
    ]);
    refused(&out, &["--out", "is a folder"]);
    let out = run(&[
        "solve",
        s(&input),
        "--mcap",
        s(&log),
        "--out",
        "/no/such/folder/x.json",
    ]);
    refused(&out, &["--out", "does not exist"]);
    assert!(!log.exists(), "a log was left behind");
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "the checks came after a solve"
    );
    // With --force an existing output is replaced, completely.
    let out = run(&[
        "solve",
        s(&input),
        "--out",
        s(&existing),
        "--force",
        "--max-iter",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(3));
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&existing).unwrap()).unwrap();
    assert_eq!(written["format"], "sbcd-solution/2");
}

/// Starts a long solve with a log and a solution file, waits for the log to
/// grow, sends `signals` (`kill -SIG` names) and returns what it wrote.
fn interrupted(name: &str, signals: &[&str]) -> (Output, PathBuf, PathBuf) {
    // 1000 intervals: each iteration takes tens of milliseconds.
    let input = task(&format!("{name}.json"), |v| {
        v["reference"]["phase_count"] = 1000.into()
    });
    let (log, out) = (
        scratch(&format!("{name}.mcap")),
        scratch(&format!("{name}-solution.json")),
    );
    let args = [
        "solve",
        s(&input),
        "--mcap",
        s(&log),
        "--out",
        s(&out),
        "--force",
        "--json",
    ];
    (interrupted_run(&args, &log, 2_000_000, signals), log, out)
}

fn assert_stopped_and_written(name: &str, signals: &[&str]) {
    let (output, log, out) = interrupted(name, signals);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{signals:?}: {stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["status"], "stopped_by_observer", "{signals:?}");
    let solution: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(solution["status"], "stopped_by_observer");
    let bytes = std::fs::read(&log).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "{signals:?}: the log has no summary"
    );
}

#[test]
fn sigterm_ends_the_solve_and_keeps_everything() {
    assert_stopped_and_written("term", &["TERM"]);
}

#[test]
fn sighup_ends_the_solve_and_keeps_everything() {
    assert_stopped_and_written("hup", &["HUP"]);
}

#[test]
fn a_second_sigint_still_keeps_everything() {
    assert_stopped_and_written("int-twice", &["INT", "INT"]);
}

/// The input limit of `sbcd_io::files::MAX_FILE_BYTES` (64 MiB).
fn sbcd_io_limit() -> u64 {
    64 << 20
}

#[test]
fn malformed_inputs_name_the_file_field_and_value() {
    refused(
        &run(&["solve", "/dev/zero"]),
        &["/dev/zero", "regular file"],
    );
    let huge = scratch("huge.json");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(sbcd_io_limit() + 1)
        .unwrap();
    refused(&run(&["solve", s(&huge)]), &["huge.json", "input limit"]);
    std::fs::remove_file(&huge).unwrap();
    let tagged = scratch("future.json");
    std::fs::write(&tagged, r#"{"format": "sbcd-task/3", "name": "cut"#).unwrap();
    refused(
        &run(&["solve", s(&tagged)]),
        &["future.json", "format", "sbcd-task/3"],
    );
    let nan = scratch("nan.json");
    std::fs::write(&nan, r#"{"format": "sbcd-task/2", "name": NaN}"#).unwrap();
    refused(
        &run(&["solve", s(&nan)]),
        &["nan.json", "name", "line 1 column"],
    );
    let long = task("long.json", |v| {
        v["reference"]["phase_count"] = 1_000_000_000.into()
    });
    refused(
        &run(&["solve", s(&long)]),
        &["long.json", "reference.phase_count", "1000000000"],
    );
    let far = task("far.json", |v| {
        v["reference"]["phases"][1]["landing"][1][0] = 1e308.into()
    });
    refused(
        &run(&["solve", s(&far)]),
        &["far.json", "reference.phases[1].landing[1]"],
    );
    let substeps = task("substeps.json", |v| {
        v["model"]["rotation_substeps"] = 1_000_000_000_000u64.into()
    });
    refused(
        &run(&["solve", s(&substeps)]),
        &["substeps.json", "rotation_substeps", "1000000000000"],
    );
    let robot = scratch("falling-up.json");
    let mut r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("robots/seed-biped.json")).unwrap())
            .unwrap();
    r["gravity"] = (-9.81).into();
    std::fs::write(&robot, r.to_string()).unwrap();
    let up = task("up.json", |v| v["robot"] = s(&robot).into());
    refused(
        &run(&["solve", s(&up)]),
        // The robot file holds the field: the message names it, not the task.
        &["falling-up.json: gravity = -9.81"],
    );
    refused(
        &run(&["solve", s(&up), "--threads", "100000"]),
        &["falling-up.json"],
    );
    let input = task("threads.json", |_| {});
    refused(
        &run(&["solve", s(&input), "--threads", "100000"]),
        &["threads", "100000"],
    );
    refused(
        &run(&["bench", "--horizon", "10000000"]),
        &["--horizon", "10000000"],
    );
}

#[test]
fn solution_files_are_checked() {
    let task = data("tasks/walk.json");
    // A task is not a solution.
    refused(
        &run(&["linearize", s(&task), "--knot", "1", "--solution", s(&task)]),
        &["format", "solution"],
    );
    let solution = scratch("walk-solution.json");
    let out = run(&["solve", s(&task), "--out", s(&solution), "--force"]);
    assert_eq!(out.status.code(), Some(0));
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&solution).unwrap()).unwrap();
    v["states"][3]["base"] = serde_json::json!([0.0, 0.0, 0.0, 0.0]);
    let zero = scratch("zero-quaternion.json");
    std::fs::write(&zero, v.to_string()).unwrap();
    refused(
        &run(&["linearize", s(&task), "--knot", "1", "--solution", s(&zero)]),
        &["zero-quaternion.json", "states[3]"],
    );
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&solution).unwrap()).unwrap();
    v["states"][1]["com_velocity"] = serde_json::json!([1e300, 0.0, 0.0]);
    v["inputs"][1]["duration"] = 1e300.into();
    let huge = scratch("huge.json");
    std::fs::write(&huge, v.to_string()).unwrap();
    refused(
        &run(&["linearize", s(&task), "--knot", "1", "--solution", s(&huge)]),
        &["huge.json", "states[1].com_velocity[0] = 1e300"],
    );
}

#[test]
fn a_log_cut_short_is_recovered_with_a_summary() {
    let log = scratch("cut.mcap");
    let out = run(&[
        "solve",
        s(&data("tasks/walk.json")),
        "--mcap",
        s(&log),
        "--force",
        "--max-iter",
        "5",
    ]);
    assert_eq!(out.status.code(), Some(3));
    let whole = std::fs::read(&log).unwrap();
    let cut = scratch("cut-short.mcap");
    std::fs::write(&cut, &whole[..whole.len() * 2 / 3]).unwrap();
    assert!(mcap::Summary::read(&std::fs::read(&cut).unwrap()).map_or(true, |s| s.is_none()));
    // The copy never replaces the log.
    refused(
        &run(&["recover", s(&cut), "--out", s(&cut), "--force"]),
        &["is the input"],
    );
    let copy = scratch("cut-short.recovered.mcap");
    let _ = std::fs::remove_file(&copy);
    let out = run(&["recover", s(&cut), "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let messages = report["recovered"]["messages"].as_u64().unwrap();
    assert!(messages > 0);
    let bytes = std::fs::read(&copy).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("the copy has a summary");
    assert_eq!(summary.stats.unwrap().message_count, messages);
    // Every message of the copy is one the whole log has.
    let all: Vec<u64> = mcap::MessageStream::new(&whole)
        .unwrap()
        .map(|m| m.unwrap().log_time)
        .collect();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        assert!(all.contains(&m.unwrap().log_time));
    }
}
