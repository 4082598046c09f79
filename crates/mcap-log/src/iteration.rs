//! The messages of one logged iteration, and of the solve's outcome.

use std::fmt::Write as _;

use foxglove::messages::{FrameTransform, FrameTransforms, Log, SceneUpdate};
use nalgebra::{DVector, UnitQuaternion, Vector3};
use sbcd_model::layout::{Layout, StateView, input, point};
use sbcd_model::wrench::{Wrench, end_wrenches};
use sbcd_ocp::ContactSequence;
use sbcd_solver::{IterationInfo, Rollout, SolveReport, Status};

use crate::McapLogError;
use crate::file::{MessageOut, ROLLOUT_STATE_SCHEMA, SOLVER_ITERATION_SCHEMA};
use crate::json::JsonWriter;
use crate::layout::{status_anchor, status_font_size};
use crate::observer::{
    ITERATION_PERIOD_NS, PATH_SAMPLES_PER_INTERVAL, ROLLOUT_SCENE_TOPIC, ROLLOUT_STATE_TOPIC,
    ROLLOUT_TF_TOPIC, SOLVER_ITERATION_TOPIC, SOLVER_LOG_TOPIC, knot_frame,
};
use crate::scene::{
    Foot, Force, SceneConfig, SceneDraw, SceneStyle, fill_scene_update, surface_patches,
};
use crate::solids::{Solid, surface_solids};
use crate::typed::{ChannelSchema, SceneBuilder, encode_into, quaternion, timestamp, vector};

/// `foxglove.Log` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Level {
    Info = 2,
    Warning = 3,
    Error = 4,
}

/// Writes the iterations of one solve to an open MCAP file (one chunk per
/// iteration) or a live server; owns every buffer, so an iteration
/// allocates nothing of its own.
pub(crate) struct IterationWriter {
    writer: Option<Box<dyn MessageOut>>,
    scene: SceneConfig,
    layout: Layout,
    channels: Channels,
    json: JsonWriter,
    /// The encoded protobuf message being written.
    bytes: Vec<u8>,
    style: SceneStyle,
    scene_update: SceneBuilder,
    /// `/tf`: the knots' frames, their ids set once.
    knot_frames: FrameTransforms,
    log: Log,
    /// Drawn surfaces, fixed by the first iteration.
    solids: Option<Vec<Solid>>,
    draw: SceneDraw,
    /// Per interval and end, the world-frame wrench at the interval's start.
    forces: Vec<Wrench>,
    /// The text of the log message being written.
    note: String,
    /// The previous iteration's figures (for the log's notes).
    previous: Option<IterationInfo>,
    /// Log messages written (their sequence numbers).
    notes: u32,
    written: u64,
    messages: u64,
}

struct Channels {
    scene: u16,
    iteration: u16,
    state: u16,
    tf: u16,
    log: u16,
}

impl IterationWriter {
    /// Registers the iteration log's channels on `writer`.
    pub fn new(mut writer: Box<dyn MessageOut>, scene: SceneConfig) -> Result<Self, McapLogError> {
        let mut channel = |topic, schema: ChannelSchema| writer.add_channel(topic, &schema);
        let channels = Channels {
            scene: channel(ROLLOUT_SCENE_TOPIC, ChannelSchema::typed::<SceneUpdate>())?,
            iteration: channel(
                SOLVER_ITERATION_TOPIC,
                ChannelSchema::json("sbcd.SolverIteration", SOLVER_ITERATION_SCHEMA),
            )?,
            state: channel(
                ROLLOUT_STATE_TOPIC,
                ChannelSchema::json("sbcd.RolloutState", ROLLOUT_STATE_SCHEMA),
            )?,
            tf: channel(ROLLOUT_TF_TOPIC, ChannelSchema::typed::<FrameTransforms>())?,
            log: channel(SOLVER_LOG_TOPIC, ChannelSchema::typed::<Log>())?,
        };
        let layout = Layout::new(scene.n_ends());
        let style = SceneStyle::new(&scene);
        let knot_frames = knot_frame_chain(scene.contacts.len() + 1);
        let log = Log {
            name: "sbcd".into(),
            ..Log::default()
        };
        Ok(Self {
            writer: Some(writer),
            scene,
            layout,
            channels,
            json: JsonWriter::default(),
            bytes: Vec::new(),
            style,
            scene_update: SceneBuilder::default(),
            knot_frames,
            log,
            solids: None,
            draw: SceneDraw::default(),
            forces: Vec::new(),
            note: String::new(),
            previous: None,
            notes: 0,
            written: 0,
            messages: 0,
        })
    }

