//! The final plan as an animation in trajectory time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use foxglove::messages::{FrameTransform, SceneUpdate};
use nalgebra::{UnitQuaternion, Vector3};
use sbcd_model::layout::{InputView, Layout, StateView};
use sbcd_model::{SwingInterval, end_wrench};
use sbcd_solver::Rollout;

use crate::McapLogError;
use crate::file::{
    ANIMATION_STATE_SCHEMA, LogInfo, LogOptions, McapWriter, add_channel, finish_writer,
    open_writer, write_info, write_message,
};
use crate::iteration::END_LABEL_HEIGHT;
use crate::json::JsonWriter;
use crate::layout::{animation_layout, layout_text, write_layout_file};
use crate::observer::check_rollout;
use crate::scene::{
    Foot, Force, SceneConfig, SceneDraw, SceneStyle, fill_scene_update, surface_patches,
};
use crate::solids::surface_solids;
use crate::typed::{ChannelSchema, SceneBuilder, encode_into, quaternion, timestamp, vector};

/// Frames per second of plan time.
pub const ANIMATION_RATE_HZ: f64 = 50.0;
/// Topic of the animated scene (`foxglove.SceneUpdate`): base, CoM, ends,
/// forces and the time label at each frame.
pub const ANIMATION_SCENE_TOPIC: &str = "/animation/scene";
/// Topic of what does not move (`foxglove.SceneUpdate`, one message at the
/// first frame): the surfaces and the plan's whole CoM path. A viewer that
/// seeks replays the last message of each topic, so it is always shown.
pub const ANIMATION_PLAN_TOPIC: &str = "/animation/plan";
/// Topic of the base frame's pose (`foxglove.FrameTransform`, `world` → `base`).
pub const ANIMATION_TF_TOPIC: &str = "/tf";
/// Topic of the per-frame figures (`sbcd.AnimationState`).
pub const ANIMATION_STATE_TOPIC: &str = "/animation/state";
/// Child frame of the `/tf` transforms: the base, at the CoM.
pub const BASE_FRAME: &str = "base";

/// What an animation file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimationSummary {
    /// The file written.
    pub path: PathBuf,
    /// Frames written (each: one message per topic).
    pub frames: u64,
    /// Plan time covered (s).
    pub duration_s: f64,
}

/// Writes the final plan to an MCAP file in trajectory time: log time is
/// the plan's `t` (shifted to start at 0 if the plan starts before 0),
/// one frame every 20 ms plus one at the final knot.
///
/// Each frame shows the CoM by the model's closed form from the interval's
/// start knot (so the motion is the model's, not a spline), the base as a
/// box oriented by the model's rotation sub-steps, the
/// ends interpolated linearly between knots (the model's own constant end
/// velocity), a swing end lifted along the model's swing path
/// ([`sbcd_model::swing`]: a parabola over the whole swing, of the model's
/// `swing_height`), orientations by slerp, and the contact forces
/// `m λ_l² (p(t) − p_{l,k} − r_l)` of the stance ends.
///
/// Create it before solving ([`AnimationWriter::create`] checks the path),
/// then hand it the plan with [`AnimationWriter::write_plan`].
pub struct AnimationWriter {
    writer: Option<McapWriter>,
    path: PathBuf,
    scene: SceneConfig,
    plan_channel: u16,
    scene_channel: u16,
    tf_channel: u16,
    state_channel: u16,
}

/// Where a frame sits in the plan.
#[derive(Debug, Clone, Copy)]
struct FrameAt {
    t: f64,
    interval: usize,
    /// Fraction of the interval elapsed, in [0, 1].
    s: f64,
    com: Vector3<f64>,
    /// Base orientation: the model's rotation sub-steps, slerped between them.
    base: UnitQuaternion<f64>,
}

impl AnimationWriter {
    /// Creates the animation file with [`LogOptions::animation`] (zstd);
    /// fails like [`crate::McapObserver::create`] on a bad path or scene.
    pub fn create(
        path: impl AsRef<Path>,
        force: bool,
        scene: SceneConfig,
        info: &LogInfo,
    ) -> Result<Self, McapLogError> {
        Self::create_with_options(path, force, scene, info, LogOptions::animation())
    }

