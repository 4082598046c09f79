//! The solver observer that records every iteration.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{DVector, Vector3};
use sbcd_model::layout::{Layout, StateView, input, point};
use sbcd_model::wrench::{Wrench, end_wrenches};
use sbcd_solver::{IterationInfo, Observer, ObserverAction, Rollout};

use crate::McapLogError;
use crate::file::{
    LogInfo, LogOptions, McapWriter, ROLLOUT_STATE_SCHEMA, SCENE_UPDATE_SCHEMA,
    SOLVER_ITERATION_SCHEMA, add_json_channel, finish_writer, mcap_error, open_writer, write_info,
    write_message,
};
use crate::json::JsonWriter;
use crate::scene::{Foot, Force, SceneConfig, SceneDraw, SceneFragments, write_scene_update};

/// Log-time spacing of iterations: iteration `i` is logged at `i × 100 ms`,
/// so one arrow-key step in a viewer is one iteration.
pub const ITERATION_PERIOD_NS: u64 = 100_000_000;

/// CoM path samples per interval in `/rollout/scene` (closed form from each knot).
pub const PATH_SAMPLES_PER_INTERVAL: usize = 6;

/// Topic of the per-iteration 3D scene (`foxglove.SceneUpdate`).
pub const ROLLOUT_SCENE_TOPIC: &str = "/rollout/scene";
/// Topic of the per-iteration solver figures (`sbcd.SolverIteration`).
pub const SOLVER_ITERATION_TOPIC: &str = "/solver/iteration";
/// Topic of the per-iteration flat rollout arrays (`sbcd.RolloutState`).
pub const ROLLOUT_STATE_TOPIC: &str = "/rollout/state";

/// A cheap shared flag asking a solve to stop (e.g. set by a Ctrl-C handler).
///
/// [`McapObserver`] checks it after writing each iteration and then returns
/// [`ObserverAction::Stop`]; without a log, [`StopFlag::action`] serves as
/// the whole observer: `|_: &IterationInfo, _: Rollout<'_>| flag.action()`.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag not yet raised.
    pub fn new() -> Self {
        Self::default()
    }
    /// Asks the solve to stop (safe from a signal-handler thread).
    pub fn request_stop(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// Whether a stop was requested.
    pub fn is_stop_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
    /// [`ObserverAction::Stop`] once a stop was requested, else `Continue`.
    pub fn action(&self) -> ObserverAction {
        if self.is_stop_requested() {
            ObserverAction::Stop
        } else {
            ObserverAction::Continue
        }
    }
}

/// What a finished log holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogSummary {
    /// The file written.
    pub path: PathBuf,
    /// Iterations recorded (including iteration 0, the initial guess).
    pub iterations: u64,
    /// Messages written over all topics.
    pub messages: u64,
}

/// An [`Observer`] writing one MCAP file per solve: per iteration, with the
/// same log time `i × 100 ms`, a `/rollout/scene` `foxglove.SceneUpdate`,
/// a `/solver/iteration` figures message and a `/rollout/state` arrays
/// message, all JSON. Each iteration is written and flushed as its own
/// chunk, so a killed solve leaves every complete iteration readable.
///
/// Log time counts the calls to `observe` (the `i`-th call is logged at
/// `i × 100 ms`), so it increases even if a caller restarts the solver's
/// iteration numbering; messages carry the solver's own `iteration`.
///
/// Writing never interrupts the solve: an I/O error is kept, later
/// iterations are not written, and [`McapObserver::finish`] returns it.
/// The file is finished (summary section written) by `finish`, or on drop.
pub struct McapObserver {
    writer: Option<McapWriter>,
    path: PathBuf,
    scene: SceneConfig,
    layout: Layout,
    scene_channel: u16,
    iteration_channel: u16,
    state_channel: u16,
    json: JsonWriter,
    fragments: SceneFragments,
    draw: SceneDraw,
    /// Per interval and end, the world-frame force at the interval's start.
    forces: Vec<Wrench>,
    written: u64,
    messages: u64,
    stop: StopFlag,
    error: Option<McapLogError>,
}

