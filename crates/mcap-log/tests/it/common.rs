//! Shared helpers: a synthetic two-end walking rollout built through the
//! model's layout, readers for the written files, and a validator for the
//! subset of JSON Schema the crate's schemas use.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{DVector, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_mcap::{LogInfo, McapObserver, SceneConfig};
use sbcd_model::layout::{Layout, input, point, write_quat, write_vec3};
use sbcd_model::{ModelParams, Robot, Sbcd};
use sbcd_ocp::{ContactSequence, Surface};
use sbcd_solver::{IterationInfo, IterationTimes, Observer, Rollout};
use serde_json::Value;

pub const MASS: f64 = 10.0;
pub const GRAVITY: f64 = 9.81;

/// A fresh, empty scratch folder for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sbcd-mcap-tests-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Walk-like contact schedule over `n` intervals: double support, right
/// stance (left swing), double support, left stance.
pub fn walk_contacts(n: usize) -> Vec<Vec<Option<usize>>> {
    (0..n)
        .map(|k| match k % 4 {
            1 => vec![Some(0), None],
            3 => vec![None, Some(0)],
            _ => vec![Some(0), Some(0)],
        })
        .collect()
}

/// The seed robot (10 kg, g = 9.81) with two ends on the ground plane,
/// walking by [`walk_contacts`].
pub fn scene(n: usize) -> SceneConfig {
    let robot = Robot {
        mass: MASS,
        gravity: GRAVITY,
        ..Robot::default()
    };
    SceneConfig::new(
        Sbcd::new(robot, ModelParams::default(), 2).unwrap(),
        vec!["right_foot".into(), "left_foot".into()],
        ContactSequence {
            rows: walk_contacts(n),
        },
        vec![Surface::ground()],
    )
}

pub fn info() -> LogInfo {
    LogInfo {
        solver_settings: BTreeMap::from([("max_iterations".into(), "100".into())]),
        problem_summary: BTreeMap::from([("horizon".into(), "24".into())]),
        problem_json: Some(r#"{"format": "sbcd-problem/1"}"#.into()),
    }
}

/// A plausible rollout of `n` intervals of duration `tau`: the CoM at
/// 0.72 m drifting forward, feet stepping 0.2 m, stiffness carrying the
/// weight, plus seeded noise of size `noise` so iterations differ.
pub fn rollout(
    n: usize,
    tau: f64,
    noise: f64,
    seed: u64,
) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let layout = Layout::new(2);
    let mut rng = StdRng::seed_from_u64(seed);
    let contacts = walk_contacts(n);
    let mut feet = [Vector3::new(0.0, -0.14, 0.0), Vector3::new(0.0, 0.14, 0.0)];
    let mut states = Vec::with_capacity(n + 1);
    let mut inputs = Vec::with_capacity(n);
    let lambda_single = (GRAVITY / 0.72).sqrt();
    for k in 0..=n {
        let mut x = DVector::zeros(layout.nx());
        let com = Vector3::new(0.1 * k as f64 * tau, 0.03 * (k as f64).sin(), 0.72)
            + Vector3::from_fn(|_, _| noise * rng.random_range(-1.0..1.0));
        write_vec3(x.as_mut_slice(), point::COM, &com);
        write_quat(
            x.as_mut_slice(),
            point::BASE,
            &UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05 * noise),
        );
        write_vec3(
            x.as_mut_slice(),
            point::COM_VELOCITY,
            &Vector3::new(0.1, 0.0, 0.0),
        );
        write_vec3(
            x.as_mut_slice(),
            point::ANGULAR_MOMENTUM,
            &Vector3::new(0.0, 0.01, 0.0),
        );
        x[point::TIME] = k as f64 * tau;
        for l in 0..2 {
            let o = layout.point_end(l);
            write_vec3(x.as_mut_slice(), o + point::END_POSITION, &feet[l]);
            write_quat(
                x.as_mut_slice(),
                o + point::END_ORIENTATION,
                &UnitQuaternion::identity(),
            );
        }
        states.push(x);
        if k == n {
            break;
        }
        let mut u = DVector::zeros(layout.nu());
        u[input::DURATION] = tau;
        let stance = contacts[k].iter().filter(|c| c.is_some()).count() as f64;
        for l in 0..2 {
            let o = layout.input_end(l);
            let step = if contacts[k][l].is_none() {
                Vector3::new(0.4, 0.0, 0.0)
            } else {
                Vector3::zeros()
            };
            write_vec3(u.as_mut_slice(), o + input::VELOCITY, &(step / tau));
            if contacts[k][l].is_some() {
                u[o + input::STIFFNESS] =
                    lambda_single / stance.sqrt() + noise * rng.random_range(0.0..1.0);
            }
            write_vec3(
                u.as_mut_slice(),
                o + input::MOMENT,
                &Vector3::new(0.0, 0.001, 0.0),
            );
            feet[l] += step;
        }
        inputs.push(u);
    }
    (states, inputs)
}

