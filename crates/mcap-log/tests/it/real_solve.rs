//! Driven by the real solver on the seed's still task (N = 4), the log holds
//! exactly one message per per-iteration topic for the initial guess and for
//! each iteration the solver reports, its last `/solver/iteration` matches
//! the report's final cost, and `finish_with_report` ends `/solver/log` with
//! the stop reason at the last iteration's time.

use crate::common;
use sbcd_io::task::{RobotFile, Task};
use sbcd_mcap::{
    ITERATION_PERIOD_NS, McapObserver, SOLVER_ITERATION_TOPIC, SOLVER_LOG_TOPIC, SceneConfig,
};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{Settings, Solver};

#[test]
fn real_solve_logs_every_iteration() {
    let definition = Task::seed_still()
        .instantiate(&RobotFile::seed_biped())
        .unwrap();
    let problem = SbcdProblem::new(definition).unwrap();
    let scene = SceneConfig::from_problem(&problem);
    let (states, inputs) = problem.reference_guess();

    let dir = common::scratch_dir("real");
    let path = dir.join("still.mcap");
    let mut observer = McapObserver::create(&path, false, scene, &Default::default()).unwrap();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut observer)
        .unwrap();
    let summary = observer.finish_with_report(&report).unwrap();
    assert!(report.iterations >= 1);
    assert_eq!(summary.iterations, report.iterations as u64 + 1);

    let bytes = std::fs::read(&path).unwrap();
    let file_summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = file_summary.stats.unwrap();
    assert_eq!(stats.message_count, summary.messages);
    for channel in file_summary.channels.values() {
        if channel.topic != SOLVER_LOG_TOPIC {
            assert_eq!(
                stats.channel_message_counts[&channel.id],
                report.iterations as u64 + 1,
                "{}",
                channel.topic
            );
        }
    }
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .collect();
    let last = messages
        .iter()
        .rfind(|m| m.channel.topic == SOLVER_ITERATION_TOPIC)
        .unwrap();
    let figures: serde_json::Value = serde_json::from_slice(&last.data).unwrap();
    assert_eq!(figures["iteration"], report.iterations);
    let cost = figures["cost"].as_f64().unwrap();
    assert!(
        (cost - report.cost).abs() <= 1e-9 * report.cost.abs().max(1.0),
        "{cost} vs {}",
        report.cost
    );

    let outcome = messages
        .iter()
        .rfind(|m| m.channel.topic == SOLVER_LOG_TOPIC)
        .unwrap();
    assert_eq!(outcome.log_time, last.log_time);
    assert_eq!(
        outcome.log_time,
        report.iterations as u64 * ITERATION_PERIOD_NS
    );
    let note = common::decode("protobuf", "foxglove.Log", &outcome.data).unwrap();
    let text = note["message"].as_str().unwrap();
    assert!(
        text.starts_with(&format!(
            "{} after {} iterations",
            report.status, report.iterations
        )),
        "{text}"
    );
    let levels: &[&str] = if report.status.is_converged() {
        &["INFO"]
    } else {
        &["WARNING", "ERROR"]
    };
    assert!(levels.contains(&note["level"].as_str().unwrap()), "{note}");
    std::fs::remove_dir_all(dir).unwrap();
}
