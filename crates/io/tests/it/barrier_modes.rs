//! Guards: a version-1 file is read as the problem it defined (weights
//! squared, fixed barrier, the first-order base rotation), the same problem
//! as its version-2 twin; and the
//! fixed mode reproduces version 1's plan of the seed walk (J and the
//! iteration count of the build that wrote version 1).

use std::path::{Path, PathBuf};

use sbcd_io::files::{ProblemFile, parse_json};
use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::{OcpDefinition, SbcdProblem};
use sbcd_solver::{BarrierMode, NoObserver, Settings, Solver, Status};

/// The seed walk as version 1 wrote it (`data/tasks/walk.json` before version 2).
fn walk_v1() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/walk-v1.json")
}

fn definition_of(task: &Task) -> OcpDefinition {
    task.instantiate(&RobotFile::seed_biped()).unwrap()
}

fn assert_same_problem(a: &OcpDefinition, b: &OcpDefinition) {
    assert_eq!(a.params, b.params);
    assert_eq!(a.weights, b.weights);
    assert_eq!(a.barrier, b.barrier);
    // References to rounding: a spot written as 0.6 or summed as 0.2 + 0.2 + 0.2.
    let close = |x: &[nalgebra::DVector<f64>], y: &[nalgebra::DVector<f64>]| {
        x.len() == y.len() && x.iter().zip(y).all(|(p, q)| (p - q).amax() < 1e-12)
    };
    assert!(close(&a.reference_states, &b.reference_states));
    assert!(close(&a.reference_inputs, &b.reference_inputs));
    assert_eq!(a.contacts, b.contacts);
    assert!((&a.initial_state - &b.initial_state).amax() < 1e-12);
    assert_eq!(
        a.complementarity_weight.to_bits(),
        b.complementarity_weight.to_bits()
    );
}

#[test]
fn a_version_1_task_is_its_version_2_twin() {
    // Version 1's walk (a named gait, weights multiplying the error, a fixed
    // barrier of weight 1) against the shipped version-2 walk (phases) with
    // its weights squared and that barrier.
    let (v1, robot) = Task::load(&walk_v1()).unwrap();
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tasks/walk.json");
    let (v2, _) = Task::load(&shipped).unwrap();
    let mut twin = serde_json::to_value(&v2).unwrap();
    twin["barrier"] = serde_json::json!({"mode": "fixed", "weight": 1.0, "threshold": 1e-4});
    twin["model"] = serde_json::json!({"epsilon": 1e-6, "rotation_substeps": 10, "rotation_scheme": "first-order"});
    for group in ["state", "terminal_state", "input"] {
        square_all(&mut twin["weights"][group]);
    }
    let twin: Task = serde_json::from_value(twin).unwrap();
    let (a, b) = (
        v1.instantiate(&robot).unwrap(),
        twin.instantiate(&robot).unwrap(),
    );
    assert_same_problem(&a, &b);
    assert_eq!(a.barrier.mode, BarrierMode::Fixed);
    // 500 in version 1 is 250 000 in version 2.
    assert_eq!(a.weights.state[1].to_bits(), 250_000.0_f64.to_bits());
}

#[test]
fn a_version_1_problem_file_is_its_version_2_twin() {
    let (v1, _) = Task::load(&walk_v1()).unwrap();
    let definition = definition_of(&v1);
    let v2 = serde_json::to_value(ProblemFile::from_definition(&definition)).unwrap();
    assert_eq!(v2["format"], "sbcd-problem/2");
    let mut old = v2.clone();
    old["format"] = "sbcd-problem/1".into();
    assert_eq!(old["model"]["rotation_scheme"], "first-order");
    old["model"]
        .as_object_mut()
        .unwrap()
        .remove("rotation_scheme");
    old["barrier"] = serde_json::json!({"weight": 1.0, "threshold": 1e-4});
    for group in ["state", "terminal_state", "input"] {
        sqrt_all(&mut old["weights"][group]);
    }
    let read = |v: &serde_json::Value| {
        parse_json::<ProblemFile>(Path::new("memory.json"), &v.to_string())
            .unwrap()
            .to_definition()
            .unwrap()
    };
    assert_same_problem(&read(&old), &read(&v2));
    assert_same_problem(&read(&v2), &definition);
}

#[test]
fn the_fixed_mode_reproduces_the_version_1_walk() {
    let (task, robot) = Task::load(&walk_v1()).unwrap();
    let problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
    let (states, inputs) = problem.reference_guess();
    // Version 1's build ran three second-order corrections per rejected trial.
    let settings = Settings {
        second_order_corrections: 3,
        ..problem.solver_settings()
    };
    let mut solver = Solver::new(&problem, settings).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert_eq!(report.status, Status::Converged);
    // Version 1's build: 228 iterations, J = −297.24483776111697. The
    // fused factorisation of the backward pass (its rounding) takes it to
    // 232, and the transition's reverse accumulation of its base rows and
    // the small-angle series of Exp and J_l to 243, at the same J. This
    // solve's count moves with any last-bit change (one ulp up in one
    // weight of the file takes main's default solve from 300 to 319
    // iterations, in `com_height` to 324).
    assert_eq!(report.iterations, 243);
    let j = -297.244_837_761_116_97;
    assert!(
        (report.cost - j).abs() < 1e-9 * j.abs(),
        "J = {}",
        report.cost
    );
}

fn square_all(v: &mut serde_json::Value) {
    map_numbers(v, &|x| x * x);
}

fn sqrt_all(v: &mut serde_json::Value) {
    map_numbers(v, &f64::sqrt);
}

fn map_numbers(v: &mut serde_json::Value, f: &dyn Fn(f64) -> f64) {
    match v {
        serde_json::Value::Number(n) => *v = f(n.as_f64().unwrap()).into(),
        serde_json::Value::Array(a) => a.iter_mut().for_each(|x| map_numbers(x, f)),
        serde_json::Value::Object(o) => o.values_mut().for_each(|x| map_numbers(x, f)),
        _ => {}
    }
}
