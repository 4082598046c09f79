//! Protobuf against JSON for the iteration log, on the walk
//! (`data/tasks/walk.json`, solved as `sbcd solve` does).
//!
//! The iteration log writes every message as hand-written JSON. Three of its
//! five topics have a well-known Foxglove schema with a protobuf form in the
//! Foxglove SDK (`/rollout/scene` `foxglove.SceneUpdate`, `/tf`
//! `foxglove.FrameTransforms`, `/solver/log` `foxglove.Log`); the other two
//! are custom (`sbcd.SolverIteration`, `sbcd.RolloutState`) and would stay
//! JSON. For every logged iteration of the walk this prints:
//!
//! - bytes: each topic's JSON message, and the same message as the SDK's
//!   typed struct encoded as protobuf (the JSON parsed into the struct,
//!   so both carry the same content);
//! - time: one whole iteration of the JSON log as `McapObserver` writes it
//!   inline (geometry, five JSON messages, MCAP records; median over the
//!   iterations of many repeated logs), against what the three protobuf
//!   messages alone cost: building the typed structs (timed as a clone of
//!   the finished struct, the same allocations and copies) and encoding
//!   them into a reused buffer, and encoding alone (medians over repeats).
//!   These leave out the geometry, the two JSON topics and the MCAP
//!   records: they compare with the part of the JSON iteration that writes
//!   the same three messages' text.
//!
//!     cargo bench --bench mcap_protobuf

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use foxglove::Encode;
use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use nalgebra::DVector;
use sbcd::io::load::load_problem;
use sbcd::mcap::{LogCompression, LogInfo, LogOptions, McapObserver, SceneConfig};
use sbcd::solver::{IterationInfo, Observer, ObserverAction, Rollout, Solver};
use serde_json::Value;

/// Repeats of the timed loops.
const REPEATS: usize = 41;

/// One iterate: its figures, states and inputs.
type Iterate = (IterationInfo, Vec<DVector<f64>>, Vec<DVector<f64>>);

/// Keeps a copy of every iterate of a solve.
#[derive(Default)]
struct Recorder(Vec<Iterate>);

impl Observer for Recorder {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        self.0
            .push((*info, rollout.states.to_vec(), rollout.inputs.to_vec()));
        ObserverAction::Continue
    }
}

/// Our JSON writes enumerations as numbers (Foxglove reads both); the
/// SDK's serde form wants their names.
fn name_enums(value: &mut Value, key: Option<&str>) {
    match value {
        Value::Object(map) => {
            for (k, v) in map.iter_mut() {
                name_enums(v, Some(k));
            }
        }
        Value::Array(items) => {
            for v in items {
                name_enums(v, key);
            }
        }
        Value::Number(n) => {
            let names: &[&str] = match key {
                Some("type") => &["LINE_STRIP", "LINE_LOOP", "LINE_LIST"],
                Some("level") => &["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"],
                _ => return,
            };
            if let Some(name) = n.as_u64().and_then(|i| names.get(i as usize)) {
                *value = Value::String(name.to_string());
            }
        }
        _ => {}
    }
}

/// A typed message of one well-known topic.
enum Typed {
    Scene(SceneUpdate),
    Tf(FrameTransforms),
    Log(Log),
}

impl Typed {
    fn parse(topic: &str, json: &[u8]) -> Option<Self> {
        let mut value: Value = serde_json::from_slice(json).unwrap();
        if topic == "/rollout/scene" {
            // Deletions name their type the same way as lines.
            for d in value["deletions"].as_array_mut().into_iter().flatten() {
                let t = d["type"].as_u64().unwrap_or(0);
                d["type"] = Value::String(["MATCHING_ID", "ALL"][t as usize].into());
            }
        }
        name_enums(&mut value, None);
        fn typed<T: serde::de::DeserializeOwned>(topic: &str, value: Value) -> T {
            serde_json::from_value(value).unwrap_or_else(|e| panic!("{topic}: {e}"))
        }
        Some(match topic {
            "/rollout/scene" => Typed::Scene(typed(topic, value)),
            "/tf" => Typed::Tf(typed(topic, value)),
            "/solver/log" => Typed::Log(typed(topic, value)),
            _ => return None,
        })
    }

