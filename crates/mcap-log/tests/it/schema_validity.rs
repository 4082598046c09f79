//! Every message of the iteration log and of the animation is valid JSON
//! that validates (strictly: no undeclared fields) against the schema
//! embedded in the file, and every embedded schema is of the shape viewers
//! accept: a root object, typed fields, no arrays of arrays, no nulls.

use crate::common;
use nalgebra::{Vector2, Vector3};
use sbcd_mcap::{AnimationWriter, McapObserver};
use sbcd_ocp::{Extent, Surface};
use sbcd_solver::{Observer, Rollout};
use serde_json::Value;

/// Checks the schema's shape, returning how many array nodes it has.
fn check_schema_shape(schema: &Value, at: &str) -> usize {
    let s = schema
        .as_object()
        .unwrap_or_else(|| panic!("{at}: not an object"));
    assert!(!schema.to_string().contains("null"), "{at}: mentions null");
    let mut arrays = 0;
    match s.get("type").and_then(Value::as_str) {
        Some("object") => {
            for (k, v) in s["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{at}: object without properties"))
            {
                arrays += check_schema_shape(v, &format!("{at}.{k}"));
            }
        }
        Some("array") => {
            arrays += 1;
            let items = &s["items"];
            assert_ne!(items["type"], "array", "{at}: array of arrays");
            arrays += check_schema_shape(items, &format!("{at}[]"));
        }
        Some("number" | "integer" | "string" | "boolean") => {}
        // Integer enums are oneOf of integer constants.
        None => {
            for alt in s["oneOf"]
                .as_array()
                .unwrap_or_else(|| panic!("{at}: untyped"))
            {
                assert!(
                    alt["const"].is_u64(),
                    "{at}: enum value {alt} is not an integer"
                );
            }
        }
        Some(other) => panic!("{at}: unexpected type {other}"),
    }
    arrays
}

fn check_file(bytes: &[u8], expected_topics: &[(&str, &str)]) -> usize {
    let (messages, complete) = common::read_messages(bytes);
    assert!(complete);
    assert!(!messages.is_empty());
    for (topic, schema_name) in expected_topics {
        assert!(
            messages
                .iter()
                .any(|m| m.topic == *topic && m.schema_name == *schema_name),
            "no {topic} message with schema {schema_name}"
        );
    }
    for m in &messages {
        let schema: Value = serde_json::from_str(&m.schema).unwrap();
        assert_eq!(
            schema["type"], "object",
            "{}: root is not an object",
            m.schema_name
        );
        assert_eq!(schema["title"], m.schema_name.as_str());
        check_schema_shape(&schema, &m.schema_name);
        let value: Value = serde_json::from_str(&m.data)
            .unwrap_or_else(|e| panic!("{} at {}: invalid JSON: {e}", m.topic, m.log_time));
        common::validate(&schema, &value, &m.topic).unwrap_or_else(|e| panic!("{e}"));
    }
    messages.len()
}

/// The entity `id` of a `SceneUpdate` message.
fn entity_of(scene: &Value, id: &str) -> Value {
    scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == id)
        .unwrap_or_else(|| panic!("no entity {id}"))
        .clone()
}