pub fn iteration_info(i: usize) -> IterationInfo {
    IterationInfo {
        iteration: i,
        cost: 1000.0 / (1.0 + i as f64),
        problem_cost: 900.0 / (1.0 + i as f64),
        barrier_cost: 100.0 / (1.0 + i as f64),
        merit: 1000.0 / (1.0 + i as f64),
        expected_decrease: if i == 0 { 0.0 } else { 10.0 },
        actual_decrease: if i == 0 { 0.0 } else { 9.0 },
        step: if i == 0 { 0.0 } else { 1.0 },
        regularization: 1e-8,
        max_gap: 1e-3 / (1.0 + i as f64),
        min_constraint: 0.01,
        barrier_weight: 1.0,
        feedforward_norm: 0.1,
        backward_passes: 1,
        trials: if i == 0 { 0 } else { 2 },
        times: IterationTimes {
            linearize_s: 1e-3,
            backward_s: 5e-4,
            forward_s: 2e-4,
        },
    }
}

/// Logs `iterations` synthetic iterations of `n` intervals (rollout noise
/// `noise`, seeds `0..iterations`) to `path` and finishes the file.
pub fn write_iteration_log(path: &Path, n: usize, noise: f64, iterations: u64) {
    let mut observer = McapObserver::create(path, false, scene(n), &info()).unwrap();
    for i in 0..iterations {
        let (states, inputs) = rollout(n, 0.5, noise, i);
        observer.observe(
            &iteration_info(i as usize),
            Rollout {
                states: &states,
                inputs: &inputs,
            },
        );
    }
    observer.finish().unwrap();
}

/// One message of a file: its channel's topic and schema, and its data
/// read as JSON ([`decode`]).
pub struct ReadMessage {
    pub topic: String,
    pub schema_name: String,
    /// `jsonschema` or `protobuf`.
    pub schema_encoding: String,
    /// The schema's text (a JSON Schema; lossy UTF-8 of a protobuf one).
    pub schema: String,
    pub schema_data: Vec<u8>,
    /// `json` or `protobuf`.
    pub encoding: String,
    pub log_time: u64,
    pub sequence: u32,
    pub raw: Vec<u8>,
    pub data: Value,
}

/// A message's data as JSON: a JSON message parsed; a protobuf message
/// decoded as the Foxglove SDK's struct named by its schema, which must
/// encode back to the very same bytes (so a field or a wire type the
/// schema does not have is an error, not skipped), in the struct's serde
/// form (enumerations by name).
pub fn decode(encoding: &str, schema_name: &str, data: &[u8]) -> Result<Value, String> {
    fn typed<T>(data: &[u8]) -> Result<Value, String>
    where
        T: foxglove::Decode + foxglove::Encode + serde::Serialize,
        <T as foxglove::Decode>::Error: std::fmt::Display,
    {
        let message = T::decode(data).map_err(|e| format!("does not decode: {e}"))?;
        let mut again = Vec::new();
        message
            .encode(&mut again)
            .map_err(|e| format!("does not encode: {e}"))?;
        if again != data {
            return Err("holds bytes its schema does not read".into());
        }
        serde_json::to_value(&message).map_err(|e| e.to_string())
    }
    use foxglove::messages::{FrameTransform, FrameTransforms, Log, SceneUpdate};
    match (encoding, schema_name) {
        ("json", _) => serde_json::from_slice(data).map_err(|e| format!("invalid JSON: {e}")),
        ("protobuf", "foxglove.SceneUpdate") => typed::<SceneUpdate>(data),
        ("protobuf", "foxglove.FrameTransforms") => typed::<FrameTransforms>(data),
        ("protobuf", "foxglove.FrameTransform") => typed::<FrameTransform>(data),
        ("protobuf", "foxglove.Log") => typed::<Log>(data),
        _ => Err(format!(
            "unexpected {encoding} message of schema {schema_name}"
        )),
    }
}

