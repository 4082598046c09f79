//! Guards: task, problem and robot files, and a task's phase list alone,
//! mutated at random (values replaced by other types, huge, tiny, negative
//! or non-finite numbers; keys removed or added; the text cut short) never
//! panic, every error names the file and a field (or the place in the text
//! where parsing failed), and a file that is accepted has a finite cost at
//! its reference guess (no 1e308 slips through to `non_finite`). A bounded
//! property test with a fixed seed, so that a failure is reproducible.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_io::files::{FileError, ProblemFile, parse_json, read_text};
use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::SbcdProblem;
use serde_json::Value;

const CASES: usize = 300;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sbcd-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Every path to a leaf or a container of `v`.
fn paths(v: &Value, at: Vec<Value>, out: &mut Vec<Vec<Value>>) {
    out.push(at.clone());
    match v {
        Value::Object(o) => {
            for (k, x) in o {
                let mut p = at.clone();
                p.push(Value::String(k.clone()));
                paths(x, p, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let mut p = at.clone();
                p.push(Value::from(i));
                paths(x, p, out);
            }
        }
        _ => {}
    }
}

fn at_mut<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match k {
        Value::String(s) => &mut v[s.as_str()],
        Value::Number(n) => &mut v[n.as_u64().unwrap() as usize],
        _ => unreachable!(),
    })
}

/// A random replacement value.
fn weird(rng: &mut StdRng) -> Value {
    match rng.random_range(0..9) {
        0 => Value::from(-1.0),
        1 => Value::from(1e308),
        2 => Value::from(0),
        3 => Value::from(1_000_000_000u64),
        4 => Value::String("x".into()),
        5 => Value::Null,
        6 => Value::Array(vec![]),
        7 => serde_json::json!({"extra": 1}),
        _ => Value::from(-1e-300),
    }
}

/// One mutation of `base` as text, of the paths that start with `below`.
fn mutate(base: &Value, below: &[Value], rng: &mut StdRng) -> String {
    let mut v = base.clone();
    for _ in 0..rng.random_range(1..4) {
        let mut all = Vec::new();
        paths(&v, Vec::new(), &mut all);
        all.retain(|p| p.len() > below.len() && p.starts_with(below));
        if all.is_empty() {
            break;
        }
        let path = &all[rng.random_range(0..all.len())];
        let (parent, last) = path.split_at(path.len() - 1);
        match rng.random_range(0..4) {
            0 => {
                if let (Value::Object(o), Value::String(k)) = (at_mut(&mut v, parent), &last[0]) {
                    o.remove(k);
                }
            }
            1 => {
                if let Value::Object(o) = at_mut(&mut v, parent) {
                    o.insert("unknown_field".into(), Value::from(1));
                }
            }
            _ => *at_mut(&mut v, path) = weird(rng),
        }
    }
    let text = v.to_string();
    if rng.random_bool(0.1) {
        let cut = rng.random_range(0..text.len());
        return text[..cut].to_string();
    }
    if rng.random_bool(0.05) {
        return text.replacen("1.0", "NaN", 1);
    }
    text
}

/// Loading `file` as a task or a problem: the problem, or the error.
fn load(file: &Path, as_task: bool) -> Result<SbcdProblem, FileError> {
    if as_task {
        let (task, robot) = Task::load(file)?;
        let d = task
            .instantiate(&robot)
            .map_err(|e| FileError::invalid(file, e))?;
        SbcdProblem::new(d).map_err(|e| FileError::invalid(file, e))
    } else {
        let p: ProblemFile = parse_json(file, &read_text(file)?)?;
        let d = p.to_definition().map_err(|e| FileError::invalid(file, e))?;
        SbcdProblem::new(d).map_err(|e| FileError::invalid(file, e))
    }
}

/// What is mutated: the whole task or problem file, a task's phases, or
/// the robot file a task names.
#[derive(Clone, Copy, PartialEq)]
enum Target {
    Task,
    Phases,
    Problem,
    Robot,
}

fn fuzz(base: &Value, target: Target, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (name, below) = match target {
        Target::Task => ("task.json", vec![]),
        Target::Phases => ("phases.json", vec![Value::from("reference")]),
        Target::Problem => ("problem.json", vec![]),
        Target::Robot => ("robot.json", vec![]),
    };
    let mutated = scratch(name);
    // A robot file is read through a task that names it.
    let file = if target == Target::Robot {
        let task = scratch("robot-task.json");
        let mut v: Value = serde_json::from_str(&walk_task_text()).unwrap();
        v["robot"] = mutated.to_str().unwrap().into();
        std::fs::write(&task, v.to_string()).unwrap();
        task
    } else {
        mutated.clone()
    };
    for case in 0..CASES {
        let text = mutate(base, &below, &mut rng);
        std::fs::write(&mutated, &text).unwrap();
        let outcome = catch_unwind(AssertUnwindSafe(|| load(&file, target != Target::Problem)));
        let Ok(result) = outcome else {
            panic!("case {case} panicked on:\n{text}");
        };
        if let Ok(problem) = &result {
            let (states, inputs) = problem.reference_guess();
            let cost = problem.evaluate(&states, &inputs).cost.total;
            assert!(
                cost.is_finite(),
                "case {case}: accepted, cost {cost}:\n{text}"
            );
        }
        if let Err(e) = result {
            let message = e.to_string();
            assert!(message.contains(name), "case {case}: {message}");
            let names_a_place = match &e {
                FileError::Parse { field, message, .. } => {
                    !field.is_empty() && (field != "." || message.contains("line"))
                }
                FileError::Invalid { error, .. } => !error.field.is_empty(),
                _ => true,
            };
            assert!(names_a_place, "case {case}: {message}");
        }
    }
}

fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(path)
}

/// The walk task, its robot named by an absolute path.
fn walk_task_text() -> String {
    task_text("walk")
}

/// A shipped task, its robot named by an absolute path.
fn task_text(name: &str) -> String {
    let text = std::fs::read_to_string(data(&format!("tasks/{name}.json"))).unwrap();
    let mut v: Value = serde_json::from_str(&text).unwrap();
    let robot = data(&format!("tasks/{}", v["robot"].as_str().unwrap()));
    v["robot"] = robot.to_str().unwrap().into();
    v.to_string()
}

#[test]
fn mutated_task_files_never_panic_and_name_the_field() {
    let base: Value = serde_json::from_str(&walk_task_text()).unwrap();
    fuzz(&base, Target::Task, 11);
}

#[test]
fn mutated_phase_lists_never_panic_and_name_the_field() {
    // The backflip's phases have every optional field: landing, com, base.
    for (name, seed) in [("backflip", 21), ("walk", 22), ("gap-with-rail", 23)] {
        let base: Value = serde_json::from_str(&task_text(name)).unwrap();
        fuzz(&base, Target::Phases, seed);
    }
}

#[test]
fn mutated_robot_files_never_panic_and_name_the_field() {
    let text = std::fs::read_to_string(data("robots/seed-biped.json")).unwrap();
    let base: Value = serde_json::from_str(&text).unwrap();
    fuzz(&base, Target::Robot, 31);
}

#[test]
fn mutated_problem_files_never_panic_and_name_the_field() {
    let mut task = Task::seed_walk(2);
    task.reference.phase_count = Some(4);
    let definition = task.instantiate(&RobotFile::seed_biped()).unwrap();
    let base = serde_json::to_value(ProblemFile::from_definition(&definition)).unwrap();
    fuzz(&base, Target::Problem, 12);
}
