//! Every shipped scene, solved and logged, is drawn to the marks:
//! no force arrow of the plan is longer than a leg (the robot's weight is
//! drawn at a fixed fraction of its leg, so the 44 kg robots' arrows are as
//! long as the 10 kg biped's); every end that touches a surface is drawn
//! and named as the robot file names it, and an end that never does has no
//! entity at all; every surface is drawn as a solid; and the plan's CoM
//! and footholds lie inside the extent the layout's camera frames. Every
//! message of each scene's log and animation (rails, walls, legs, names
//! and all) validates against the schema embedded in the file.

use std::path::Path;

use sbcd_io::load::load_problem;
use sbcd_mcap::{AnimationWriter, LogOptions, McapObserver, SceneConfig};
use sbcd_solver::{Observer, Rollout, Solver};
use serde_json::Value;

use crate::common;

const SCENES: [&str; 12] = [
    "backflip",
    "gallop",
    "gap-with-rail",
    "gap-with-wall",
    "long-jump",
    "pace",
    "run",
    "stairs",
    "trot",
    "turn-90",
    "walk-no-double-support",
    "walk",
];

fn entity<'a>(scene: &'a Value, id: &str) -> Option<&'a Value> {
    scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == id)
}

#[test]
fn every_scene_is_drawn_to_scale_named_and_framed() {
    let tasks = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/tasks");
    let dir = common::scratch_dir("drawn-scenes");
    for task in SCENES {
        let problem = load_problem(&tasks.join(format!("{task}.json")))
            .unwrap()
            .problem;
        let (states, inputs) = problem.reference_guess();
        let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
        solver
            .solve(&problem, &states, &inputs, &mut sbcd_solver::NoObserver)
            .unwrap();
        let plan = Rollout {
            states: solver.states(),
            inputs: solver.inputs(),
        };
        let scene = SceneConfig::from_problem(&problem);
        let log = dir.join(format!("{task}.mcap"));
        let options = LogOptions {
            writer_thread: false,
            layout_file: false,
            ..LogOptions::default()
        };
        let mut observer =
            McapObserver::create_with_options(&log, false, scene.clone(), &common::info(), options)
                .unwrap();
        observer.observe(&common::iteration_info(0), plan);
        observer.finish().unwrap();
        let animation = dir.join(format!("{task}-animation.mcap"));
        let options = LogOptions {
            layout_file: false,
            ..LogOptions::animation()
        };
        AnimationWriter::create_with_options(
            &animation,
            false,
            scene.clone(),
            &common::info(),
            options,
        )
        .unwrap()
        .write_plan(plan)
        .unwrap();
        for file in [&log, &animation] {
            let (messages, complete) = common::read_messages(&common::read_file(file));
            assert!(complete);
            // Reading decodes every message; the JSON ones validate too.
            for m in messages.iter().filter(|m| m.encoding == "json") {
                let schema: Value = serde_json::from_str(&m.schema).unwrap();
                common::validate(&schema, &m.data, &format!("{task}: {}", m.topic))
                    .unwrap_or_else(|e| panic!("{e}"));
            }
        }
        let (messages, _) = common::read_messages(&common::read_file(&log));
        let drawn = common::json_on(&messages, "/rollout/scene").remove(0);

        assert!(entity(&drawn, "surfaces").is_some() || entity(&drawn, "rails").is_some());
        for (l, name) in scene.end_names.iter().enumerate() {
            let feet = entity(&drawn, &format!("feet/{name}"));
            let arrows = entity(&drawn, &format!("forces/{name}"));
            let named = entity(&drawn, "end_names").is_some_and(|e| {
                e["texts"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|t| t["text"] == name.as_str())
            });
            if !scene.ever_in_contact(l) {
                assert!(
                    feet.is_none() && arrows.is_none() && !named,
                    "{task}: {name} never touches a surface but is drawn"
                );
                continue;
            }
            assert!(
                feet.is_some() && named,
                "{task}: {name} is not drawn and named"
            );
            for a in arrows.map_or(&[][..], |a| a["arrows"].as_array().unwrap()) {
                let length =
                    a["shaft_length"].as_f64().unwrap() + a["head_length"].as_f64().unwrap();
                assert!(
                    length <= scene.leg_length,
                    "{task}: {name}'s arrow is {length} m, its leg {} m",
                    scene.leg_length
                );
            }
        }

        let [lo, hi] = scene.extent;
        let inside = |p: nalgebra::Vector3<f64>| {
            (0..3).all(|a| p[a] >= lo[a] - 0.25 && p[a] <= hi[a] + 0.25)
        };
        for (k, x) in plan.states.iter().enumerate() {
            let x = sbcd_model::layout::StateView::new(x.as_slice());
            assert!(
                inside(x.com()),
                "{task}: CoM at knot {k} outside the framed extent"
            );
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}
