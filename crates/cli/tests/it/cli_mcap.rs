//! Guards: `sbcd solve --mcap` writes a finished log with one message per
//! per-iteration topic per iteration and ends `/solver/log` with the stop
//! reason; Ctrl-C (SIGINT) stops the solve, still finishes the file and
//! reports the stopped status (exit 3), in the log too; bad log paths fail
//! with exit 2 before any solving.

use std::path::PathBuf;
use std::process::Command;

use crate::common::{data, interrupted_run};

fn scratch(name: &str) -> PathBuf {
    crate::common::scratch("mcap", name)
}

fn message_counts(bytes: &[u8]) -> std::collections::BTreeMap<String, u64> {
    let summary = mcap::Summary::read(bytes)
        .unwrap()
        .expect("the log has a summary");
    let stats = summary.stats.expect("the summary has statistics");
    summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), stats.channel_message_counts[&c.id]))
        .collect()
}

/// The text of the last `/solver/log` message.
fn last_note(bytes: &[u8]) -> String {
    let note = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/solver/log")
        .last()
        .expect("a solver log");
    use foxglove::Decode;
    foxglove::messages::Log::decode(&note.data[..])
        .unwrap()
        .message
}

#[test]
fn solve_log_has_one_message_per_topic_per_iteration() {
    for compression in ["none", "lz4", "zstd"] {
        let log = scratch(&format!("still-{compression}.mcap"));
        let out = Command::new(env!("CARGO_BIN_EXE_sbcd"))
            .args([
                "solve",
                data("tasks/still.json").to_str().unwrap(),
                "--mcap",
                log.to_str().unwrap(),
                "--log-compression",
                compression,
                "--force",
                "--json",
            ])
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let iterations = summary["iterations"].as_u64().unwrap();
        let bytes = std::fs::read(&log).unwrap();
        let counts = message_counts(&bytes);
        for topic in [
            "/rollout/scene",
            "/solver/iteration",
            "/rollout/state",
            "/tf",
        ] {
            assert_eq!(
                counts.get(topic),
                Some(&(iterations + 1)),
                "{compression}, {topic}: {counts:?}"
            );
        }
        let messages = mcap::MessageStream::new(&bytes).unwrap().count();
        assert_eq!(
            messages as u64,
            counts.values().sum::<u64>(),
            "{compression}: messages read back"
        );
        assert!(
            last_note(&bytes).starts_with(&format!("converged after {iterations} iterations")),
            "{compression}"
        );
    }
}

#[test]
fn ctrl_c_stops_the_solve_and_finishes_the_log() {
    let log = scratch("interrupted.mcap");
    // Interrupt once a few iterations are on disk.
    let task = data("tasks/walk-100.json");
    let args = [
        "solve",
        task.to_str().unwrap(),
        "--mcap",
        log.to_str().unwrap(),
        "--force",
        "--json",
    ];
    let out = interrupted_run(&args, &log, 200_000, &["INT"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["status"], "stopped_by_observer");
    let iterations = summary["iterations"].as_u64().unwrap();
    let bytes = std::fs::read(&log).unwrap();
    let counts = message_counts(&bytes);
    assert_eq!(
        counts.get("/solver/iteration"),
        Some(&(iterations + 1)),
        "{counts:?}"
    );
    let note = last_note(&bytes);
    assert!(note.starts_with("stopped_by_observer after"), "{note}");
}

#[test]
fn bad_log_paths_fail_before_solving() {
    let task = data("tasks/still.json");
    let existing = scratch("existing.mcap");
    std::fs::write(&existing, b"keep me").unwrap();
    for (path, needle) in [
        (PathBuf::from("/no/such/folder/log.mcap"), "/no/such/folder"),
        (existing.clone(), "existing.mcap"),
    ] {
        for flag in ["--mcap", "--animation"] {
            let out = Command::new(env!("CARGO_BIN_EXE_sbcd"))
                .args([
                    "solve",
                    task.to_str().unwrap(),
                    flag,
                    path.to_str().unwrap(),
                ])
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{flag} {}: {stderr}",
                path.display()
            );
            assert!(stderr.contains(needle), "{stderr}");
            assert!(!stderr.contains("iter "), "solving started: {stderr}");
        }
    }
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");
}
