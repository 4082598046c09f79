//! The solver observer that records every iteration.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use nalgebra::DVector;
use sbcd_model::layout::Layout;
use sbcd_solver::{IterationInfo, Observer, ObserverAction, Rollout, SolveReport};

use crate::McapLogError;
use crate::file::{LogInfo, LogOptions, McapOut, mcap_error, open_writer, write_info};
use crate::iteration::IterationWriter;
use crate::layout::{iteration_layout, layout_text, write_layout_file};
use crate::scene::SceneConfig;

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
/// Topic of the per-iteration knot frames (`foxglove.FrameTransforms`: the
/// chain `world` → [`knot_frame`]`(0)` → `knot_frame(1)` → …).
pub const ROLLOUT_TF_TOPIC: &str = "/tf";
/// Topic of the solver's notes and outcome (`foxglove.Log`).
pub const SOLVER_LOG_TOPIC: &str = "/solver/log";

/// The frame of knot `k` in the iteration log's `/tf`: the base at the
/// knot's CoM position and base orientation.
pub fn knot_frame(k: usize) -> String {
    format!("knot_{k}")
}

/// Iterates handed to the writer thread and not yet written, at most: a
/// short solve never waits for a writer that is slow or gets no core, and
/// the copies stay within [`QUEUE_BYTES`] (but at least two).
const QUEUED_ITERATIONS: usize = 32;
/// Memory the queued copies may take (bytes).
const QUEUE_BYTES: usize = 8 << 20;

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
/// same log time `i ×` [`ITERATION_PERIOD_NS`], a `/rollout/scene` `foxglove.SceneUpdate`,
/// a `/solver/iteration` figures message, a `/rollout/state` arrays
/// message, the knot frames on `/tf`, and notes on `/solver/log`, all JSON.
/// Each iteration is written and flushed as its own chunk, so a killed
/// solve leaves every iteration written so far readable.
///
/// By default ([`LogOptions::writer_thread`]) the file is written on a
/// thread of its own: `observe` only copies the iterate into one of up to
/// 32 buffers made at creation (no allocation) and returns; it waits only
/// when the writer is that far behind.
///
/// Log time counts the calls to `observe` (the `i`-th call is logged at
/// `i ×` [`ITERATION_PERIOD_NS`]), so it increases even if a caller restarts the solver's
/// iteration numbering; messages carry the solver's own `iteration`.
///
/// Writing never interrupts the solve: an error is kept, later iterations
/// are not written, and [`McapObserver::finish`] returns it. The file is
/// finished (summary section written) by `finish` or
/// [`McapObserver::finish_with_report`], or on drop.
pub struct McapObserver {
    path: PathBuf,
    layout: Layout,
    /// Intervals of the scene (`N`).
    intervals: usize,
    sink: Sink,
    observed: u64,
    stop: StopFlag,
    error: Option<McapLogError>,
}

/// Where iterations go.
enum Sink {
    /// Written by `observe` itself.
    Inline(Box<IterationWriter>),
    /// Handed to the writer thread.
    Thread(Worker),
    /// Closed (finished, or the writer thread is gone).
    Closed,
}

/// A copy of one iterate for the writer thread.
struct Snapshot {
    info: IterationInfo,
    states: Vec<DVector<f64>>,
    inputs: Vec<DVector<f64>>,
}

enum Job {
    Iteration(Box<Snapshot>),
    Outcome(Box<SolveReport>),
}

/// The writer thread and its two queues: jobs to it, emptied snapshots back.
struct Worker {
    jobs: SyncSender<Job>,
    free: Receiver<Box<Snapshot>>,
    thread: JoinHandle<Result<(u64, u64), McapLogError>>,
}

impl Worker {
    fn spawn(
        writer: IterationWriter,
        layout: Layout,
        intervals: usize,
    ) -> Result<Self, std::io::Error> {
        let copy_bytes = 8 * ((intervals + 1) * layout.nx() + intervals * layout.nu());
        let queued = (QUEUE_BYTES / copy_bytes.max(1)).clamp(2, QUEUED_ITERATIONS);
        let (jobs, queue) = sync_channel::<Job>(queued + 1);
        let (give_back, free) = sync_channel(queued);
        for _ in 0..queued {
            let snapshot = Snapshot {
                info: IterationInfo::default(),
                states: vec![DVector::zeros(layout.nx()); intervals + 1],
                inputs: vec![DVector::zeros(layout.nu()); intervals],
            };
            // The queue has room for every snapshot.
            let _ = give_back.send(Box::new(snapshot));
        }
        let thread = std::thread::Builder::new()
            .name("sbcd-mcap-writer".into())
            .spawn(move || run_writer(writer, queue, give_back))?;
        Ok(Self { jobs, free, thread })
    }
}

