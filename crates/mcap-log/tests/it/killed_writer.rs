//! A solve killed mid-way leaves a file whose complete iterations a reader
//! recovers without the summary: each iteration is its own chunk, flushed
//! by the writer thread as soon as it is written. The test re-runs its own
//! binary as a child that logs forever, kills it with SIGKILL, and reads
//! the truncated file.

use crate::common;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sbcd_mcap::{ITERATION_PERIOD_NS, McapObserver};
use sbcd_solver::{Observer, Rollout};

const WRITER_ENV: &str = "SBCD_MCAP_TEST_KILLED_WRITER";
const N: usize = 12;

/// The child: logs iterations until killed.
fn run_writer_forever(path: &str) -> ! {
    let mut observer =
        McapObserver::create(path, false, common::scene(N), &common::info()).unwrap();
    for i in 0.. {
        let (states, inputs) = common::rollout(N, 0.5, 0.01, i as u64);
        observer.observe(
            &common::iteration_info(i),
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        );
        std::thread::sleep(Duration::from_millis(3));
    }
    unreachable!()
}

#[test]
fn killed_writer_leaves_complete_iterations_readable() {
    if let Ok(path) = std::env::var(WRITER_ENV) {
        run_writer_forever(&path);
    }
    let dir = common::scratch_dir("killed");
    let path = dir.join("killed.mcap");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "killed_writer::killed_writer_leaves_complete_iterations_readable",
            "--nocapture",
        ])
        .env(WRITER_ENV, &path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();

    // Wait until the child has written a few iterations.
    let start = Instant::now();
    loop {
        let bytes = std::fs::read(&path).unwrap_or_default();
        let (messages, _) = common::read_messages(&bytes);
        if messages.iter().filter(|m| m.topic == "/tf").count() >= 10 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "child wrote too little"
        );
        assert!(child.try_wait().unwrap().is_none(), "child exited early");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let bytes = common::read_file(&path);
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
    let (messages, _) = common::read_messages(&bytes);
    // Whole iterations: four per-iteration topics (and notes) per log time
    // 0, ITERATION_PERIOD_NS, …, in order; only the last iteration may be partial (a kill
    // inside its chunk's write).
    let mut iterations: Vec<(u64, Vec<&str>)> = Vec::new();
    // Reading decodes every message.
    for m in &messages {
        match iterations.last_mut() {
            Some((t, topics)) if *t == m.log_time => topics.push(&m.topic),
            _ => iterations.push((m.log_time, vec![&m.topic])),
        }
    }
    assert!(iterations.len() >= 10);
    let complete = iterations.len() - 1;
    for (i, (t, topics)) in iterations.iter_mut().enumerate() {
        assert_eq!(*t, i as u64 * ITERATION_PERIOD_NS);
        topics.sort();
        topics.retain(|t| *t != "/solver/log");
        if i < complete {
            assert_eq!(
                *topics,
                [
                    "/rollout/scene",
                    "/rollout/state",
                    "/solver/iteration",
                    "/tf"
                ]
            );
        }
    }

    // Wherever the kill lands, the reader returns a prefix of the messages,
    // each intact: cut the file at many offsets, including inside chunks.
    let stride = (bytes.len() / 300).max(1);
    let mut last = 0;
    for cut in (0..bytes.len()).step_by(stride) {
        let (recovered, _) = common::read_messages(&bytes[..cut]);
        assert!(
            recovered.len() >= last,
            "cut at {cut}: fewer messages than a shorter cut"
        );
        for (r, m) in recovered.iter().zip(&messages) {
            assert_eq!(
                (r.log_time, &r.topic, &r.raw),
                (m.log_time, &m.topic, &m.raw),
                "cut at {cut}"
            );
        }
        last = recovered.len();
    }
    assert!(last + 5 >= messages.len());
    std::fs::remove_dir_all(dir).unwrap();
}
