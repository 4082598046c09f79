//! Every message of the iteration log and of the animation decodes against
//! the schema embedded in the file: a well-known message is protobuf with
//! the Foxglove SDK's schema (its `FileDescriptorSet`) and decodes as the
//! SDK's struct with no byte left unread; a custom message is JSON that
//! validates (strictly: no undeclared fields) against its JSON Schema, of
//! the shape viewers accept: a root object, typed fields, no arrays of
//! arrays, no nulls. A message that breaks its schema is refused.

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
        if m.schema_encoding == "protobuf" {
            // Read as the SDK's struct (common::read_messages); the schema is the SDK's.
            assert_eq!(m.encoding, "protobuf", "{}", m.topic);
            assert_eq!(m.schema_data, sdk_schema(&m.schema_name), "{}", m.topic);
            continue;
        }
        assert_eq!(
            (m.schema_encoding.as_str(), m.encoding.as_str()),
            ("jsonschema", "json"),
            "{}",
            m.topic
        );
        assert!(m.schema_name.starts_with("sbcd."), "{}", m.schema_name);
        let schema: Value = serde_json::from_str(&m.schema).unwrap();
        assert_eq!(
            schema["type"], "object",
            "{}: root is not an object",
            m.schema_name
        );
        assert_eq!(schema["title"], m.schema_name.as_str());
        check_schema_shape(&schema, &m.schema_name);
        common::validate(&schema, &m.data, &m.topic).unwrap_or_else(|e| panic!("{e}"));
    }
    messages.len()
}

/// The Foxglove SDK's protobuf schema of the well-known message `name`.
fn sdk_schema(name: &str) -> Vec<u8> {
    use foxglove::Encode;
    use foxglove::messages::{FrameTransform, FrameTransforms, Log, SceneUpdate};
    let schema = match name {
        "foxglove.SceneUpdate" => SceneUpdate::get_schema(),
        "foxglove.FrameTransforms" => FrameTransforms::get_schema(),
        "foxglove.FrameTransform" => FrameTransform::get_schema(),
        "foxglove.Log" => Log::get_schema(),
        _ => panic!("{name} is not a well-known message of the logs"),
    }
    .unwrap();
    assert_eq!(schema.name, name);
    assert_eq!(schema.encoding, "protobuf");
    schema.data.to_vec()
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
    assert_eq!(scene["deletions"][0]["type"], "ALL");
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

/// A message that breaks its schema is refused: a protobuf message with a
/// field its type does not have, cut short, or of another type; JSON with
/// an undeclared field or a wrong type.
#[test]
fn a_message_that_breaks_its_schema_is_refused() {
    let dir = common::scratch_dir("schema-bad");
    let path = dir.join("solve.mcap");
    common::write_iteration_log(&path, 4, 0.02, 1);
    let (messages, _) = common::read_messages(&common::read_file(&path));
    let scene = messages
        .iter()
        .find(|m| m.topic == "/rollout/scene")
        .unwrap();
    let decode = |data: &[u8]| common::decode("protobuf", "foxglove.SceneUpdate", data);
    assert!(decode(&scene.raw).is_ok());
    // Field 15, a varint: SceneUpdate has fields 1 and 2 only.
    let mut extra = scene.raw.clone();
    extra.extend_from_slice(&[15 << 3, 1]);
    assert!(decode(&extra).is_err(), "an unknown field");
    assert!(
        decode(&scene.raw[..scene.raw.len() - 3]).is_err(),
        "cut short"
    );
    let log = messages.iter().find(|m| m.topic == "/solver/log").unwrap();
    assert!(decode(&log.raw).is_err(), "a Log read as a SceneUpdate");

    let iteration = messages
        .iter()
        .find(|m| m.topic == "/solver/iteration")
        .unwrap();
    let schema: Value = serde_json::from_str(&iteration.schema).unwrap();
    let mut bad = iteration.data.clone();
    bad["costt"] = 1.0.into();
    assert!(common::validate(&schema, &bad, "undeclared").is_err());
    let mut bad = iteration.data.clone();
    bad["cost"] = "1".into();
    assert!(common::validate(&schema, &bad, "a string cost").is_err());
    std::fs::remove_dir_all(dir).unwrap();
}
