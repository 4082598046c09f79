//! The shipped Foxglove layout (`data/foxglove/sbcd-layout.json`) matches
//! what the logs contain: every panel of its tree has a config, the 3D panel
//! shows the scene topics, and every plotted path names a topic of the log
//! and a field of that topic's schema — a number for plots over time, an
//! array of numbers for index-mode plots.

use serde_json::Value;

fn schema_of(topic: &str) -> Option<&'static str> {
    match topic {
        "/solver/iteration" => Some(sbcd_mcap::SOLVER_ITERATION_SCHEMA),
        "/rollout/state" => Some(sbcd_mcap::ROLLOUT_STATE_SCHEMA),
        "/animation/state" => Some(sbcd_mcap::ANIMATION_STATE_SCHEMA),
        _ => None,
    }
}

/// Follows `.field`, `.field[i]` steps through a schema.
fn resolve<'a>(schema: &'a Value, steps: &str) -> &'a Value {
    let mut node = schema;
    for step in steps.split('.').filter(|s| !s.is_empty()) {
        let (name, index) = match step.split_once('[') {
            Some((n, rest)) => (n, Some(rest.trim_end_matches(']'))),
            None => (step, None),
        };
        node = &node["properties"][name];
        assert!(
            !node.is_null(),
            "no field {name} in the schema (path step {step})"
        );
        if index.is_some() {
            assert_eq!(node["type"], "array", "{name} is indexed but not an array");
            node = &node["items"];
        }
    }
    node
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

#[test]
fn layout_refers_to_logged_topics_and_fields() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/foxglove/sbcd-layout.json"
    );
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let configs = layout["configById"].as_object().unwrap();
    let mut ids = Vec::new();
    panels(&layout["layout"], &mut ids);
    assert_eq!(ids.len(), configs.len());
    let mut plotted_topics = Vec::new();
    for id in &ids {
        let config = &configs[id.as_str()];
        assert!(config.is_object(), "panel {id} has no config");
        if id.starts_with("3D!") {
            assert_eq!(config["topics"]["/rollout/scene"]["visible"], true);
            assert_eq!(config["topics"]["/animation/scene"]["visible"], true);
            continue;
        }
        assert!(id.starts_with("Plot!"), "unexpected panel {id}");
        let index_mode = config["xAxisVal"] == "index";
        assert!(index_mode || config["xAxisVal"] == "timestamp");
        for p in config["paths"].as_array().unwrap() {
            let value = p["value"].as_str().unwrap();
            let (topic, field) = value.split_at(value.find('.').unwrap());
            let schema: Value = serde_json::from_str(
                schema_of(topic).unwrap_or_else(|| panic!("{topic} is not logged")),
            )
            .unwrap();
            let node = resolve(&schema, field);
            if index_mode {
                assert_eq!(node["type"], "array", "{value}");
                assert_eq!(node["items"]["type"], "number", "{value}");
            } else {
                assert_eq!(node["type"], "number", "{value}");
            }
            plotted_topics.push(topic.to_string());
        }
    }
    for wanted in [
        "/solver/iteration.cost",
        "/solver/iteration.step",
        "/solver/iteration.min_constraint",
    ] {
        assert!(
            configs.values().any(|c| c["paths"]
                .as_array()
                .is_some_and(|ps| ps.iter().any(|p| p["value"] == wanted))),
            "no plot of {wanted}"
        );
    }
    assert!(plotted_topics.iter().any(|t| t == "/rollout/state"));
}
