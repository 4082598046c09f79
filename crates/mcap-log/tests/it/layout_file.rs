//! The shipped Foxglove layouts match the files they are for:
//! `data/foxglove/sbcd-layout.json` an iteration log and
//! `sbcd-animation-layout.json` an animation, each written here. Every panel
//! of a layout's tree has a config; every topic a panel names is in the
//! file (the 3D panel shows every scene topic, the Log panel's topic is a
//! `foxglove.Log`); the 3D panel follows a frame of the file's `/tf`; and
//! every plotted message path resolves, through the schema embedded in the
//! file and through a message of the file, to a number (plots over time) or,
//! for index-mode plots, ends in a slice `[:]` over an array of numbers.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::common;
use sbcd_mcap::AnimationWriter;
use sbcd_solver::Rollout;
use serde_json::Value;

/// What a file offers a layout: per topic its schema name, schema and last
/// message, and the frames of its transforms.
struct Logged {
    topics: BTreeMap<String, (String, Value, Value)>,
    frames: BTreeSet<String>,
}

fn logged(path: &Path) -> Logged {
    let (messages, complete) = common::read_messages(&common::read_file(path));
    assert!(complete);
    let mut topics = BTreeMap::new();
    let mut frames = BTreeSet::new();
    for m in messages {
        let data: Value = serde_json::from_str(&m.data).unwrap();
        if m.topic == "/tf" {
            let transforms = match data.get("transforms") {
                Some(list) => list.as_array().unwrap().clone(),
                None => vec![data.clone()],
            };
            for t in transforms {
                for key in ["parent_frame_id", "child_frame_id"] {
                    frames.insert(t[key].as_str().unwrap().to_string());
                }
            }
        }
        let schema = serde_json::from_str(&m.schema).unwrap();
        topics.insert(m.topic, (m.schema_name, schema, data));
    }
    Logged { topics, frames }
}

/// One step of a message path: a field, then optionally `[i]` or a slice.
struct Step<'a> {
    field: &'a str,
    index: Option<&'a str>,
}

impl Step<'_> {
    fn is_slice(&self) -> bool {
        self.index.is_some_and(|i| i.contains(':'))
    }
}

/// Splits `/topic.a[0].b[:]` into the topic and its steps.
fn parse_path(path: &str) -> (&str, Vec<Step<'_>>) {
    let dot = path.find('.').unwrap_or_else(|| panic!("{path}: no field"));
    let steps = path[dot + 1..]
        .split('.')
        .map(|step| match step.split_once('[') {
            Some((field, rest)) => Step {
                field,
                index: Some(
                    rest.strip_suffix(']')
                        .unwrap_or_else(|| panic!("{path}: unclosed [")),
                ),
            },
            None => Step {
                field: step,
                index: None,
            },
        })
        .collect();
    (&path[..dot], steps)
}

/// Follows `steps` through a JSON schema and a message at once, returning
/// the final schema node and the values it selects.
fn resolve<'a>(
    path: &str,
    schema: &'a Value,
    message: &Value,
    steps: &[Step<'_>],
) -> (&'a Value, Vec<Value>) {
    let mut node = schema;
    let mut values = vec![message.clone()];
    for (j, step) in steps.iter().enumerate() {
        node = &node["properties"][step.field];
        assert!(
            !node.is_null(),
            "{path}: no field {} in the schema",
            step.field
        );
        values = values.iter().map(|v| v[step.field].clone()).collect();
        if let Some(index) = step.index {
            assert_eq!(
                node["type"], "array",
                "{path}: {} is not an array",
                step.field
            );
            node = &node["items"];
            if step.is_slice() {
                assert_eq!(index, ":", "{path}: only whole slices are checked");
                assert_eq!(j + 1, steps.len(), "{path}: a slice must end the path");
                values = values
                    .iter()
                    .flat_map(|v| v.as_array().unwrap().clone())
                    .collect();
            } else {
                let i: usize = index
                    .parse()
                    .unwrap_or_else(|_| panic!("{path}: bad index {index}"));
                values = values
                    .iter()
                    .map(|v| {
                        v.get(i)
                            .unwrap_or_else(|| panic!("{path}: no element {i} in {v}"))
                            .clone()
                    })
                    .collect();
            }
        }
    }
    (node, values)
}