    /// [`AnimationWriter::create`] with file options.
    pub fn create_with_options(
        path: impl AsRef<Path>,
        force: bool,
        scene: SceneConfig,
        info: &LogInfo,
        options: LogOptions,
    ) -> Result<Self, McapLogError> {
        let path = path.as_ref().to_path_buf();
        scene.validate()?;
        let mut writer = open_writer(
            &path,
            force,
            &options,
            Some(mcap::WriteOptions::DEFAULT_CHUNK_SIZE),
        )?;
        let layout = layout_text(&animation_layout(&scene));
        write_info(&mut writer, &path, "plan animation", info, &layout)?;
        if options.layout_file {
            write_layout_file(&path, force, &layout)?;
        }
        let mut channel =
            |topic, schema: ChannelSchema| add_channel(&mut writer, &path, topic, &schema);
        let plan_channel = channel(ANIMATION_PLAN_TOPIC, ChannelSchema::typed::<SceneUpdate>())?;
        let scene_channel = channel(ANIMATION_SCENE_TOPIC, ChannelSchema::typed::<SceneUpdate>())?;
        let tf_channel = channel(ANIMATION_TF_TOPIC, ChannelSchema::typed::<FrameTransform>())?;
        let state_channel = channel(
            ANIMATION_STATE_TOPIC,
            ChannelSchema::json("sbcd.AnimationState", ANIMATION_STATE_SCHEMA),
        )?;
        Ok(Self {
            writer: Some(writer),
            path,
            scene,
            plan_channel,
            scene_channel,
            tf_channel,
            state_channel,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes every frame of `plan` and finishes the file.
    pub fn write_plan(mut self, plan: Rollout<'_>) -> Result<AnimationSummary, McapLogError> {
        let layout = Layout::new(self.scene.n_ends());
        check_rollout(self.scene.contacts.len(), &layout, &plan)?;
        let Some(mut writer) = self.writer.take() else {
            unreachable!("the writer is only taken here and in drop")
        };
        let frames = plan_frames(&self.scene, &plan);
        let scene = &self.scene;
        let path = &self.path;
        let n_ends = scene.n_ends();
        let swing_height = scene.model.params().swing_height;
        let t_first = frames.first().map_or(0.0, |f| f.t);
        let shift = if t_first < 0.0 { -t_first } else { 0.0 };

        let style = SceneStyle::new(scene);
        let mut draw = SceneDraw::default();
        let mut json = JsonWriter::default();
        let mut bytes = Vec::new();
        let mut update = SceneBuilder::default();
        let mut transform = FrameTransform {
            parent_frame_id: crate::WORLD_FRAME.into(),
            child_frame_id: BASE_FRAME.into(),
            ..FrameTransform::default()
        };
        let log_time_of = |t: f64| ((t + shift).max(0.0) * 1e9).round() as u64;

        draw.com_path.extend(frames.iter().map(|f| f.com));
        let solids = surface_solids(scene, &surface_patches(scene, plan.states));
        let start = log_time_of(t_first);
        let plan_scene = fill_scene_update(&mut update, scene, &style, Some(&solids), &draw, start);
        encode_into(plan_scene, &mut bytes);
        write_message(&mut writer, path, self.plan_channel, 0, start, &bytes)?;

        let mut label = String::new();
        for (j, frame) in frames.iter().enumerate() {
            let log_time = log_time_of(frame.t);
            let sequence = j as u32;
            let k = frame.interval;
            let x0 = StateView::new(plan.states[k].as_slice());
            let x1 = StateView::new(plan.states[(k + 1).min(plan.states.len() - 1)].as_slice());
            let u = plan.inputs.get(k).map(|u| InputView::new(u.as_slice()));

            draw.clear();
            draw.com_points.push(frame.com);
            let base = frame.base;
            draw.body = Some((frame.com, base));
            for l in 0..n_ends {
                let contact = scene.contact(k, l);
                let mut position = x0.end_position(l).lerp(&x1.end_position(l), frame.s);
                if let Some(swing) = swing_of(scene, k, l) {
                    position = swing.position(swing_height, &position, frame.s);
                }
                draw.feet.push(Foot {
                    end: l,
                    position,
                    orientation: slerp(&x0.end_orientation(l), &x1.end_orientation(l), frame.s),
                    contact,
                });
                draw.legs
                    .push((l, frame.com + base * scene.hips[l], position));
                draw.end_labels
                    .push((l, position + Vector3::new(0.0, 0.0, END_LABEL_HEIGHT)));
                if let (Some(_), Some(u)) = (contact, &u) {
                    let origin = x0.end_position(l);
                    let wrench = end_wrench(
                        scene.model.robot().mass,
                        &frame.com,
                        &origin,
                        u.stiffness(l),
                        &u.cmp_offset(l),
                        &u.moment(l),
                    );
                    draw.forces.push(Force {
                        end: l,
                        origin,
                        force: wrench.force,
                    });
                }
            }
            // Above the base box (0.2 m up), beside the viewer's own frame axes.
            draw.label_at = frame.com + Vector3::new(0.0, 0.0, 0.35);
            label.clear();
            // Writing into a String cannot fail.
            let _ = write!(label, "t = {:.2} s", frame.t);
            if !plan.inputs.is_empty() {
                let _ = write!(label, "\ninterval {} of {}", k + 1, plan.inputs.len());
            }
            draw.label.push_str(&label);

            let frame_scene = fill_scene_update(&mut update, scene, &style, None, &draw, log_time);
            encode_into(frame_scene, &mut bytes);
            write_message(
                &mut writer,
                path,
                self.scene_channel,
                sequence,
                log_time,
                &bytes,
            )?;

            transform.timestamp = Some(timestamp(log_time));
            transform.translation = Some(vector(&frame.com));
            transform.rotation = Some(quaternion(&base));
            encode_into(&transform, &mut bytes);
            write_message(
                &mut writer,
                path,
                self.tf_channel,
                sequence,
                log_time,
                &bytes,
            )?;

            json.clear();
            write_animation_state(&mut json, scene, frame, &draw);
            write_message(
                &mut writer,
                path,
                self.state_channel,
                sequence,
                log_time,
                &json.buf,
            )?;
        }
        finish_writer(writer, path)?;
        Ok(AnimationSummary {
            path: self.path.clone(),
            frames: frames.len() as u64,
            duration_s: frames.last().map_or(0.0, |f| f.t) - t_first,
        })
    }
}

impl std::fmt::Debug for AnimationWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AnimationWriter")
            .field("path", &self.path)
            .field("open", &self.writer.is_some())
            .finish_non_exhaustive()
    }
}

impl Drop for AnimationWriter {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            let _ = finish_writer(writer, &self.path);
        }
    }
}