impl McapObserver {
    /// Creates the log file at `path` with default options. Fails before
    /// anything is solved if the path is a directory, its folder is missing
    /// or not writable, the file exists and `force` is false, or `scene` is
    /// invalid. Writes the metadata, the attachment and the schemas at once.
    pub fn create(
        path: impl AsRef<Path>,
        force: bool,
        scene: SceneConfig,
        info: &LogInfo,
    ) -> Result<Self, McapLogError> {
        Self::create_with_options(path, force, scene, info, LogOptions::default())
    }

    /// [`McapObserver::create`] with file options (compression).
    pub fn create_with_options(
        path: impl AsRef<Path>,
        force: bool,
        scene: SceneConfig,
        info: &LogInfo,
        options: LogOptions,
    ) -> Result<Self, McapLogError> {
        let path = path.as_ref().to_path_buf();
        scene.validate()?;
        // No automatic chunk splitting: a chunk is exactly one iteration.
        let mut writer = open_writer(&path, force, &options, None)?;
        write_info(&mut writer, &path, "solver iterations", info)?;
        // Header and info reach the OS now; the schema and channel records
        // then go into the first iteration's chunk (no message-less chunk).
        writer.flush().map_err(|e| mcap_error(&path, e))?;
        let scene_channel = add_json_channel(
            &mut writer,
            &path,
            ROLLOUT_SCENE_TOPIC,
            "foxglove.SceneUpdate",
            SCENE_UPDATE_SCHEMA,
        )?;
        let iteration_channel = add_json_channel(
            &mut writer,
            &path,
            SOLVER_ITERATION_TOPIC,
            "sbcd.SolverIteration",
            SOLVER_ITERATION_SCHEMA,
        )?;
        let state_channel = add_json_channel(
            &mut writer,
            &path,
            ROLLOUT_STATE_TOPIC,
            "sbcd.RolloutState",
            ROLLOUT_STATE_SCHEMA,
        )?;
        let layout = Layout::new(scene.n_ends());
        let fragments = SceneFragments::new(&scene);
        Ok(Self {
            writer: Some(writer),
            path,
            scene,
            layout,
            scene_channel,
            iteration_channel,
            state_channel,
            json: JsonWriter::default(),
            fragments,
            draw: SceneDraw::default(),
            forces: Vec::new(),
            written: 0,
            messages: 0,
            stop: StopFlag::new(),
            error: None,
        })
    }

    /// Uses `flag` as this observer's stop flag (builder style).
    pub fn with_stop_flag(mut self, flag: StopFlag) -> Self {
        self.stop = flag;
        self
    }

    /// A handle on this observer's stop flag (for a Ctrl-C handler).
    pub fn stop_flag(&self) -> StopFlag {
        self.stop.clone()
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Iterations written so far.
    pub fn iterations_written(&self) -> u64 {
        self.written
    }

    /// The first write error, if any (later iterations are then not written).
    pub fn error(&self) -> Option<&McapLogError> {
        self.error.as_ref()
    }

    /// Writes the summary section and closes the file. Returns the first
    /// error met while logging, if any.
    pub fn finish(mut self) -> Result<LogSummary, McapLogError> {
        let writer = self.writer.take();
        if let Some(e) = self.error.take() {
            drop(writer);
            return Err(e);
        }
        if let Some(writer) = writer {
            finish_writer(writer, &self.path)?;
        }
        Ok(LogSummary {
            path: self.path.clone(),
            iterations: self.written,
            messages: self.messages,
        })
    }

    fn write_iteration(
        &mut self,
        info: &IterationInfo,
        rollout: &Rollout<'_>,
    ) -> Result<(), McapLogError> {
        check_rollout(&self.scene, &self.layout, rollout)?;
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        let log_time = self.written * ITERATION_PERIOD_NS;
        let sequence = self.written as u32;
        let scene = &self.scene;
        let n_ends = scene.n_ends();

        fill_forces(&mut self.forces, scene, rollout);
        fill_iteration_draw(&mut self.draw, scene, rollout, &self.forces, info);
        self.json.clear();
        write_scene_update(&mut self.json, scene, &self.fragments, &self.draw, log_time);
        write_message(
            writer,
            &self.path,
            self.scene_channel,
            sequence,
            log_time,
            &self.json.buf,
        )?;

        self.json.clear();
        write_iteration_json(&mut self.json, info);
        write_message(
            writer,
            &self.path,
            self.iteration_channel,
            sequence,
            log_time,
            &self.json.buf,
        )?;

        self.json.clear();
        write_state_json(
            &mut self.json,
            scene,
            rollout,
            &self.forces,
            n_ends,
            info.iteration,
        );
        write_message(
            writer,
            &self.path,
            self.state_channel,
            sequence,
            log_time,
            &self.json.buf,
        )?;

        // Ends the chunk and hands it to the OS: this iteration survives a kill.
        writer.flush().map_err(|e| mcap_error(&self.path, e))?;
        self.written += 1;
        self.messages += 3;
        Ok(())
    }
}

impl std::fmt::Debug for McapObserver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapObserver")
            .field("path", &self.path)
            .field("open", &self.writer.is_some())
            .field("iterations_written", &self.written)
            .field("error", &self.error)
            .finish_non_exhaustive()
    }
}

