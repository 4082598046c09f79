//! Foxglove layouts generated for each log from its scene: every end
//! plotted under the name the robot file gives it, in the colour it is
//! drawn in, and the iteration log's camera framing the task's extent.
//!
//! A layout is written beside its MCAP file ([`layout_path`]: `walk.mcap`
//! → `walk.layout.json`, for Foxglove's *Layouts → Import from file*) and
//! inside it as the attachment [`LAYOUT_ATTACHMENT`].

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use sbcd_ocp::{CostPart, SolverFigure};
use serde_json::{Value, json};

use crate::animation::{
    ANIMATION_PLAN_TOPIC, ANIMATION_SCENE_TOPIC, ANIMATION_STATE_TOPIC, BASE_FRAME,
};
use crate::observer::{
    ROLLOUT_SCENE_TOPIC, ROLLOUT_STATE_TOPIC, SOLVER_ITERATION_TOPIC, SOLVER_LOG_TOPIC,
};
use crate::scene::{SceneConfig, end_colours};

/// Name of the layout's attachment in each MCAP file.
pub const LAYOUT_ATTACHMENT: &str = "foxglove-layout.json";

/// The layout file written beside an MCAP file: its name with `.mcap`
/// replaced by (or, without it, followed by) `.layout.json`.
pub fn layout_path(mcap: &Path) -> PathBuf {
    let name = mcap.file_name().map_or_else(String::new, |n| {
        let n = n.to_string_lossy();
        n.strip_suffix(".mcap").unwrap_or(&n).to_string()
    });
    mcap.with_file_name(format!("{name}.layout.json"))
}

/// The camera's field of view (degrees, vertical) and its pitch from the
/// vertical (degrees): a view from the front-left and above.
const FOVY: f64 = 45.0;
const PHI: f64 = 62.0;
const THETA: f64 = 18.0;

/// `#rrggbb` of end `l`'s colour on the ground.
fn end_hex(l: usize) -> String {
    let [r, g, b, _] = end_colours(l)[0];
    let byte = |c: f64| (c * 255.0).round().clamp(0.0, 255.0) as u8;
    format!("#{:02x}{:02x}{:02x}", byte(r), byte(g), byte(b))
}

/// A Plot panel: `series` as (path, label, colour); over the iteration
/// number (`x_path`), over log time, or in index mode (`index`).
fn plot(title: &str, series: &[(String, String, String)], x: PlotX<'_>) -> Value {
    let paths: Vec<Value> = series
        .iter()
        .map(|(value, label, color)| {
            json!({"value": value, "label": label, "color": color, "enabled": true,
                   "timestampMethod": "receiveTime"})
        })
        .collect();
    let mut config = json!({
        "foxglovePanelTitle": title,
        "paths": paths,
        "showLegend": true,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "sidebarDimension": 240,
    });
    let fields = match x {
        PlotX::Path(path) => {
            json!({"xAxisVal": "custom", "xAxisPath": {"value": path, "enabled": true}, "isSynced": false})
        }
        PlotX::Time => json!({"xAxisVal": "timestamp", "isSynced": true}),
        PlotX::Index => json!({"xAxisVal": "index", "isSynced": false}),
    };
    if let (Some(c), Value::Object(f)) = (config.as_object_mut(), fields) {
        c.extend(f);
    }
    config
}

#[derive(Clone, Copy)]
enum PlotX<'a> {
    Path(&'a str),
    Time,
    Index,
}