    /// Draws the next iterations with `contacts` (a replan's shifted
    /// window, of the same length): the feet, the forces and, from the next
    /// iteration's states, the surfaces.
    #[cfg_attr(not(feature = "live"), allow(dead_code))]
    pub fn set_contacts(&mut self, contacts: ContactSequence) {
        self.scene.contacts = contacts;
        self.style = SceneStyle::new(&self.scene);
        self.solids = None;
    }

    /// Iterations written.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Messages written.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the JSON message just written (`json`) or the protobuf message
    /// just encoded.
    fn message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        json: bool,
    ) -> Result<(), McapLogError> {
        let writer = self.writer.as_mut().expect("open until finished");
        let data = if json { &self.json.buf } else { &self.bytes };
        writer.write(channel, sequence, log_time, data)?;
        self.messages += 1;
        Ok(())
    }

    /// Writes `self.note` as a `/solver/log` message.
    fn write_log(&mut self, log_time: u64, level: Level) -> Result<(), McapLogError> {
        self.log.timestamp = Some(timestamp(log_time));
        self.log.level = level as i32;
        std::mem::swap(&mut self.log.message, &mut self.note);
        encode_into(&self.log, &mut self.bytes);
        std::mem::swap(&mut self.log.message, &mut self.note);
        self.message(self.channels.log, self.notes, log_time, false)?;
        self.notes += 1;
        Ok(())
    }

    /// Writes one iteration (its rollout's sizes already checked) at log
    /// time `written ×` [`crate::ITERATION_PERIOD_NS`] and flushes it as one chunk.
    pub fn write(
        &mut self,
        info: &IterationInfo,
        rollout: Rollout<'_>,
    ) -> Result<(), McapLogError> {
        self.write_at(info, rollout, self.written * ITERATION_PERIOD_NS)
    }

    /// [`IterationWriter::write`] at log time `log_time` (ns).
    pub fn write_at(
        &mut self,
        info: &IterationInfo,
        rollout: Rollout<'_>,
        log_time: u64,
    ) -> Result<(), McapLogError> {
        let sequence = self.written as u32;
        let scene = &self.scene;
        let solids = self
            .solids
            .get_or_insert_with(|| surface_solids(scene, &surface_patches(scene, rollout.states)));

        fill_forces(&mut self.forces, scene, &rollout);
        fill_iteration_draw(&mut self.draw, scene, &rollout, &self.forces, info);
        let update = fill_scene_update(
            &mut self.scene_update,
            scene,
            &self.style,
            Some(solids),
            &self.draw,
            log_time,
        );
        encode_into(update, &mut self.bytes);
        self.message(self.channels.scene, sequence, log_time, false)?;

        self.json.clear();
        write_iteration_json(&mut self.json, info);
        self.message(self.channels.iteration, sequence, log_time, true)?;

        self.json.clear();
        write_state_json(
            &mut self.json,
            &self.scene,
            &self.layout,
            &rollout,
            &self.forces,
            info.iteration,
        );
        self.message(self.channels.state, sequence, log_time, true)?;

        fill_knot_frames(&mut self.knot_frames, &rollout, log_time);
        encode_into(&self.knot_frames, &mut self.bytes);
        self.message(self.channels.tf, sequence, log_time, false)?;

        let previous = self.previous.replace(*info);
        for note in Note::ALL {
            self.note.clear();
            if let Some(level) = note.describe(previous.as_ref(), info, &mut self.note) {
                self.write_log(log_time, level)?;
            }
        }

        // Ends the chunk and hands it to the OS: this iteration survives a kill.
        let writer = self.writer.as_mut().expect("open until finished");
        writer.end_batch()?;
        self.written += 1;
        Ok(())
    }

    /// Logs why the solve stopped, at the last iteration's log time.
    pub fn write_outcome(&mut self, report: &SolveReport) -> Result<(), McapLogError> {
        let log_time = self.written.saturating_sub(1) * ITERATION_PERIOD_NS;
        self.note.clear();
        let level = describe_outcome(report, &mut self.note);
        self.write_log(log_time, level)?;
        let writer = self.writer.as_mut().expect("open until finished");
        writer.end_batch()
    }

    /// Writes the summary section and closes the file.
    pub fn finish(mut self) -> Result<(), McapLogError> {
        match self.writer.take() {
            Some(writer) => writer.finish(),
            None => Ok(()),
        }
    }
}