#[test]
fn iteration_log_messages_validate_against_their_schemas() {
    let n = 6;
    let dir = common::scratch_dir("schema-log");
    let path = dir.join("solve.mcap");
    common::write_iteration_log(&path, n, 0.02, 3);
    let count = check_file(
        &common::read_file(&path),
        &[
            ("/rollout/scene", "foxglove.SceneUpdate"),
            ("/solver/iteration", "sbcd.SolverIteration"),
            ("/rollout/state", "sbcd.RolloutState"),
            ("/tf", "foxglove.FrameTransforms"),
            ("/solver/log", "foxglove.Log"),
        ],
    );
    // Four per-iteration topics and the start note.
    assert_eq!(count, 3 * 4 + 1);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn animation_messages_validate_against_their_schemas() {
    let n = 4;
    let dir = common::scratch_dir("schema-anim");
    let path = dir.join("plan.mcap");
    let (states, inputs) = common::rollout(n, 0.5, 0.0, 1);
    // A bounded surface besides the ground: a 0.3 m × 0.2 m step 0.1 m up.
    let mut scene = common::scene(n);
    let corners = [(-0.15, -0.1), (0.15, -0.1), (0.15, 0.1), (-0.15, 0.1)];
    scene.surfaces.push(Surface {
        origin: Vector3::new(1.0, 0.0, 0.1),
        normal: Vector3::z(),
        extent: Some(Extent {
            vertices: corners.map(|(x, y)| Vector2::new(x, y)).to_vec(),
            margin: 0.02,
        }),
    });
    let writer = AnimationWriter::create(&path, false, scene, &common::info()).unwrap();
    writer
        .write_plan(Rollout {
            states: &states,
            inputs: &inputs,
        })
        .unwrap();
    check_file(
        &common::read_file(&path),
        &[
            ("/animation/plan", "foxglove.SceneUpdate"),
            ("/animation/scene", "foxglove.SceneUpdate"),
            ("/tf", "foxglove.FrameTransform"),
            ("/animation/state", "sbcd.AnimationState"),
        ],
    );
    // The ground is a slab, the step a block from its top down to the ground.
    let (messages, _) = common::read_messages(&common::read_file(&path));
    let scene = common::json_on(&messages, "/animation/plan").remove(0);
    let entity = |id: &str| entity_of(&scene, id);
    let cubes = entity("surfaces")["cubes"].as_array().unwrap().clone();
    assert_eq!(cubes.len(), 2);
    let (z, height) = (
        cubes[1]["pose"]["position"]["z"].as_f64().unwrap(),
        cubes[1]["size"]["z"].as_f64().unwrap(),
    );
    assert!((z + 0.5 * height - 0.1).abs() < 1e-9 && (z - 0.5 * height).abs() < 1e-9);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn scene_update_draws_every_part_of_the_rollout() {
    let n = 8;
    let dir = common::scratch_dir("schema-scene");
    let path = dir.join("solve.mcap");
    let mut scene = common::scene(n);
    // The left foot swings over intervals 1 and 2: in the air at knot 2.
    scene.contacts.rows[2][1] = None;
    let mut observer = McapObserver::create(&path, false, scene, &common::info()).unwrap();
    let (states, inputs) = common::rollout(n, 0.5, 0.0, 3);
    observer.observe(
        &common::iteration_info(0),
        Rollout {
            states: &states,
            inputs: &inputs,
        },
    );
    observer.finish().unwrap();
    let (messages, _) = common::read_messages(&common::read_file(&path));
    let scene = common::json_on(&messages, "/rollout/scene").remove(0);
    // Each message replaces the whole scene.
    assert_eq!(scene["deletions"][0]["type"], 1);
    let entity = |id: &str| entity_of(&scene, id);
    assert_eq!(entity("com")["spheres"].as_array().unwrap().len(), n + 1);
    let path_points = entity("com_path")["lines"][0]["points"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(path_points, n * sbcd_mcap::PATH_SAMPLES_PER_INTERVAL + 1);
    // A foot standing still is one box: the right foot stands at x = 0 and
    // 0.4 (it swings in intervals 3 and 7, so the last knot is in the air).
    let right = entity("feet/right_foot")["cubes"]
        .as_array()
        .unwrap()
        .clone();
    let xs: Vec<f64> = right
        .iter()
        .map(|c| c["pose"]["position"]["x"].as_f64().unwrap())
        .collect();
    assert_eq!(xs, [0.0, 0.4]);
    assert!(right.iter().all(|c| c["color"]["a"] == 1.0), "opaque boxes");
    // The left foot: on the ground at x = 0, landed at knot 3, and on to
    // 0.8; in the air at knot 2, where only its swing path is drawn.
    let left = entity("feet/left_foot")["cubes"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(left.len(), 3);
    assert_ne!(
        left[0]["color"], right[0]["color"],
        "each end has its colour"
    );
    assert!(left.iter().all(|c| c["color"] == left[0]["color"]));
    // A leg from the hip to the end at the first and the last knot where
    // the end touches: the right foot is in the air at the last.
    let legs = entity("legs/right_foot")["lines"][0]["points"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(legs, 2);
    // Each end is named once, in its colour.
    let texts = entity("end_names")["texts"].clone();
    let names: Vec<&str> = texts
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["text"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["right_foot", "left_foot"]);
    // Swing paths: the right foot's two swings as a line list, the one the
    // contacts see start and end lifted, in 8 pieces (16 points), the last
    // (in the air until the end) straight (2 points).
    assert_eq!(
        entity("swings/right_foot")["lines"][0]["points"]
            .as_array()
            .unwrap()
            .len(),
        18
    );
    // The right foot is in stance in 3 of every 4 intervals, so 6 arrows over 8.
    let arrows = entity("forces/right_foot")["arrows"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(arrows.len(), 6);
    for a in &arrows {
        // Forces push up through the CoM: the arrow's length is force × scale.
        let len = a["shaft_length"].as_f64().unwrap() + a["head_length"].as_f64().unwrap();
        assert!(len > 0.1 && len < 1.0, "arrow length {len}");
        assert_ne!(a["color"], right[0]["color"], "arrows are not feet");
    }
    assert_eq!(entity("surfaces")["cubes"].as_array().unwrap().len(), 1);
    let status = entity("label")["texts"][0]["text"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        status.starts_with("iteration 0: initial guess\ncost 1.000000e3"),
        "{status}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