/// The 3D panel's settings: the camera, the grid in `world` on the ground,
/// the frames drawn small, and `topics` shown.
fn three_d(title: &str, camera: Value, follow: (&str, &str), topics: &[&str]) -> Value {
    let topics: serde_json::Map<String, Value> = topics
        .iter()
        .map(|t| (t.to_string(), json!({"visible": true})))
        .collect();
    json!({
        "foxglovePanelTitle": title,
        "cameraState": camera,
        "followMode": follow.0,
        "followTf": follow.1,
        "scene": {"enableStats": false,
                  "transforms": {"showLabel": false, "axisScale": 0.2, "lineWidth": 1, "lineColor": "#707070"}},
        "transforms": {"frame:world": {"visible": false}},
        "layers": {"grid": {"visible": true, "layerId": "foxglove.Grid", "instanceId": "grid",
                            "label": "Grid", "frameId": crate::WORLD_FRAME, "frameLocked": true,
                            "size": 20, "divisions": 40, "lineWidth": 1, "color": "#3a3a3a",
                            "position": [0, 0, -0.001], "rotation": [0, 0, 0]}},
        "topics": topics,
        "imageMode": {},
    })
}

fn camera(target_offset: [f64; 3], distance: f64) -> Value {
    json!({"perspective": true, "distance": round3(distance), "phi": PHI, "thetaOffset": THETA,
           "target": [0, 0, 0], "targetOffset": target_offset.map(round3),
           "targetOrientation": [0, 0, 0, 1], "fovy": FOVY, "near": 0.01, "far": 5000})
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// The camera distance at which a box of size `size` (m) fills the panel,
/// seen from the camera's yaw `THETA` and pitch `PHI`: its width on screen
/// against the panel's width (about 2.7 times its height), its height
/// (the box's height and its foreshortened depth) against the panel's
/// height, with 45 % to spare (perspective enlarges the near side).
fn framing_distance(size: [f64; 3]) -> f64 {
    let half_fov = (0.5 * FOVY).to_radians().tan();
    let (yaw, pitch) = (THETA.to_radians(), PHI.to_radians());
    let across = size[0] * yaw.cos() + size[1] * yaw.sin();
    let depth = size[0] * yaw.sin() + size[1] * yaw.cos();
    let high = size[2] * pitch.sin() + depth * pitch.cos();
    let distance = 0.5 * (across / PANEL_ASPECT).max(high) / half_fov;
    1.45 * distance.max(MIN_FRAMED)
}

/// Width over height of the 3D panel in the layout on a 16:9 screen.
const PANEL_ASPECT: f64 = 2.7;
/// Room above the extent for the status text in the live view (m).
const STATUS_ROOM: f64 = 1.0;
/// The iteration status text: its lines, its widest line (characters) and
/// a character's width and a line's height in units of the font size.
const STATUS_LINES: f64 = 5.0;
const STATUS_CHARS: f64 = 56.0;
const CHAR_WIDTH: f64 = 0.5;
const LINE_HEIGHT: f64 = 1.25;
/// The status text's widest line spans this fraction of the extent's
/// horizontal diagonal (at least [`MIN_STATUS_WIDTH`] m long).
const STATUS_WIDTH: f64 = 1.2;
const MIN_STATUS_WIDTH: f64 = 1.5;

/// The status text's font size (m, a line's height in the world) for a
/// box `lo`–`hi`: the text is as wide, against the framed box, for every task.
pub(crate) fn status_font_size(lo: &Vector3<f64>, hi: &Vector3<f64>) -> f64 {
    let diagonal = (hi - lo).xy().norm().max(MIN_STATUS_WIDTH);
    STATUS_WIDTH * diagonal / (STATUS_CHARS * CHAR_WIDTH)
}

/// The status text's half height, as the camera sees it, in world z (m).
fn status_half_height(font: f64) -> f64 {
    0.5 * STATUS_LINES * LINE_HEIGHT * font / PHI.to_radians().sin()
}

/// Where the status text (lines of `font` m, centred on its anchor) is
/// centred over the box `lo`–`hi`: above its middle, high enough that,
/// seen from the camera's pitch [`PHI`], its lowest line (and a line to
/// spare) clears the far top edge of the box, so it never covers the plan.
pub(crate) fn status_anchor(lo: &Vector3<f64>, hi: &Vector3<f64>, font: f64) -> Vector3<f64> {
    let centre = 0.5 * (lo + hi);
    let far = 0.5 * (hi - lo).xy().norm() / PHI.to_radians().tan();
    let clear = status_half_height(font) + LINE_HEIGHT * font;
    Vector3::new(centre.x, centre.y, hi.z + far + clear)
}
/// The smallest framed size (m): a jump in place is seen with its flight.
const MIN_FRAMED: f64 = 2.2;

/// The layout of an iteration log: the 3D panel framing the task's extent
/// ([`SceneConfig::extent`]); the cost, the line-search step and the
/// smallest constraint value over the iteration number; each end's
/// vertical force per interval and their sum in index mode; the solver log.
pub fn iteration_layout(scene: &SceneConfig) -> Value {
    // The extent and, above it, the solver's status.
    let [lo, hi] = scene.extent;
    let font = status_font_size(&lo, &hi);
    let top = status_anchor(&lo, &hi, font).z + status_half_height(font);
    let hi = Vector3::new(hi.x, hi.y, top);
    let centre = 0.5 * (lo + hi);
    let size = hi - lo;
    let camera = camera(
        [centre.x, centre.y, centre.z],
        framing_distance([size.x, size.y, size.z]),
    );
    solver_layout(
        scene,
        three_d(
            "Rollout",
            camera,
            ("follow-none", crate::WORLD_FRAME),
            &[ROLLOUT_SCENE_TOPIC],
        ),
        PlotX::Path("/solver/iteration.iteration"),
        "per iteration",
    )
}

/// The layout of a live view ([`crate::LiveServer`]): the iteration log's
/// panels, with the 3D panel following the plan's first knot (the robot
/// now, frame `knot_0`) at a distance fit for a window of the task, and
/// the solver's figures over time, one point per replan (each replan
/// numbers its iterations from 0).
pub fn live_layout(scene: &SceneConfig) -> Value {
    let [lo, hi] = scene.extent;
    let size = hi - lo;
    let reach = scene.hips.iter().map(|h| h.xy().norm()).fold(0.0, f64::max) + scene.leg_length;
    let distance = framing_distance([size.x.min(3.0), size.y.min(3.0), reach + STATUS_ROOM]);
    let camera = camera([0.6, 0.0, 0.0], distance);
    let knot = crate::knot_frame(0);
    solver_layout(
        scene,
        three_d(
            "Plan (live)",
            camera,
            ("follow-position", &knot),
            &[ROLLOUT_SCENE_TOPIC],
        ),
        PlotX::Time,
        "per replan",
    )
}

/// The label of the solver's `problem_cost`: the cost parts it sums
/// (`task + complementarity`), from the table of cost parts.
fn problem_cost_label() -> String {
    let parts: Vec<&str> = CostPart::ALL
        .into_iter()
        .filter(|p| p.solver_figure() == SolverFigure::ProblemCost)
        .map(CostPart::name)
        .collect();
    parts.join(" + ")
}

/// The iteration log's panels around `view`, the solver's figures plotted
/// against `x` (`per`: what a point is).
fn solver_layout(scene: &SceneConfig, view: Value, x: PlotX<'_>, per: &str) -> Value {
    let figure = |field: &str, label: &str, color: &str| {
        (
            format!("{SOLVER_ITERATION_TOPIC}.{field}"),
            label.to_string(),
            color.to_string(),
        )
    };
    let mut forces: Vec<_> = scene
        .end_names
        .iter()
        .enumerate()
        .map(|(l, name)| {
            (
                format!("{ROLLOUT_STATE_TOPIC}.ends[{l}].force_z[:]"),
                format!("{name} f_z"),
                end_hex(l),
            )
        })
        .collect();
    forces.push((
        format!("{ROLLOUT_STATE_TOPIC}.total_force_z[:]"),
        "sum f_z".into(),
        "#aaaaaa".into(),
    ));
    let forces_title = match x {
        PlotX::Path(_) => "Vertical force per interval (N), this iteration",
        _ => "Vertical force per interval (N), this plan",
    };
    json!({
        "configById": {
            "3D!rollout": view,
            "Plot!cost": plot(&format!("Cost {per}"), &[
                figure("cost", "cost", "#4e98e2"),
                figure("problem_cost", &problem_cost_label(), "#f5774d"),
                figure("barrier_cost", "barrier cost", "#61cbff"),
            ], x),
            "Plot!step": plot(&format!("Line-search step {per}"), &[figure("step", "step", "#9cdb4e")], x),
            "Plot!constraint": plot(&format!("Smallest constraint value {per}"),
                &[figure("min_constraint", "min constraint", "#f7df71")], x),
            "Plot!forces": plot(forces_title, &forces, PlotX::Index),
            "RosOut!log": {"foxglovePanelTitle": "Solver log", "topicToRender": SOLVER_LOG_TOPIC,
                           "minLogLevel": 1, "searchTerms": []},
        },
        "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
        "layout": {"direction": "column", "splitPercentage": 60, "first": "3D!rollout",
            "second": {"direction": "row", "splitPercentage": 30,
                "first": {"direction": "column", "first": "Plot!cost", "second": "Plot!step"},
                "second": {"direction": "row", "splitPercentage": 50,
                    "first": {"direction": "column", "first": "Plot!constraint", "second": "Plot!forces"},
                    "second": "RosOut!log"}}},
    })
}

/// The layout of an animation: the 3D panel following the base at a
/// distance fit for the robot's size, each end's vertical force, the CoM
/// height and each end's contact over plan time.
pub fn animation_layout(scene: &SceneConfig) -> Value {
    let reach = scene.hips.iter().map(|h| h.xy().norm()).fold(0.0, f64::max) + scene.leg_length;
    let camera = camera([0.0, 0.0, -0.3 * scene.leg_length], 2.5 * reach.max(0.5));
    let per_end = |field: &str, suffix: &str| -> Vec<(String, String, String)> {
        scene
            .end_names
            .iter()
            .enumerate()
            .map(|(l, name)| {
                (
                    format!("{ANIMATION_STATE_TOPIC}.ends[{l}].{field}"),
                    format!("{name}{suffix}"),
                    end_hex(l),
                )
            })
            .collect()
    };
    let com = [(
        format!("{ANIMATION_STATE_TOPIC}.com_z"),
        "CoM z".to_string(),
        "#ff8c00".to_string(),
    )];
    json!({
        "configById": {
            "3D!plan": three_d("Plan", camera, ("follow-position", BASE_FRAME),
                               &[ANIMATION_SCENE_TOPIC, ANIMATION_PLAN_TOPIC]),
            "Plot!forces": plot("Vertical force (N) over plan time (s)", &per_end("force_z", " f_z"), PlotX::Time),
            "Plot!com": plot("CoM height (m) over plan time (s)", &com, PlotX::Time),
            "Plot!contact": plot("Contact surface (-1: in the air)", &per_end("contact", ""), PlotX::Time),
        },
        "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1},
        "layout": {"direction": "column", "splitPercentage": 65, "first": "3D!plan",
            "second": {"direction": "row", "splitPercentage": 40, "first": "Plot!forces",
                "second": {"direction": "row", "first": "Plot!com", "second": "Plot!contact"}}},
    })
}

/// A layout as the text written to files: pretty JSON with a final newline.
pub(crate) fn layout_text(layout: &Value) -> String {
    let mut text = serde_json::to_string_pretty(layout).unwrap_or_default();
    text.push('\n');
    text
}

/// Writes `layout` beside the MCAP file at `mcap` ([`layout_path`]),
/// replacing an existing file only with `force`.
pub(crate) fn write_layout_file(
    mcap: &Path,
    force: bool,
    layout: &str,
) -> Result<(), crate::McapLogError> {
    let path = layout_path(mcap);
    let mut file = crate::path::open_output(&path, force)?;
    std::io::Write::write_all(&mut file, layout.as_bytes())
        .map_err(|source| crate::McapLogError::Io { path, source })
}
