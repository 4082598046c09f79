//! What the CLI tests share: paths into the repository's data, scratch
//! folders, and running `sbcd` (a panic fails the test whatever it checks).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A file under the repository's `data/`.
pub fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(path)
}

/// `name` in this test run's scratch folder for `group` (created). The
/// folder is named by the process id and the run's start time, so that a
/// folder an earlier run left behind under a reused process id is never
/// this run's.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    static RUN: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    let run = RUN.get_or_init(|| {
        let start = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        format!("{}-{start}", std::process::id())
    });
    let dir = std::env::temp_dir().join(format!("sbcd-cli-{group}-{run}"));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs `sbcd ARGS` to its end.
pub fn run(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_sbcd"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("panicked"),
        "sbcd {args:?} panicked:\n{stderr}"
    );
    out
}

/// Runs `sbcd ARGS`; returns (exit code, stdout, stderr).
pub fn sbcd(args: &[&str]) -> (i32, String, String) {
    let out = run(args);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `sbcd ARGS`, whose stdout must be one JSON object; returns (exit code, it).
pub fn sbcd_json(args: &[&str]) -> (i32, serde_json::Value) {
    let (code, stdout, stderr) = sbcd(args);
    let value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| {
        panic!("stdout of {args:?} is not one JSON object ({e}):\n{stdout}\n{stderr}")
    });
    (code, value)
}

/// Runs `sbcd ARGS`, waits until `log` holds `min_bytes`, sends each of
/// `signals` (`"INT"`, `"TERM"`, …) in turn and returns what it printed.
pub fn interrupted_run(args: &[&str], log: &Path, min_bytes: u64, signals: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_sbcd"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while std::fs::metadata(log).map(|m| m.len()).unwrap_or(0) < min_bytes {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "sbcd {args:?} never logged {min_bytes} bytes"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for signal in signals {
        let sent = Command::new("kill")
            .args([&format!("-{signal}"), &child.id().to_string()])
            .status()
            .unwrap();
        assert!(sent.success());
    }
    child.wait_with_output().unwrap()
}