fn panels(tree: &Value, out: &mut Vec<String>) {
    match tree {
        Value::String(id) => out.push(id.clone()),
        Value::Object(split) => {
            panels(&split["first"], out);
            panels(&split["second"], out);
        }
        other => panic!("bad layout node {other}"),
    }
}

fn check_layout(name: &str, file: &Logged) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/foxglove")
        .join(name);
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut ids = Vec::new();
    panels(&layout["layout"], &mut ids);
    assert_eq!(ids.len(), configs.len(), "{name}: panels without a place");
    let topic = |t: &str| {
        file.topics
            .get(t)
            .unwrap_or_else(|| panic!("{name}: {t} is not logged"))
    };
    let (mut plots, mut scenes) = (0, 0);
    for id in &ids {
        let config = &configs[id.as_str()];
        assert!(config.is_object(), "{name}: panel {id} has no config");
        let kind = id.split('!').next().unwrap();
        match kind {
            "3D" => {
                scenes += 1;
                let shown: Vec<&String> = config["topics"]
                    .as_object()
                    .unwrap()
                    .iter()
                    .filter(|(_, t)| t["visible"] == true)
                    .map(|(t, _)| t)
                    .collect();
                for t in &shown {
                    assert_eq!(topic(t).0, "foxglove.SceneUpdate", "{name}: {t}");
                }
                // Foxglove 1.48 hides every topic the layout does not show.
                for (t, (schema, _, _)) in &file.topics {
                    if schema == "foxglove.SceneUpdate" {
                        assert!(shown.contains(&t), "{name}: {t} is not shown");
                    }
                }
                let follow = config["followTf"].as_str().unwrap();
                assert!(
                    file.frames.contains(follow),
                    "{name}: follows {follow}, not in {:?}",
                    file.frames
                );
                for key in config["transforms"].as_object().unwrap().keys() {
                    let frame = key.strip_prefix("frame:").unwrap();
                    assert!(file.frames.contains(frame), "{name}: no frame {frame}");
                }
            }
            "RosOut" => {
                let t = config["topicToRender"].as_str().unwrap();
                assert_eq!(topic(t).0, "foxglove.Log", "{name}: {t}");
            }
            "Plot" => {
                let index_mode = config["xAxisVal"] == "index";
                assert!(index_mode || config["xAxisVal"] == "timestamp");
                for p in config["paths"].as_array().unwrap() {
                    let value = p["value"].as_str().unwrap();
                    let (t, steps) = parse_path(value);
                    let (_, schema, message) = topic(t);
                    let (node, values) = resolve(value, schema, message, &steps);
                    let number =
                        |n: &Value| matches!(n["type"].as_str(), Some("number" | "integer"));
                    assert!(number(node), "{name}: {value} is not a number: {node}");
                    assert!(!values.is_empty(), "{name}: {value} selects nothing");
                    assert!(values.iter().all(Value::is_number), "{name}: {value}");
                    assert_eq!(
                        steps.last().unwrap().is_slice(),
                        index_mode,
                        "{name}: {value}: index-mode paths (only) end in a slice [:]"
                    );
                    plots += 1;
                }
            }
            other => panic!("{name}: unexpected panel kind {other}"),
        }
    }
    assert_eq!(scenes, 1, "{name}: one 3D panel");
    assert!(plots > 0, "{name}: no plots");
}

#[test]
fn layouts_refer_to_logged_topics_frames_and_fields() {
    let n = 8;
    let dir = common::scratch_dir("layouts");
    let log = dir.join("solve.mcap");
    common::write_iteration_log(&log, n, 0.01, 3);
    check_layout("sbcd-layout.json", &logged(&log));

    let animation = dir.join("plan.mcap");
    let (states, inputs) = common::rollout(n, 0.5, 0.0, 1);
    AnimationWriter::create(&animation, false, common::scene(n), &common::info())
        .unwrap()
        .write_plan(Rollout {
            states: &states,
            inputs: &inputs,
        })
        .unwrap();
    check_layout("sbcd-animation-layout.json", &logged(&animation));
    std::fs::remove_dir_all(dir).unwrap();
}
