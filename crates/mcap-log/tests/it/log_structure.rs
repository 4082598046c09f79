//! A finished iteration log has a summary (statistics, chunk indexes), one
//! message per topic per iteration (iterations + 1 with the initial guess),
//! shared and strictly increasing log times at 100 ms steps, the metadata
//! records and the problem attachment.

use crate::common;
use std::collections::BTreeMap;

use sbcd_mcap::{
    ITERATION_PERIOD_NS, McapObserver, ROLLOUT_SCENE_TOPIC, ROLLOUT_STATE_TOPIC,
    SOLVER_ITERATION_TOPIC,
};
use sbcd_solver::{Observer, ObserverAction, Rollout};

#[test]
fn finished_log_has_summary_counts_and_increasing_times() {
    let n = 8;
    let iterations = 5; // plus iteration 0
    let dir = common::scratch_dir("structure");
    let path = dir.join("solve.mcap");
    let mut observer =
        McapObserver::create(&path, false, common::scene(n), &common::info()).unwrap();
    for i in 0..=iterations {
        let (states, inputs) = common::rollout(n, 0.5, 0.01, i as u64);
        let action = observer.observe(
            &common::iteration_info(i),
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        );
        assert_eq!(action, ObserverAction::Continue);
    }
    let summary = observer.finish().unwrap();
    assert_eq!(summary.iterations, iterations as u64 + 1);
    assert_eq!(summary.messages, 3 * (iterations as u64 + 1));

    let bytes = common::read_file(&path);
    let file_summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section present");
    let stats = file_summary.stats.as_ref().expect("statistics present");
    assert_eq!(stats.message_count, 3 * (iterations as u64 + 1));
    assert_eq!(stats.channel_count, 3);
    assert_eq!(stats.attachment_count, 1);
    assert_eq!(stats.metadata_count, 3);
    // One chunk per iteration, each indexed.
    assert_eq!(file_summary.chunk_indexes.len(), iterations + 1);
    assert_eq!(
        stats.message_end_time,
        iterations as u64 * ITERATION_PERIOD_NS
    );

    let (messages, complete) = common::read_messages(&bytes);
    assert!(complete);
    let mut by_topic: BTreeMap<&str, Vec<u64>> = BTreeMap::new();
    for m in &messages {
        by_topic
            .entry(m.topic.as_str())
            .or_default()
            .push(m.log_time);
    }
    let expected: Vec<u64> = (0..=iterations as u64)
        .map(|i| i * ITERATION_PERIOD_NS)
        .collect();
    for topic in [
        ROLLOUT_SCENE_TOPIC,
        SOLVER_ITERATION_TOPIC,
        ROLLOUT_STATE_TOPIC,
    ] {
        assert_eq!(by_topic[topic], expected, "log times of {topic}");
    }
    assert_eq!(by_topic.len(), 3);

    // The solver's iteration number travels in the messages.
    let iteration_numbers: Vec<u64> = messages
        .iter()
        .filter(|m| m.topic == SOLVER_ITERATION_TOPIC)
        .map(|m| {
            serde_json::from_str::<serde_json::Value>(&m.data).unwrap()["iteration"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(
        iteration_numbers,
        (0..=iterations as u64).collect::<Vec<_>>()
    );

    let names: Vec<&str> = file_summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, ["sbcd_log", "solver_settings", "problem_summary"]);
    let settings = mcap::read::metadata(&bytes, &file_summary.metadata_indexes[1]).unwrap();
    assert_eq!(settings.metadata["max_iterations"], "100");
    let attachment = mcap::read::attachment(&bytes, &file_summary.attachment_indexes[0]).unwrap();
    assert_eq!(attachment.name, "problem.json");
    assert_eq!(attachment.media_type, "application/json");
    assert_eq!(
        &attachment.data[..],
        common::info().problem_json.unwrap().as_bytes()
    );
    std::fs::remove_dir_all(dir).unwrap();
}
