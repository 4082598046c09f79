//! The layouts generated for each robot's logs match the files they are
//! for, and name every end: for a task of every robot in `data/robots/`,
//! the iteration log's and the animation's layout (the attachment inside
//! the file, identical to the file beside it) plot every end under the
//! robot file's name for it, and so does the live view's layout (against
//! the iteration log's messages, which it serves). Every panel of a layout's tree has a config;
//! every topic a panel names is in the file (the 3D panel shows every scene
//! topic, the Log panel's topic is a `foxglove.Log`); the 3D panel follows
//! a frame of the file's `/tf`; and every plotted message path (and custom
//! x-axis path) resolves, through the schema embedded in the file and
//! through a message of the file, to a number (plots over time or over the
//! iteration number) or, for index-mode plots, ends in a slice `[:]` over
//! an array of numbers. The shipped `data/foxglove/` layouts are the walk's.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use crate::common;
use sbcd_io::load::load_problem;
use sbcd_mcap::{AnimationWriter, LAYOUT_ATTACHMENT, McapObserver, SceneConfig, layout_path};
use sbcd_solver::{Observer, Rollout};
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
        let data = m.data;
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
        // Plots read only the JSON topics: their paths resolve through JSON Schemas.
        let schema = match m.schema_encoding.as_str() {
            "jsonschema" => serde_json::from_str(&m.schema).unwrap(),
            _ => Value::Null,
        };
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

fn check_layout(name: &str, layout: &Value, file: &Logged) {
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
                let custom = config["xAxisVal"] == "custom";
                assert!(index_mode || custom || config["xAxisVal"] == "timestamp");
                let x_path = custom.then(|| config["xAxisPath"].clone());
                for p in config["paths"].as_array().unwrap().iter().chain(&x_path) {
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

/// The layout attached to the MCAP file at `path`, checked to be the one
/// written beside it.
fn attached_layout(path: &Path) -> Value {
    let bytes = common::read_file(path);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let index = summary
        .attachment_indexes
        .iter()
        .find(|a| a.name == LAYOUT_ATTACHMENT)
        .unwrap_or_else(|| panic!("{}: no layout attachment", path.display()));
    let attachment = mcap::read::attachment(&bytes, index).unwrap();
    let beside = std::fs::read(layout_path(path)).unwrap();
    assert_eq!(*attachment.data, beside[..], "{}", path.display());
    serde_json::from_slice(&attachment.data).unwrap()
}

/// Every label of the panel `id`'s series.
fn labels(layout: &Value, id: &str) -> Vec<String> {
    layout["configById"][id]["paths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["label"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn every_robots_layouts_name_every_end_and_resolve_every_path() {
    let tasks = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/tasks");
    let dir = common::scratch_dir("layouts");
    for task in ["walk", "trot", "gap-with-rail"] {
        let loaded = load_problem(&tasks.join(format!("{task}.json"))).unwrap();
        let problem = loaded.problem;
        let scene = SceneConfig::from_problem(&problem);
        let ends = scene.end_names.clone();
        let (states, inputs) = problem.reference_guess();
        let rollout = Rollout {
            states: &states,
            inputs: &inputs,
        };
        let log = dir.join(format!("{task}.mcap"));
        let mut observer =
            McapObserver::create(&log, false, scene.clone(), &common::info()).unwrap();
        for i in 0..2 {
            observer.observe(&common::iteration_info(i), rollout);
        }
        observer.finish().unwrap();
        let layout = attached_layout(&log);
        check_layout(task, &layout, &logged(&log));
        let forces = labels(&layout, "Plot!forces");
        for name in &ends {
            assert!(
                forces.contains(&format!("{name} f_z")),
                "{task}: {name}: {forces:?}"
            );
        }

        // The live view serves the iteration log's topics and messages.
        let live = sbcd_mcap::live_layout(&scene);
        check_layout(&format!("{task} live"), &live, &logged(&log));
        assert_eq!(live["configById"]["3D!rollout"]["followTf"], "knot_0");
        let forces = labels(&live, "Plot!forces");
        for name in &ends {
            assert!(
                forces.contains(&format!("{name} f_z")),
                "{task} live: {name}"
            );
        }

        let animation = dir.join(format!("{task}-animation.mcap"));
        AnimationWriter::create(&animation, false, scene, &common::info())
            .unwrap()
            .write_plan(rollout)
            .unwrap();
        let layout = attached_layout(&animation);
        check_layout(task, &layout, &logged(&animation));
        let (forces, contacts) = (
            labels(&layout, "Plot!forces"),
            labels(&layout, "Plot!contact"),
        );
        for name in &ends {
            assert!(
                forces.contains(&format!("{name} f_z")),
                "{task}: {name}: {forces:?}"
            );
            assert!(contacts.contains(name), "{task}: {name}: {contacts:?}");
        }

        if task == "walk" {
            let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/foxglove");
            for (file, generated) in [
                ("sbcd-layout.json", layout_path(&log)),
                ("sbcd-animation-layout.json", layout_path(&animation)),
            ] {
                assert_eq!(
                    std::fs::read_to_string(shipped.join(file)).unwrap(),
                    std::fs::read_to_string(&generated).unwrap(),
                    "data/foxglove/{file} is not the walk's generated layout: copy {}",
                    generated.display()
                );
            }
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}
