//! The stop flag makes the observer return `Stop` after writing the
//! current iteration, and a log dropped without `finish` (e.g. after a
//! stop or a panic) is still finished with its summary; a rollout whose
//! sizes do not match the scene is reported by `finish`, not a panic.

use crate::common;
use sbcd_mcap::{McapLogError, McapObserver, StopFlag};
use sbcd_solver::{IterationInfo, Observer, ObserverAction, Rollout};

#[test]
fn stop_flag_stops_and_drop_finishes_the_file() {
    let n = 4;
    let dir = common::scratch_dir("stop");
    let path = dir.join("stopped.mcap");
    let flag = StopFlag::new();
    let mut observer = McapObserver::create(&path, false, common::scene(n), &common::info())
        .unwrap()
        .with_stop_flag(flag.clone());
    let (states, inputs) = common::rollout(n, 0.5, 0.0, 1);
    let rollout = Rollout {
        states: &states,
        inputs: &inputs,
    };
    assert_eq!(
        observer.observe(&common::iteration_info(0), rollout),
        ObserverAction::Continue
    );
    assert_eq!(
        observer.observe(&common::iteration_info(1), rollout),
        ObserverAction::Continue
    );
    flag.request_stop();
    assert_eq!(
        observer.observe(&common::iteration_info(2), rollout),
        ObserverAction::Stop
    );
    assert_eq!(observer.iterations_written(), 3);
    drop(observer);

    let bytes = common::read_file(&path);
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("drop wrote the summary");
    // Four per-iteration topics and the start note.
    assert_eq!(summary.stats.unwrap().message_count, 3 * 4 + 1);

    // Without a log the flag alone is the observer.
    let stop = StopFlag::new();
    let mut plain = |_: &IterationInfo, _: Rollout<'_>| stop.action();
    assert_eq!(
        plain.observe(&common::iteration_info(0), rollout),
        ObserverAction::Continue
    );
    stop.request_stop();
    assert_eq!(
        plain.observe(&common::iteration_info(0), rollout),
        ObserverAction::Stop
    );

    // A mismatched rollout is an error at finish, never a panic.
    let mut observer = McapObserver::create(
        dir.join("mismatch.mcap"),
        false,
        common::scene(n + 1),
        &common::info(),
    )
    .unwrap();
    assert_eq!(
        observer.observe(&common::iteration_info(0), rollout),
        ObserverAction::Continue
    );
    assert!(observer.error().is_some());
    assert!(matches!(
        observer.finish(),
        Err(McapLogError::RolloutMismatch { .. })
    ));
    std::fs::remove_dir_all(dir).unwrap();
}