impl Drop for IterationWriter {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // Errors were already recorded or cannot be reported from drop.
            let _ = writer.finish();
        }
    }
}

/// What an iteration's figures can tell a reader of the log, beyond the plots.
#[derive(Debug, Clone, Copy)]
enum Note {
    Start,
    Barrier,
    Regularisation,
    Violation,
    NonFinite,
}

impl Note {
    const ALL: [Note; 5] = [
        Note::Start,
        Note::Barrier,
        Note::Regularisation,
        Note::Violation,
        Note::NonFinite,
    ];

    /// Writes the note into `text` and returns its level, if `info` (after
    /// `previous`) has something to say.
    fn describe(
        self,
        previous: Option<&IterationInfo>,
        info: &IterationInfo,
        text: &mut String,
    ) -> Option<Level> {
        let i = info.iteration;
        // Writing into a String cannot fail.
        match self {
            Note::Start if previous.is_none() => {
                let _ = write!(
                    text,
                    "iteration {i} (initial guess): cost {:.6e}, largest gap {:.3e}, smallest constraint value {:.3e}, barrier weight {:.3e}",
                    Sci(info.cost),
                    Sci(info.max_gap),
                    Sci(info.min_constraint),
                    Sci(info.barrier_weight)
                );
                Some(Level::Info)
            }
            Note::Barrier => {
                let before = previous?.barrier_weight;
                let changed = before.to_bits() != info.barrier_weight.to_bits();
                (changed && before.is_finite()).then(|| {
                    let _ = write!(
                        text,
                        "iteration {i}: barrier weight {:.3e} -> {:.3e} (the previous stage is solved)",
                        Sci(before),
                        Sci(info.barrier_weight)
                    );
                    Level::Info
                })
            }
            Note::Regularisation => (info.backward_passes > 1).then(|| {
                let _ = write!(
                    text,
                    "iteration {i}: Q_uu was not positive definite, {} backward passes; regularisation raised to {:.3e}",
                    info.backward_passes,
                    Sci(info.regularization)
                );
                Level::Warning
            }),
            Note::Violation => {
                let violated = |x: &IterationInfo| x.min_constraint < 0.0;
                let was = previous.is_some_and(violated);
                if violated(info) && !was {
                    let _ = write!(
                        text,
                        "iteration {i}: a limit is violated (smallest constraint value {:.3e})",
                        Sci(info.min_constraint)
                    );
                    Some(Level::Warning)
                } else if was && !violated(info) {
                    let _ = write!(
                        text,
                        "iteration {i}: every limit holds again (smallest constraint value {:.3e})",
                        Sci(info.min_constraint)
                    );
                    Some(Level::Info)
                } else {
                    None
                }
            }
            Note::NonFinite => {
                let figures = iteration_figures(info);
                // A problem without constraints reports +∞ as its smallest value.
                let bad = |(name, x): &(&str, f64)| {
                    let unconstrained = *name == "min_constraint" && *x > f64::MAX;
                    !x.is_finite() && !unconstrained
                };
                if !figures.iter().any(bad) {
                    return None;
                }
                let _ = write!(text, "iteration {i}: non-finite figures:");
                for (name, _) in figures.iter().filter(|f| bad(f)) {
                    let _ = write!(text, " {name}");
                }
                Some(Level::Warning)
            }
            Note::Start => None,
        }
    }
}

