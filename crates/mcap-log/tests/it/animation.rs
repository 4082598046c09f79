//! The animation plays the plan at its real speed: frames every 20 ms of
//! plan time (log time = t) plus one at the last knot, the CoM starts and
//! ends at the knots' CoM, stance feet stay put while swing feet move
//! between their knot positions on a lifted arc, and stance ends show forces.
//! What does not move (the surfaces, the whole CoM path) is one message on
//! `/animation/plan` at the first frame; the frames themselves never draw
//! the ground. The file is zstd-compressed by default.

use crate::common;
use sbcd_mcap::{ANIMATION_RATE_HZ, AnimationWriter};
use sbcd_model::layout::StateView;
use sbcd_solver::Rollout;
use serde_json::Value;

#[test]
fn animation_plays_the_plan_in_real_time() {
    let n = 4;
    let tau = 0.6;
    let dir = common::scratch_dir("animation");
    let path = dir.join("plan.mcap");
    let (states, inputs) = common::rollout(n, tau, 0.0, 2);
    let scene = common::scene(n);
    let swing_height = scene.model.params().swing_height;
    let writer = AnimationWriter::create(&path, false, scene, &common::info()).unwrap();
    let summary = writer
        .write_plan(Rollout {
            states: &states,
            inputs: &inputs,
        })
        .unwrap();
    let duration = n as f64 * tau;
    assert!((summary.duration_s - duration).abs() < 1e-12);
    let expected_frames = (duration * ANIMATION_RATE_HZ).round() as u64 + 1;
    assert_eq!(summary.frames, expected_frames);

    let bytes = common::read_file(&path);
    assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    let (messages, complete) = common::read_messages(&bytes);
    assert!(complete);
    let frames = common::json_on(&messages, "/animation/state");
    let times: Vec<u64> = messages
        .iter()
        .filter(|m| m.topic == "/animation/state")
        .map(|m| m.log_time)
        .collect();
    assert_eq!(frames.len() as u64, expected_frames);
    assert_eq!(
        messages
            .iter()
            .filter(|m| m.topic == "/animation/scene")
            .count() as u64,
        expected_frames
    );
    assert_eq!(
        messages.iter().filter(|m| m.topic == "/tf").count() as u64,
        expected_frames
    );
    let plan: Vec<_> = messages
        .iter()
        .filter(|m| m.topic == "/animation/plan")
        .collect();
    assert_eq!(plan.len(), 1);
    assert_eq!(plan[0].log_time, 0);
    let plan: Value = plan[0].data.clone();
    let ids: Vec<&str> = plan["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["surfaces", "com_path"]);
    assert_eq!(
        plan["entities"][1]["lines"][0]["points"]
            .as_array()
            .unwrap()
            .len() as u64,
        expected_frames
    );
    for m in messages.iter().filter(|m| m.topic == "/animation/scene") {
        assert!(
            !m.data.to_string().contains("\"surfaces\""),
            "a frame draws the ground"
        );
    }
    let chunks = mcap::Summary::read(&bytes).unwrap().unwrap().chunk_indexes;
    assert!(chunks.iter().all(|c| c.compression == "zstd"));
    for (j, (t, f)) in times.iter().zip(&frames).enumerate() {
        let plan_t = f["time"].as_f64().unwrap();
        assert_eq!(*t, (plan_t * 1e9).round() as u64, "log time is plan time");
        assert!((plan_t - j as f64 / ANIMATION_RATE_HZ).abs() < 1e-9);
    }

    let com = |f: &Value| {
        [
            f["com_x"].as_f64().unwrap(),
            f["com_y"].as_f64().unwrap(),
            f["com_z"].as_f64().unwrap(),
        ]
    };
    let first = StateView::new(states[0].as_slice()).com();
    let last = StateView::new(states[n].as_slice()).com();
    let c0 = com(&frames[0]);
    let c1 = com(frames.last().unwrap());
    for a in 0..3 {
        assert!((c0[a] - first[a]).abs() < 1e-12);
        assert!((c1[a] - last[a]).abs() < 1e-12);
    }

    // Interval 1 (0.6–1.2 s): right stance, left swing from x = 0 to 0.4; mid-swing at 0.9 s.
    let mid = &frames[(0.9 * ANIMATION_RATE_HZ).round() as usize];
    assert_eq!(mid["interval"], 1);
    let right = &mid["ends"][0];
    let left = &mid["ends"][1];
    assert_eq!(right["contact"], 0);
    assert_eq!(left["contact"], -1);
    assert!(right["position_x"].as_f64().unwrap().abs() < 1e-12);
    assert!((left["position_x"].as_f64().unwrap() - 0.2).abs() < 1e-9);
    assert!(
        (left["position_z"].as_f64().unwrap() - swing_height).abs() < 1e-9,
        "swing foot at the arc's peak"
    );
    assert!(right["force_z"].as_f64().unwrap() > 10.0);
    assert_eq!(left["force_norm"], 0.0);
    std::fs::remove_dir_all(dir).unwrap();
}