/// Reads messages linearly; stops at the first unreadable record (a
/// truncated file) and says whether the whole file was readable. Every
/// message must decode ([`decode`]).
pub fn read_messages(bytes: &[u8]) -> (Vec<ReadMessage>, bool) {
    let mut out = Vec::new();
    let stream = match mcap::MessageStream::new(bytes) {
        Ok(s) => s,
        Err(_) => return (out, false),
    };
    for m in stream {
        match m {
            Ok(m) => {
                let schema = m
                    .channel
                    .schema
                    .as_ref()
                    .expect("every channel has a schema");
                let encoding = m.channel.message_encoding.clone();
                let data = decode(&encoding, &schema.name, &m.data)
                    .unwrap_or_else(|e| panic!("{} at {}: {e}", m.channel.topic, m.log_time));
                out.push(ReadMessage {
                    topic: m.channel.topic.clone(),
                    schema_name: schema.name.clone(),
                    schema_encoding: schema.encoding.clone(),
                    schema: String::from_utf8_lossy(&schema.data).into_owned(),
                    schema_data: schema.data.to_vec(),
                    encoding,
                    log_time: m.log_time,
                    sequence: m.sequence,
                    raw: m.data.to_vec(),
                    data,
                });
            }
            Err(_) => return (out, false),
        }
    }
    (out, true)
}

/// The data of every message on `topic` as JSON, in file order.
pub fn json_on(messages: &[ReadMessage], topic: &str) -> Vec<Value> {
    messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| m.data.clone())
        .collect()
}

pub fn read_file(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

/// Validates `value` against `schema` for the keywords the crate's schemas
/// use (type, properties, required, items, enum, const, oneOf, minimum,
/// maximum). Strict: an unknown keyword is an error, and so is a property
/// the schema does not declare (a misnamed field would be silently ignored
/// by a viewer).
pub fn validate(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let s = schema
        .as_object()
        .ok_or_else(|| format!("{at}: schema is not an object"))?;
    for key in s.keys() {
        if !matches!(
            key.as_str(),
            "title"
                | "description"
                | "$comment"
                | "type"
                | "properties"
                | "required"
                | "items"
                | "enum"
                | "const"
                | "oneOf"
                | "minimum"
                | "maximum"
                | "contentEncoding"
        ) {
            return Err(format!("{at}: unsupported schema keyword {key}"));
        }
    }
    if let Some(t) = s.get("type") {
        let ok = match t
            .as_str()
            .ok_or_else(|| format!("{at}: type is not a string"))?
        {
            "object" => value.is_object(),
            "array" => value.is_array(),
            "number" => value.is_number(),
            "integer" => value.is_i64() || value.is_u64(),
            "string" => value.is_string(),
            "boolean" => value.is_boolean(),
            other => return Err(format!("{at}: unsupported type {other}")),
        };
        if !ok {
            return Err(format!("{at}: {value} is not of type {t}"));
        }
    }
    if let Some(c) = s.get("const")
        && c != value
    {
        return Err(format!("{at}: {value} is not {c}"));
    }
    if let Some(e) = s.get("enum")
        && !e.as_array().unwrap().contains(value)
    {
        return Err(format!("{at}: {value} not in {e}"));
    }
    if let Some(one_of) = s.get("oneOf") {
        let matching = one_of
            .as_array()
            .unwrap()
            .iter()
            .filter(|alt| validate(alt, value, at).is_ok())
            .count();
        if matching != 1 {
            return Err(format!(
                "{at}: {value} matches {matching} alternatives of oneOf"
            ));
        }
    }
    if let Some(min) = s.get("minimum").and_then(Value::as_f64)
        && value.as_f64().is_some_and(|v| v < min)
    {
        return Err(format!("{at}: {value} < {min}"));
    }
    if let Some(max) = s.get("maximum").and_then(Value::as_f64)
        && value.as_f64().is_some_and(|v| v > max)
    {
        return Err(format!("{at}: {value} > {max}"));
    }
    if let Some(obj) = value.as_object() {
        let props = s.get("properties").and_then(Value::as_object);
        if let Some(required) = s.get("required") {
            for r in required.as_array().unwrap() {
                let r = r.as_str().unwrap();
                if !obj.contains_key(r) {
                    return Err(format!("{at}: missing required field {r}"));
                }
            }
        }
        for (k, v) in obj {
            let sub = props
                .and_then(|p| p.get(k))
                .ok_or_else(|| format!("{at}: field {k} is not in the schema"))?;
            validate(sub, v, &format!("{at}.{k}"))?;
        }
    }
    if let (Some(items), Some(arr)) = (s.get("items"), value.as_array()) {
        for (i, v) in arr.iter().enumerate() {
            validate(items, v, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}