    /// Encodes the struct as it is (a writer that keeps its structs and
    /// only changes their numbers would pay about this).
    fn encode(&self, buf: &mut Vec<u8>) {
        buf.clear();
        match self {
            Typed::Scene(m) => m.encode(buf).unwrap(),
            Typed::Tf(m) => m.encode(buf).unwrap(),
            Typed::Log(m) => m.encode(buf).unwrap(),
        }
    }

    /// Builds a copy (as a writer would build the struct) and encodes it.
    fn build_and_encode(&self, buf: &mut Vec<u8>) {
        buf.clear();
        match self {
            Typed::Scene(m) => std::hint::black_box(m.clone()).encode(buf).unwrap(),
            Typed::Tf(m) => std::hint::black_box(m.clone()).encode(buf).unwrap(),
            Typed::Log(m) => std::hint::black_box(m.clone()).encode(buf).unwrap(),
        }
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let task = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/tasks/walk.json");
    let loaded = load_problem(&task).unwrap();
    let problem = loaded.problem;
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let mut recorder = Recorder::default();
    solver
        .solve(&problem, &states, &inputs, &mut recorder)
        .unwrap();
    let iterates = recorder.0;
    let scene = SceneConfig::from_problem(&problem);
    let path = std::env::temp_dir().join(format!("sbcd-protobuf-{}.mcap", std::process::id()));
    let options = LogOptions {
        compression: LogCompression::None,
        writer_thread: false,
        layout_file: false,
    };

    // The JSON log, timed per iteration.
    let mut json_times = Vec::new();
    for _ in 0..REPEATS {
        let mut log = McapObserver::create_with_options(
            &path,
            true,
            scene.clone(),
            &LogInfo::default(),
            options,
        )
        .unwrap();
        for (info, states, inputs) in &iterates {
            let start = Instant::now();
            log.observe(info, Rollout { states, inputs });
            json_times.push(start.elapsed().as_secs_f64());
        }
        log.finish().unwrap();
    }

    // Its messages, per topic, and their protobuf forms.
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let mut json_bytes: BTreeMap<String, usize> = BTreeMap::new();
    let mut proto_bytes: BTreeMap<String, usize> = BTreeMap::new();
    let mut typed = Vec::new();
    let mut buf = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let topic = message.channel.topic.clone();
        *json_bytes.entry(topic.clone()).or_default() += message.data.len();
        if let Some(t) = Typed::parse(&topic, &message.data) {
            t.build_and_encode(&mut buf);
            *proto_bytes.entry(topic.clone()).or_default() += buf.len();
            typed.push(t);
        }
    }
    let (mut proto_times, mut encode_times) = (Vec::new(), Vec::new());
    for _ in 0..REPEATS {
        let start = Instant::now();
        for t in &typed {
            t.build_and_encode(&mut buf);
        }
        proto_times.push(start.elapsed().as_secs_f64());
        let start = Instant::now();
        for t in &typed {
            t.encode(&mut buf);
        }
        encode_times.push(start.elapsed().as_secs_f64());
    }

    let n = iterates.len() as f64;
    println!("walk: {} iterations logged", iterates.len());
    let (mut json_total, mut hybrid_total) = (0.0, 0.0);
    for (topic, &j) in &json_bytes {
        let p = proto_bytes.get(topic).copied();
        json_total += j as f64 / n;
        hybrid_total += p.unwrap_or(j) as f64 / n;
        match p {
            Some(p) => println!(
                "{topic}: JSON {:.1} kB, protobuf {:.1} kB per iteration ({:.0} %)",
                j as f64 / n / 1e3,
                p as f64 / n / 1e3,
                100.0 * p as f64 / j as f64
            ),
            None => println!(
                "{topic}: JSON {:.1} kB per iteration (custom: stays JSON)",
                j as f64 / n / 1e3
            ),
        }
    }
    println!(
        "messages per iteration: JSON {:.1} kB, with protobuf for the well-known topics {:.1} kB ({:.0} %)",
        json_total / 1e3,
        hybrid_total / 1e3,
        100.0 * hybrid_total / json_total
    );
    let json_us = 1e6 * median(&mut json_times);
    let proto_us = 1e6 * median(&mut proto_times) / n;
    let encode_us = 1e6 * median(&mut encode_times) / n;
    println!(
        "time per iteration: JSON log, whole iteration (inline observe, median) {json_us:.0} µs"
    );
    println!(
        "time per iteration: protobuf, the three well-known messages alone: built and encoded {proto_us:.1} µs, encoded only {encode_us:.1} µs"
    );
}