/// The swing interval of end `l` in interval `k` of the plan (`None`: in
/// contact, or a swing the plan does not see start and end).
fn swing_of(scene: &SceneConfig, k: usize, l: usize) -> Option<SwingInterval> {
    if k >= scene.contacts.len() {
        return None;
    }
    scene.contacts.swing_interval(k, l)
}

fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, s: f64) -> UnitQuaternion<f64> {
    // Opposite orientations have no unique path: hold the start.
    a.try_slerp(b, s, 1e-9).unwrap_or(*a)
}

/// Frame times at [`ANIMATION_RATE_HZ`] from the first knot's time to the
/// last's (which gets a frame of its own), with the CoM by the model's
/// closed form ([`sbcd_model::Sbcd::centroidal_at`]) and the base
/// orientation by the model's rotation sub-steps.
fn plan_frames(scene: &SceneConfig, plan: &Rollout<'_>) -> Vec<FrameAt> {
    let n = plan.inputs.len();
    let first = StateView::new(plan.states[0].as_slice());
    let last = StateView::new(plan.states[n].as_slice());
    let (t0, t_end) = (first.time(), last.time());
    let mut frames = Vec::new();
    if n == 0 || !(t0.is_finite() && t_end.is_finite()) || t_end <= t0 {
        frames.push(FrameAt {
            t: if t0.is_finite() { t0 } else { 0.0 },
            interval: 0,
            s: 0.0,
            com: first.com(),
            base: first.base(),
        });
        return frames;
    }
    let model = &scene.model;
    let mut data = model.create_data();
    let mut next = vec![0.0; plan.states[0].len()];
    let period = 1.0 / ANIMATION_RATE_HZ;
    let mut k = 0;
    model.step(
        plan.states[0].as_slice(),
        plan.inputs[0].as_slice(),
        &mut data,
        &mut next,
    );
    let mut j = 0u64;
    loop {
        let t = t0 + j as f64 * period;
        // Stop short of the end by a small fraction of a frame: the last knot gets its own frame.
        if t >= t_end - 1e-3 * period {
            break;
        }
        while k + 1 < n && t >= StateView::new(plan.states[k + 1].as_slice()).time() {
            k += 1;
            model.step(
                plan.states[k].as_slice(),
                plan.inputs[k].as_slice(),
                &mut data,
                &mut next,
            );
        }
        let (x, u) = (plan.states[k].as_slice(), plan.inputs[k].as_slice());
        let tau = InputView::new(u).duration();
        let delta = (t - StateView::new(x).time()).max(0.0);
        let s = if tau > 0.0 {
            (delta / tau).clamp(0.0, 1.0)
        } else {
            1.0
        };
        frames.push(FrameAt {
            t,
            interval: k,
            s,
            com: model.centroidal_at(x, u, delta.min(tau.max(0.0))).com,
            base: substep_orientation(data.substep_orientations(), s),
        });
        j += 1;
    }
    frames.push(FrameAt {
        t: t_end,
        interval: n - 1,
        s: 1.0,
        com: last.com(),
        base: last.base(),
    });
    frames
}

