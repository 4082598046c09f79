//! Non-finite numbers never reach the JSON: a non-finite iteration figure
//! is left out and named in `non_finite`, a non-finite rollout value is
//! written as 0 and counted in `non_finite_values`; the log's and the
//! scene's text say `non-finite` (and `none` for a problem without
//! constraints) instead of printing NaN or infinity, and the log warns.

use crate::common;
use sbcd_mcap::McapObserver;
use sbcd_solver::{Observer, Rollout};

#[test]
fn non_finite_values_are_never_written() {
    let n = 4;
    let dir = common::scratch_dir("non-finite");
    let path = dir.join("solve.mcap");
    let mut observer =
        McapObserver::create(&path, false, common::scene(n), &common::info()).unwrap();
    let (mut states, mut inputs) = common::rollout(n, 0.5, 0.0, 7);
    states[2][0] = f64::NAN;
    inputs[1][0] = f64::INFINITY;
    let mut info = common::iteration_info(0);
    info.min_constraint = f64::INFINITY; // a problem without constraints
    info.merit = f64::NAN;
    observer.observe(
        &info,
        Rollout {
            states: &states,
            inputs: &inputs,
        },
    );
    observer.finish().unwrap();

    let bytes = common::read_file(&path);
    let (messages, complete) = common::read_messages(&bytes);
    assert!(complete);
    // Scene, figures, arrays, frames; the start note and the warning.
    assert_eq!(messages.len(), 6);
    for m in messages.iter().filter(|m| m.encoding == "json") {
        let text = String::from_utf8(m.raw.clone()).unwrap();
        for word in ["NaN", "nan", "inf", "Infinity", "null"] {
            assert!(!text.contains(word), "{} contains {word}", m.topic);
        }
    }
    let iteration = common::json_on(&messages, "/solver/iteration").remove(0);
    assert!(iteration.get("min_constraint").is_none());
    assert!(iteration.get("merit").is_none());
    assert_eq!(
        iteration["non_finite"],
        serde_json::json!(["merit", "min_constraint"])
    );
    assert_eq!(iteration["cost"], 1000.0);

    let notes = common::json_on(&messages, "/solver/log");
    assert!(
        notes[0]["message"]
            .as_str()
            .unwrap()
            .contains("smallest constraint value none"),
        "{}",
        notes[0]
    );
    assert_eq!(notes[1]["level"], "WARNING");
    assert_eq!(
        notes[1]["message"],
        "iteration 0: non-finite figures: merit"
    );

    let state = common::json_on(&messages, "/rollout/state").remove(0);
    assert_eq!(state["non_finite_values"], 2);
    assert_eq!(state["com_x"][2], 0.0);
    assert_eq!(state["duration"][1], 0.0);
    std::fs::remove_dir_all(dir).unwrap();
}
