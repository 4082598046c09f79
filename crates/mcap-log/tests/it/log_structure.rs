//! A finished iteration log has a summary (statistics, chunk indexes), one
//! message per iteration on each per-iteration topic (iterations + 1 with
//! the initial guess) at shared, strictly increasing log times
//! `ITERATION_PERIOD_NS` apart,
//! notes on `/solver/log` at iteration times, the knot frames on `/tf`, the
//! metadata records and the problem attachment.

use crate::common;
use std::collections::BTreeMap;

use sbcd_mcap::{
    ITERATION_PERIOD_NS, McapObserver, ROLLOUT_SCENE_TOPIC, ROLLOUT_STATE_TOPIC, ROLLOUT_TF_TOPIC,
    SOLVER_ITERATION_TOPIC, SOLVER_LOG_TOPIC, knot_frame,
};
use sbcd_solver::{Observer, ObserverAction, Rollout};
use serde_json::Value;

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
        let mut info = common::iteration_info(i);
        // A barrier stage at iteration 3: the log notes it.
        info.barrier_weight = if i < 3 { 1.0 } else { 0.1 };
        let action = observer.observe(
            &info,
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        );
        assert_eq!(action, ObserverAction::Continue);
    }
    let summary = observer.finish().unwrap();
    assert_eq!(summary.iterations, iterations as u64 + 1);

    let bytes = common::read_file(&path);
    let file_summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("summary section present");
    let stats = file_summary.stats.as_ref().expect("statistics present");
    assert_eq!(stats.message_count, summary.messages);
    assert_eq!(stats.channel_count, 5);
    assert_eq!(stats.attachment_count, 2);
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
        ROLLOUT_TF_TOPIC,
    ] {
        assert_eq!(by_topic[topic], expected, "log times of {topic}");
    }
    // The start note at iteration 0 and the barrier stage at iteration 3.
    assert_eq!(
        by_topic[SOLVER_LOG_TOPIC],
        [0, 3 * ITERATION_PERIOD_NS],
        "log times of {SOLVER_LOG_TOPIC}"
    );
    assert_eq!(by_topic.len(), 5);
    assert_eq!(messages.len() as u64, summary.messages);
    let notes = common::json_on(&messages, SOLVER_LOG_TOPIC);
    assert!(
        notes[0]["message"]
            .as_str()
            .unwrap()
            .contains("initial guess")
    );
    assert!(
        notes[1]["message"]
            .as_str()
            .unwrap()
            .contains("barrier weight 1.000e0 -> 1.000e-1"),
        "{}",
        notes[1]
    );

    // The solver's iteration number travels in the messages.
    let iteration_numbers: Vec<u64> = common::json_on(&messages, SOLVER_ITERATION_TOPIC)
        .iter()
        .map(|m| m["iteration"].as_u64().unwrap())
        .collect();
    assert_eq!(
        iteration_numbers,
        (0..=iterations as u64).collect::<Vec<_>>()
    );

    // Every knot has its frame, chained from the world, at the knot's CoM
    // (the base orientations are identity up to 0.05 × noise about z).
    let (states, _) = common::rollout(n, 0.5, 0.01, iterations as u64);
    let last_tf = common::json_on(&messages, ROLLOUT_TF_TOPIC).pop().unwrap();
    let transforms = last_tf["transforms"].as_array().unwrap();
    assert_eq!(transforms.len(), n + 1);
    let mut pose = nalgebra::Isometry3::identity();
    for (k, t) in transforms.iter().enumerate() {
        let parent = if k == 0 {
            "world".into()
        } else {
            knot_frame(k - 1)
        };
        assert_eq!(t["parent_frame_id"], parent.as_str());
        assert_eq!(t["child_frame_id"], knot_frame(k).as_str());
        let v = |o: &Value, key: &str| o[key].as_f64().unwrap();
        let (tr, r) = (&t["translation"], &t["rotation"]);
        pose *= nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(v(tr, "x"), v(tr, "y"), v(tr, "z")),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v(r, "w"),
                v(r, "x"),
                v(r, "y"),
                v(r, "z"),
            )),
        );
        let com = nalgebra::Vector3::new(states[k][0], states[k][1], states[k][2]);
        let error = (pose.translation.vector - com).amax();
        assert!(error < 1e-5, "knot {k}: {error}");
    }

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