impl Observer for McapObserver {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        if self.error.is_none()
            && let Err(e) = self.write_iteration(info, &rollout)
        {
            self.error = Some(e);
        }
        self.stop.action()
    }
}

impl Drop for McapObserver {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            // Errors were already recorded or cannot be reported from drop.
            let _ = finish_writer(writer, &self.path);
        }
    }
}

/// Checks the rollout's sizes against the scene: `N = contacts.len()`
/// inputs, `N + 1` states, point and input sizes of the scene's ends. Names
/// the field only on a mismatch, so a matching rollout allocates nothing.
pub(crate) fn check_rollout(
    scene: &SceneConfig,
    layout: &Layout,
    rollout: &Rollout<'_>,
) -> Result<(), McapLogError> {
    let mismatch = |field: String, expected: usize, found: usize| McapLogError::RolloutMismatch {
        field,
        expected,
        found,
    };
    let n = scene.contacts.len();
    if rollout.inputs.len() != n {
        return Err(mismatch(
            "inputs.len() (= contacts.len())".into(),
            n,
            rollout.inputs.len(),
        ));
    }
    if rollout.states.len() != n + 1 {
        return Err(mismatch("states.len()".into(), n + 1, rollout.states.len()));
    }
    if let Some((k, x)) = rollout
        .states
        .iter()
        .enumerate()
        .find(|(_, x)| x.len() != layout.nx())
    {
        return Err(mismatch(format!("states[{k}].len()"), layout.nx(), x.len()));
    }
    if let Some((k, u)) = rollout
        .inputs
        .iter()
        .enumerate()
        .find(|(_, u)| u.len() != layout.nu())
    {
        return Err(mismatch(format!("inputs[{k}].len()"), layout.nu(), u.len()));
    }
    Ok(())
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
        let x = StateView::new(x.as_slice());
        for l in 0..n_ends {
            if scene.contact(k, l).is_some() {
                draw.forces.push(Force {
                    end: l,
                    origin: x.end_position(l),
                    force: forces[k * n_ends + l].force,
                });
            }
        }
    }
    for (k, x) in rollout.states.iter().enumerate() {
        let x = StateView::new(x.as_slice());
        draw.com_points.push(x.com());
        for l in 0..n_ends {
            draw.feet.push(Foot {
                end: l,
                position: x.end_position(l),
                orientation: x.end_orientation(l),
                contact: scene.contact(k, l),
            });
        }
    }
    if let Some(last) = draw.com_points.last().copied() {
        draw.com_path.push(last);
    }
    draw.label_at =
        draw.com_points.first().copied().unwrap_or_default() + Vector3::new(0.0, 0.0, 0.35);
    // Writing into a String cannot fail.
    let _ = write!(
        draw.label,
        "iteration {}  cost {:.6e}",
        info.iteration, info.cost
    );
}

fn write_iteration_json(w: &mut JsonWriter, info: &IterationInfo) {
    let figures: [(&'static str, f64); 15] = [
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
    ];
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

fn count_non_finite(vectors: &[DVector<f64>]) -> u64 {
    vectors
        .iter()
        .map(|v| v.iter().filter(|x| !x.is_finite()).count() as u64)
        .sum()
}

fn write_state_json(
    w: &mut JsonWriter,
    scene: &SceneConfig,
    rollout: &Rollout<'_>,
    forces: &[Wrench],
    n_ends: usize,
    iteration: usize,
) {
    let states = rollout.states;
    let inputs = rollout.inputs;
    let layout = Layout::new(n_ends);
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