/// The writer thread: writes every job in order; after an error it only
/// hands the snapshots back, so the solve never waits on a dead writer.
fn run_writer(
    mut writer: IterationWriter,
    queue: Receiver<Job>,
    give_back: SyncSender<Box<Snapshot>>,
) -> Result<(u64, u64), McapLogError> {
    let mut error = None;
    for job in queue {
        match job {
            Job::Iteration(snapshot) => {
                if error.is_none() {
                    let rollout = Rollout {
                        states: &snapshot.states,
                        inputs: &snapshot.inputs,
                    };
                    error = writer.write(&snapshot.info, rollout).err();
                }
                let _ = give_back.send(snapshot);
            }
            Job::Outcome(report) => {
                if error.is_none() {
                    error = writer.write_outcome(&report).err();
                }
            }
        }
    }
    let totals = (writer.written(), writer.messages());
    match error {
        Some(e) => Err(e),
        None => writer.finish().map(|()| totals),
    }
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

    /// [`McapObserver::create`] with file options (compression, writer thread).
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
        let layout = layout_text(&iteration_layout(&scene));
        write_info(&mut writer, &path, "solver iterations", info, &layout)?;
        if options.layout_file {
            write_layout_file(&path, force, &layout)?;
        }
        // Header and info reach the OS now; the schema and channel records
        // then go into the first iteration's chunk (no message-less chunk).
        writer.flush().map_err(|e| mcap_error(&path, e))?;
        let layout = Layout::new(scene.n_ends());
        let intervals = scene.contacts.len();
        let out = McapOut {
            writer,
            path: path.clone(),
        };
        let writer = IterationWriter::new(Box::new(out), scene)?;
        let sink = if options.writer_thread {
            Sink::Thread(Worker::spawn(writer, layout, intervals).map_err(|source| {
                McapLogError::Io {
                    path: path.clone(),
                    source,
                }
            })?)
        } else {
            Sink::Inline(Box::new(writer))
        };
        Ok(Self {
            path,
            layout,
            intervals,
            sink,
            observed: 0,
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

    /// Iterations accepted so far (written, or queued for the writer thread).
    pub fn iterations_written(&self) -> u64 {
        self.observed
    }

    /// The first error seen by `observe` (a rollout that does not match the
    /// scene, or, inline, a write error); the writer thread's own errors
    /// come from [`McapObserver::finish`].
    pub fn error(&self) -> Option<&McapLogError> {
        self.error.as_ref()
    }

    /// Writes the summary section and closes the file. Returns the first
    /// error met while logging, if any.
    pub fn finish(self) -> Result<LogSummary, McapLogError> {
        self.close(None)
    }

    /// Logs on `/solver/log` why the solve stopped (status and final
    /// figures of `report`), then finishes the file like [`McapObserver::finish`].
    pub fn finish_with_report(self, report: &SolveReport) -> Result<LogSummary, McapLogError> {
        self.close(Some(report))
    }

    fn close(mut self, report: Option<&SolveReport>) -> Result<LogSummary, McapLogError> {
        let sink = std::mem::replace(&mut self.sink, Sink::Closed);
        let written = match sink {
            Sink::Inline(mut writer) => {
                if let (None, Some(report)) = (&self.error, report) {
                    self.error = writer.write_outcome(report).err();
                }
                let totals = (writer.written(), writer.messages());
                match self.error.take() {
                    Some(e) => Err(e),
                    None => writer.finish().map(|()| totals),
                }
            }
            Sink::Thread(worker) => {
                if let Some(report) = report {
                    let _ = worker.jobs.send(Job::Outcome(Box::new(*report)));
                }
                drop(worker.jobs);
                let result = worker.thread.join().unwrap_or_else(|_| {
                    Err(McapLogError::WriterThread {
                        path: self.path.clone(),
                    })
                });
                match self.error.take() {
                    Some(e) => Err(e),
                    None => result,
                }
            }
            Sink::Closed => match self.error.take() {
                Some(e) => Err(e),
                None => Ok((self.observed, 0)),
            },
        };
        let (iterations, messages) = written?;
        Ok(LogSummary {
            path: self.path.clone(),
            iterations,
            messages,
        })
    }

    fn write_iteration(
        &mut self,
        info: &IterationInfo,
        rollout: &Rollout<'_>,
    ) -> Result<(), McapLogError> {
        check_rollout(self.intervals, &self.layout, rollout)?;
        match &mut self.sink {
            Sink::Inline(writer) => writer.write(info, *rollout)?,
            Sink::Thread(worker) => {
                let Ok(mut snapshot) = worker.free.recv() else {
                    return Err(McapLogError::WriterThread {
                        path: self.path.clone(),
                    });
                };
                snapshot.info = *info;
                for (to, from) in snapshot.states.iter_mut().zip(rollout.states) {
                    to.copy_from(from);
                }
                for (to, from) in snapshot.inputs.iter_mut().zip(rollout.inputs) {
                    to.copy_from(from);
                }
                if worker.jobs.send(Job::Iteration(snapshot)).is_err() {
                    return Err(McapLogError::WriterThread {
                        path: self.path.clone(),
                    });
                }
            }
            Sink::Closed => return Ok(()),
        }
        self.observed += 1;
        Ok(())
    }
}

impl std::fmt::Debug for McapObserver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapObserver")
            .field("path", &self.path)
            .field("open", &!matches!(self.sink, Sink::Closed))
            .field("iterations_written", &self.observed)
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
        // Errors were already recorded or cannot be reported from drop; an
        // inline writer finishes its file when dropped.
        if let Sink::Thread(worker) = std::mem::replace(&mut self.sink, Sink::Closed) {
            drop(worker.jobs);
            let _ = worker.thread.join();
        }
    }
}

/// Checks the rollout's sizes against the scene: `N = intervals`
/// inputs, `N + 1` states, point and input sizes of the scene's ends. Names
/// the field only on a mismatch, so a matching rollout allocates nothing.
pub(crate) fn check_rollout(
    intervals: usize,
    layout: &Layout,
    rollout: &Rollout<'_>,
) -> Result<(), McapLogError> {
    let mismatch = |field: String, expected: usize, found: usize| McapLogError::RolloutMismatch {
        field,
        expected,
        found,
    };
    let n = intervals;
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
