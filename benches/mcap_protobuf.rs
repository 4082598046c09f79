//! The iteration log's messages, topic by topic, on the walk
//! (`data/tasks/walk.json`, solved as `sbcd solve` does).
//!
//! The topics with a well-known Foxglove schema (`/rollout/scene`
//! `foxglove.SceneUpdate`, `/tf` `foxglove.FrameTransforms`, `/solver/log`
//! `foxglove.Log`) are the Foxglove SDK's typed structs, protobuf-encoded;
//! the custom ones (`sbcd.SolverIteration`, `sbcd.RolloutState`) are JSON.
//! For every logged iteration of the walk this prints:
//!
//! - bytes: each topic's messages per iteration, with their encoding, and
//!   all of them together;
//! - time: one whole iteration as `McapObserver` writes it inline
//!   (geometry, the five messages, MCAP records; median over the
//!   iterations of many repeated logs), and what encoding the protobuf
//!   messages alone costs (the structs decoded from the file and encoded
//!   again into a reused buffer; median over repeats).
//!
//! Before the switch (commit 27b9259) the same bench wrote every topic as
//! hand-written JSON and printed the JSON and protobuf sizes side by side;
//! docs/benchmarks.md keeps both runs.
//!
//!     cargo bench --bench mcap_protobuf

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use foxglove::messages::{FrameTransforms, Log, SceneUpdate};
use foxglove::{Decode, Encode};
use nalgebra::DVector;
use sbcd::io::load::load_problem;
use sbcd::mcap::{LogCompression, LogInfo, LogOptions, McapObserver, SceneConfig};
use sbcd::solver::{IterationInfo, Observer, ObserverAction, Rollout, Solver};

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

/// A typed message of one well-known topic, decoded from the file.
enum Typed {
    Scene(SceneUpdate),
    Tf(FrameTransforms),
    Log(Log),
}

impl Typed {
    fn decode(schema: &str, data: &[u8]) -> Option<Self> {
        Some(match schema {
            "foxglove.SceneUpdate" => Typed::Scene(SceneUpdate::decode(data).unwrap()),
            "foxglove.FrameTransforms" => Typed::Tf(FrameTransforms::decode(data).unwrap()),
            "foxglove.Log" => Typed::Log(Log::decode(data).unwrap()),
            _ => return None,
        })
    }

    fn encode(&self, buf: &mut Vec<u8>) {
        buf.clear();
        match self {
            Typed::Scene(m) => m.encode(buf).unwrap(),
            Typed::Tf(m) => m.encode(buf).unwrap(),
            Typed::Log(m) => m.encode(buf).unwrap(),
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

    // The log, timed per iteration.
    let mut iteration_times = Vec::new();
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
            iteration_times.push(start.elapsed().as_secs_f64());
        }
        log.finish().unwrap();
    }

    // Its messages, per topic.
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let mut per_topic: BTreeMap<String, (String, usize)> = BTreeMap::new();
    let mut typed = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let entry = per_topic
            .entry(channel.topic.clone())
            .or_insert_with(|| (channel.message_encoding.clone(), 0));
        entry.1 += message.data.len();
        let schema = channel.schema.as_ref().unwrap();
        typed.extend(Typed::decode(&schema.name, &message.data));
    }
    let mut buf = Vec::new();
    let mut encode_times = Vec::new();
    for _ in 0..REPEATS {
        let start = Instant::now();
        for t in &typed {
            t.encode(&mut buf);
        }
        encode_times.push(start.elapsed().as_secs_f64());
    }

    let n = iterates.len() as f64;
    println!("walk: {} iterations logged", iterates.len());
    let mut total = 0.0;
    for (topic, (encoding, size)) in &per_topic {
        total += *size as f64 / n;
        println!(
            "{topic}: {encoding} {:.1} kB per iteration",
            *size as f64 / n / 1e3
        );
    }
    println!("messages per iteration: {:.1} kB", total / 1e3);
    let iteration_us = 1e6 * median(&mut iteration_times);
    let encode_us = 1e6 * median(&mut encode_times) / n;
    println!("time per iteration: whole iteration (inline observe, median) {iteration_us:.0} µs");
    println!("time per iteration: encoding the three protobuf messages alone {encode_us:.1} µs");
}
