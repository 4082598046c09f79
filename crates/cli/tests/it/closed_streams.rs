//! Guards: a stdout or stderr that fails never makes `sbcd` panic and never
//! skips its files: a closed pipe ends the output quietly (exit as usual),
//! a full disk on stdout exits 1 naming stdout, and the solution and log
//! are written either way.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use crate::common::data;

fn scratch(name: &str) -> PathBuf {
    let path = crate::common::scratch("streams", name);
    let _ = std::fs::remove_file(&path);
    path
}

fn sbcd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sbcd"))
}

fn still() -> String {
    data("tasks/still.json").to_str().unwrap().to_owned()
}

fn assert_solution(path: &PathBuf) {
    let text = std::fs::read_to_string(path).expect("the solution was written");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["status"], "converged");
}

#[test]
fn a_closed_stdout_ends_quietly_and_the_files_are_written() {
    let out = scratch("closed-stdout.json");
    let mut child = sbcd()
        .args(["solve", &still(), "--json", "--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader is gone before anything is printed
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert_solution(&out);
}

#[test]
fn a_stderr_closed_mid_table_still_writes_the_solution() {
    let out = scratch("closed-stderr.json");
    let walk = data("tasks/walk.json");
    let mut child = sbcd()
        .args([
            "solve",
            walk.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 100];
    child
        .stderr
        .as_mut()
        .unwrap()
        .read_exact(&mut first)
        .unwrap();
    drop(child.stderr.take()); // `| head -c 100`
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
    let text = std::fs::read_to_string(&out).expect("the solution was written");
    assert!(text.contains("sbcd-solution/2"));
}

#[test]
fn a_full_stdout_exits_1_naming_it_after_writing_the_files() {
    let out = scratch("full-stdout.json");
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let done = sbcd()
        .args(["solve", &still(), "--json", "--out", out.to_str().unwrap()])
        .stdout(full)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(done.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("stdout: cannot write"), "{stderr}");
    assert_solution(&out);
}

#[test]
fn every_command_survives_a_closed_stdout() {
    let checks: [&[&str]; 3] = [
        &["check-derivatives", "--samples", "2"],
        &[
            "bench",
            "--problem",
            "lqr",
            "--horizon",
            "4",
            "--repeats",
            "1",
            "--json",
        ],
        &["linearize", &still(), "--knot", "0", "--json"],
    ];
    for args in checks {
        let mut child = sbcd()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let mut stderr = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut stderr)
            .unwrap();
        let status = child.wait().unwrap();
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert_eq!(status.code(), Some(0), "{args:?}: {stderr}");
    }
}