/// A figure in the log's and the scene's text: scientific notation with the
/// precision asked for, `none` for `+∞` (a problem without constraints has
/// no smallest constraint value), `non-finite` otherwise.
struct Sci(f64);

impl std::fmt::LowerExp for Sci {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            x if x.is_finite() => std::fmt::LowerExp::fmt(&x, f),
            x if x > 0.0 => f.write_str("none"),
            _ => f.write_str("non-finite"),
        }
    }
}

/// Why the solve stopped, with its final figures; the level says how
/// much it matters (a converged solve is information).
fn describe_outcome(report: &SolveReport, text: &mut String) -> Level {
    let (level, why) = match report.status {
        Status::Converged => (Level::Info, "the stopping test passed"),
        Status::IterationLimit => (Level::Warning, "the iteration limit was reached"),
        Status::Deadline => (Level::Warning, "the deadline passed"),
        Status::StoppedByObserver => (Level::Warning, "the solve was stopped (Ctrl-C or observer)"),
        Status::LineSearchFailed => (
            Level::Error,
            "no step length decreased the merit, even at the largest regularisation",
        ),
        Status::RegularizationLimit => (
            Level::Error,
            "Q_uu could not be factorised below the regularisation limit",
        ),
        Status::NonFinite { .. } => (Level::Error, "a value became non-finite"),
        Status::ConstraintsViolated => (
            Level::Error,
            "stationary at the final barrier weight, but a limit is violated",
        ),
        _ => (Level::Warning, "see the status"),
    };
    // Writing into a String cannot fail.
    let _ = write!(
        text,
        "{} after {} iterations: {why}. Cost {:.6e}, largest gap {:.3e}, smallest constraint value {:.3e}, barrier weight {:.3e}; {} backward passes, {} trial points, {:.1} ms",
        report.status,
        report.iterations,
        Sci(report.cost),
        Sci(report.max_gap),
        Sci(report.min_constraint),
        Sci(report.barrier_weight),
        report.backward_passes,
        report.trials,
        report.solve_time_s * 1e3
    );
    level
}

/// Wrenches `f_l = m λ_l² (p_k − p_{l,k} − r_l)`, `η_l = m λ_l² η̂_l` of every
/// interval and end at the interval's start, row-major (the model's
/// [`end_wrenches`]).
fn fill_forces(forces: &mut Vec<Wrench>, scene: &SceneConfig, rollout: &Rollout<'_>) {
    let n_ends = scene.n_ends();
    let zero = Wrench {
        force: Vector3::zeros(),
        moment: Vector3::zeros(),
    };
    forces.clear();
    forces.resize(rollout.inputs.len() * n_ends, zero);
    let mass = scene.model.robot().mass;
    for ((x, u), row) in rollout
        .states
        .iter()
        .zip(rollout.inputs)
        .zip(forces.chunks_mut(n_ends.max(1)))
    {
        end_wrenches(mass, x.as_slice(), u.as_slice(), row);
    }
}

/// Straight pieces of a lifted swing path per interval in the iteration log.
const SWING_PIECES_PER_INTERVAL: usize = 8;

