//! Driven by the real solver on the seed's still task (N = 4), the log holds
//! exactly one message per topic for the initial guess and for each
//! iteration the solver reports, and its last `/solver/iteration` matches
//! the report's final cost.

use sbcd_io::task::{RobotFile, Task};
use sbcd_mcap::{McapObserver, SOLVER_ITERATION_TOPIC, SceneConfig};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{Settings, Solver};

#[test]
fn real_solve_logs_every_iteration() {
    let definition = Task::seed_still()
        .instantiate(&RobotFile::seed_biped())
        .unwrap();
    let problem = SbcdProblem::new(definition).unwrap();
    let scene = SceneConfig::from_problem(&problem);
    let d = problem.definition();
    let mut states = d.reference_states.clone();
    states[0] = d.initial_state.clone();
    let inputs = d.reference_inputs.clone();

    let dir = std::env::temp_dir().join(format!("sbcd-mcap-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("still.mcap");
    let mut observer = McapObserver::create(&path, false, scene, &Default::default()).unwrap();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut observer)
        .unwrap();
    let summary = observer.finish().unwrap();
    assert!(report.iterations >= 1);
    assert_eq!(summary.iterations, report.iterations as u64 + 1);

    let bytes = std::fs::read(&path).unwrap();
    let stats = mcap::Summary::read(&bytes).unwrap().unwrap().stats.unwrap();
    assert_eq!(stats.message_count, 3 * (report.iterations as u64 + 1));
    let last = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == SOLVER_ITERATION_TOPIC)
        .last()
        .unwrap();
    let figures: serde_json::Value = serde_json::from_slice(&last.data).unwrap();
    assert_eq!(figures["iteration"], report.iterations);
    let cost = figures["cost"].as_f64().unwrap();
    assert!(
        (cost - report.cost).abs() <= 1e-9 * report.cost.abs().max(1.0),
        "{cost} vs {}",
        report.cost
    );
    std::fs::remove_dir_all(dir).unwrap();
}