/// The base orientation a fraction `s` into an interval whose sub-step
/// boundaries hold `boundaries` (`q'_0 … q'_{n_div}`, equally spaced in time).
fn substep_orientation(boundaries: &[UnitQuaternion<f64>], s: f64) -> UnitQuaternion<f64> {
    let steps = boundaries.len().saturating_sub(1);
    if steps == 0 {
        return boundaries.first().copied().unwrap_or_default();
    }
    let at = s * steps as f64;
    let i = (at.floor() as usize).min(steps - 1);
    slerp(&boundaries[i], &boundaries[i + 1], at - i as f64)
}

fn write_animation_state(
    w: &mut JsonWriter,
    scene: &SceneConfig,
    frame: &FrameAt,
    draw: &SceneDraw,
) {
    w.begin_object();
    w.field_num("time", frame.t);
    w.field_uint("interval", frame.interval as u64);
    w.field_num("com_x", frame.com.x);
    w.field_num("com_y", frame.com.y);
    w.field_num("com_z", frame.com.z);
    w.key("ends");
    w.begin_array();
    for (l, name) in scene.end_names.iter().enumerate() {
        let foot = draw.feet.iter().find(|f| f.end == l);
        let force = draw
            .forces
            .iter()
            .find(|f| f.end == l)
            .map_or(Vector3::zeros(), |f| f.force);
        let position = foot.map_or(Vector3::zeros(), |f| f.position);
        w.begin_object();
        w.field_str("name", name);
        w.field_num("position_x", position.x);
        w.field_num("position_y", position.y);
        w.field_num("position_z", position.z);
        w.key("contact");
        match foot.and_then(|f| f.contact) {
            Some(i) => w.uint(i as u64),
            None => w.int(-1),
        }
        w.field_num("force_x", force.x);
        w.field_num("force_y", force.y);
        w.field_num("force_z", force.z);
        w.field_num("force_norm", force.norm());
        w.end_object();
    }
    w.end_array();
    w.end_object();
}