/// The scene of one iterate: the CoM path by the model's closed form from
/// each knot, the CoM at the knots, every end's box where it changes (on
/// the ground at a knot that starts or ends one of its stance intervals),
/// the swing paths, the stance forces and the solver's status above the
/// middle of the path.
fn fill_iteration_draw(
    draw: &mut SceneDraw,
    scene: &SceneConfig,
    rollout: &Rollout<'_>,
    forces: &[Wrench],
    info: &IterationInfo,
) {
    draw.clear();
    let n_ends = scene.n_ends();
    for (k, (x, u)) in rollout.states.iter().zip(rollout.inputs).enumerate() {
        let tau = u[input::DURATION];
        for s in 0..PATH_SAMPLES_PER_INTERVAL {
            let delta = tau * s as f64 / PATH_SAMPLES_PER_INTERVAL as f64;
            let at = scene.model.centroidal_at(x.as_slice(), u.as_slice(), delta);
            draw.com_path.push(at.com);
        }
        let here = StateView::new(x.as_slice());
        let next = StateView::new(rollout.states[k + 1].as_slice());
        for l in 0..n_ends {
            if scene.contact(k, l).is_some() {
                draw.forces.push(Force {
                    end: l,
                    origin: here.end_position(l),
                    force: forces[k * n_ends + l].force,
                });
            } else {
                // The lifted swing path ([`sbcd_model::swing`]) in pieces; a
                // path outside a swing the contacts see is straight.
                let swing = scene.contacts.swing_interval(k, l);
                let height = scene.model.params().swing_height;
                let point = |i: usize| {
                    let r = i as f64 / SWING_PIECES_PER_INTERVAL as f64;
                    let straight = here.end_position(l).lerp(&next.end_position(l), r);
                    swing.map_or(straight, |w| w.position(height, &straight, r))
                };
                let pieces = if swing.is_some() {
                    SWING_PIECES_PER_INTERVAL
                } else {
                    1
                };
                for i in 0..pieces {
                    let (from, to) = (point(i), point(i + 1));
                    let to = if swing.is_some() {
                        to
                    } else {
                        next.end_position(l)
                    };
                    draw.swings.push((l, from, to));
                }
            }
        }
    }
    // Each knot's stance: the foot where it touches, and at the first and
    // the last knot the leg from its hip; an end is named at its first
    // foothold. In the air only the swing path.
    let last = rollout.states.len().saturating_sub(1);
    for (k, x) in rollout.states.iter().enumerate() {
        let x = StateView::new(x.as_slice());
        draw.com_points.push(x.com());
        for l in 0..n_ends {
            let contact = scene.touching(k, l);
            if contact.is_none() {
                continue;
            }
            let position = x.end_position(l);
            if !draw.feet.iter().any(|f| f.end == l) {
                draw.end_labels
                    .push((l, position + Vector3::new(0.0, 0.0, END_LABEL_HEIGHT)));
            }
            draw.push_foot(Foot {
                end: l,
                position,
                orientation: x.end_orientation(l),
                contact,
            });
            if k == 0 || k == last {
                draw.legs
                    .push((l, x.com() + x.base() * scene.hips[l], position));
            }
        }
    }
    if let Some(last) = draw.com_points.last().copied() {
        draw.com_path.push(last);
    }
    // Above this plan (its CoM knots and footholds), clear of it on
    // screen, in a size fixed by the task's extent.
    let [lo, hi] = scene.extent;
    let font = status_font_size(&lo, &hi);
    let points = draw
        .com_points
        .iter()
        .chain(draw.feet.iter().map(|f| &f.position));
    let finite = points.filter(|p| p.iter().all(|x| x.is_finite()));
    let empty = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    let (lo, hi) = finite.fold(empty, |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    if lo.x <= hi.x {
        draw.label_at = status_anchor(&lo, &hi, font);
        draw.label_font = Some(font);
    }
    write_status(&mut draw.label, info);
}

/// How far above its first foothold an end's name is written (m).
pub(crate) const END_LABEL_HEIGHT: f64 = 0.08;

/// The solver's status at an iteration, as the scene's text.
fn write_status(text: &mut String, info: &IterationInfo) {
    let i = info.iteration;
    // Writing into a String cannot fail.
    let _ = if i == 0 {
        write!(text, "iteration 0: initial guess")
    } else if info.step > 0.0 {
        write!(text, "iteration {i}: step {:.3}", info.step)
    } else {
        write!(
            text,
            "iteration {i}: no step (barrier stage or stopping test)"
        )
    };
    let _ = write!(
        text,
        "\ncost {:.6e} (barrier {:.2e})\nlargest gap {:.2e}\nsmallest constraint {:.2e}\nregularisation {:.1e}, barrier weight {:.1e}",
        Sci(info.cost),
        Sci(info.barrier_cost),
        Sci(info.max_gap),
        Sci(info.min_constraint),
        Sci(info.regularization),
        Sci(info.barrier_weight)
    );
}

/// The figures of an iteration that are numbers, by their message names.
fn iteration_figures(info: &IterationInfo) -> [(&'static str, f64); 15] {
    [
        ("cost", info.cost),
        ("problem_cost", info.problem_cost),
        ("barrier_cost", info.barrier_cost),
        ("merit", info.merit),
        ("expected_decrease", info.expected_decrease),
        ("actual_decrease", info.actual_decrease),
        ("step", info.step),
        ("regularization", info.regularization),
        ("max_gap", info.max_gap),
        ("min_constraint", info.min_constraint),
        ("barrier_weight", info.barrier_weight),
        ("feedforward_norm", info.feedforward_norm),
        ("linearize_s", info.times.linearize_s),
        ("backward_s", info.times.backward_s),
        ("forward_s", info.times.forward_s),
    ]
}

fn write_iteration_json(w: &mut JsonWriter, info: &IterationInfo) {
    let figures = iteration_figures(info);
    w.begin_object();
    w.field_uint("iteration", info.iteration as u64);
    w.field_uint("backward_passes", info.backward_passes as u64);
    w.field_uint("trials", info.trials as u64);
    for (name, value) in figures {
        if value.is_finite() {
            w.field_num(name, value);
        }
    }
    w.key("non_finite");
    w.begin_array();
    for (name, value) in figures {
        if !value.is_finite() {
            w.string(name);
        }
    }
    w.end_array();
    w.end_object();
}

/// The frame chain `world → knot_0 → … → knot_{n−1}` of `/tf`, its
/// transforms to be filled by [`fill_knot_frames`].
fn knot_frame_chain(n: usize) -> FrameTransforms {
    FrameTransforms {
        transforms: (0..n)
            .map(|k| FrameTransform {
                parent_frame_id: match k {
                    0 => crate::WORLD_FRAME.to_string(),
                    _ => knot_frame(k - 1),
                },
                child_frame_id: knot_frame(k),
                ..FrameTransform::default()
            })
            .collect(),
    }
}

/// `foxglove.FrameTransforms`: the base pose (CoM, base orientation) of
/// every knot as a chain `world → knot_0 → knot_1 → …`, each knot relative
/// to the one before (what the interval did to the base), so that a
/// viewer's frame links run along the path rather than fanning out from
/// the origin.
fn fill_knot_frames(frames: &mut FrameTransforms, rollout: &Rollout<'_>, stamp_ns: u64) {
    let mut parent: Option<(Vector3<f64>, UnitQuaternion<f64>)> = None;
    for (x, transform) in rollout.states.iter().zip(&mut frames.transforms) {
        let x = StateView::new(x.as_slice());
        let (p, q) = (x.com(), x.base());
        let (translation, rotation) = match parent {
            None => (p, q),
            Some((p0, q0)) => (q0.inverse_transform_vector(&(p - p0)), q0.inverse() * q),
        };
        transform.timestamp = Some(timestamp(stamp_ns));
        transform.translation = Some(vector(&translation));
        transform.rotation = Some(quaternion(&rotation));
        parent = Some((p, q));
    }
}

fn count_non_finite(vectors: &[DVector<f64>]) -> u64 {
    vectors
        .iter()
        .map(|v| v.iter().filter(|x| !x.is_finite()).count() as u64)
        .sum()
}

fn write_state_json(
    w: &mut JsonWriter,
    scene: &SceneConfig,
    layout: &Layout,
    rollout: &Rollout<'_>,
    forces: &[Wrench],
    iteration: usize,
) {
    let (states, inputs) = (rollout.states, rollout.inputs);
    let n_ends = scene.n_ends();
    let at = |offset: usize| states.iter().map(move |x| x[offset]);
    let input_at = |offset: usize| inputs.iter().map(move |u| u[offset]);
    w.begin_object();
    w.field_uint("iteration", iteration as u64);
    w.field_uint("knots", states.len() as u64);
    w.field_uint(
        "non_finite_values",
        count_non_finite(states) + count_non_finite(inputs),
    );
    w.field_nums32("time", at(point::TIME));
    w.field_nums32("com_x", at(point::COM));
    w.field_nums32("com_y", at(point::COM + 1));
    w.field_nums32("com_z", at(point::COM + 2));
    w.field_nums32("com_velocity_x", at(point::COM_VELOCITY));
    w.field_nums32("com_velocity_y", at(point::COM_VELOCITY + 1));
    w.field_nums32("com_velocity_z", at(point::COM_VELOCITY + 2));
    w.field_nums32("angular_momentum_x", at(point::ANGULAR_MOMENTUM));
    w.field_nums32("angular_momentum_y", at(point::ANGULAR_MOMENTUM + 1));
    w.field_nums32("angular_momentum_z", at(point::ANGULAR_MOMENTUM + 2));
    w.field_nums32(
        "interval_start_time",
        states.iter().take(inputs.len()).map(|x| x[point::TIME]),
    );
    w.field_nums32("duration", input_at(input::DURATION));
    for (axis, key) in ["total_force_x", "total_force_y", "total_force_z"]
        .into_iter()
        .enumerate()
    {
        w.field_nums32(
            key,
            forces
                .chunks(n_ends.max(1))
                .map(|row| row.iter().map(|w| w.force[axis]).sum()),
        );
    }
    w.key("ends");
    w.begin_array();
    for (l, name) in scene.end_names.iter().enumerate() {
        let p = layout.point_end(l) + point::END_POSITION;
        let e = layout.input_end(l);
        let end_forces = || forces.iter().skip(l).step_by(n_ends.max(1));
        w.begin_object();
        w.field_str("name", name);
        w.field_nums32("position_x", at(p));
        w.field_nums32("position_y", at(p + 1));
        w.field_nums32("position_z", at(p + 2));
        w.key("contact");
        w.begin_array();
        for k in 0..inputs.len() {
            match scene.contact(k, l) {
                Some(i) => w.uint(i as u64),
                None => w.int(-1),
            }
        }
        w.end_array();
        w.field_nums32("force_x", end_forces().map(|w| w.force.x));
        w.field_nums32("force_y", end_forces().map(|w| w.force.y));
        w.field_nums32("force_z", end_forces().map(|w| w.force.z));
        w.field_nums32("force_norm", end_forces().map(|w| w.force.norm()));
        w.field_nums32("moment_x", end_forces().map(|w| w.moment.x));
        w.field_nums32("moment_y", end_forces().map(|w| w.moment.y));
        w.field_nums32("moment_z", end_forces().map(|w| w.moment.z));
        w.field_nums32("stiffness", input_at(e + input::STIFFNESS));
        w.field_nums32("cmp_offset_x", input_at(e + input::CMP_OFFSET));
        w.field_nums32("cmp_offset_y", input_at(e + input::CMP_OFFSET + 1));
        w.field_nums32("cmp_offset_z", input_at(e + input::CMP_OFFSET + 2));
        w.end_object();
    }
    w.end_array();
    w.end_object();
}
