//! The closed loop: a [`Planner`] driving a simulated robot ([`Plant`]), the
//! way a controller runs it.
//!
//! Each [`ClosedLoop::tick`] is one control period:
//!
//! 1. **The step.** Its length is `1/rate` ([`Schedule::Rate`]), or the
//!    plan's `τ_0` ([`Schedule::OncePerInterval`]). The plant follows the
//!    plan's inputs open loop for that long, across the end of an interval
//!    into the next one's input if the step reaches it (as a controller
//!    follows its last plan until the next arrives).
//! 2. **A push** (a sudden CoM velocity change at a given trajectory time)
//!    happens inside the step that contains it, and the planner sees it at
//!    the next tick, from the measured state, as a controller would. Once
//!    per interval, a push instead ends its step at once and the replan
//!    after it is event-triggered ([`Planner::replan_after_event`]): without
//!    it the plant would run open loop for the rest of a second-long phase.
//! 3. **The replan** from the simulated state after the step's length
//!    ([`Planner::replan`]), with the planner's iteration cap, deadline and
//!    real-time-iteration mode.
//!
//! A CoM height further than [`LoopSettings::fall_margin`] from the
//! reference height during a step, or a base tilted further than
//! [`LoopSettings::fall_tilt`] from the vertical, is a fall: the loop stops
//! there. The loop
//! allocates nothing per tick after the first replan, unless it records
//! the executed motion ([`LoopSettings::record`], for an animation).

use nalgebra::{DVector, Vector3};
use sbcd_model::layout::{StateView, input, point, tangent};
use sbcd_ocp::ContactSequence;
use sbcd_solver::{NoObserver, Observer, Problem};

use crate::plant::{Plant, PlantSegment, Push};
use crate::{Planner, PlannerError, ReplanReport};

/// The highest replan rate accepted (Hz).
pub const MAX_RATE_HZ: f64 = 1e4;

/// The default [`LoopSettings::fall_margin`] (m).
pub const DEFAULT_FALL_MARGIN: f64 = 0.1;

/// The default [`LoopSettings::fall_tilt`] (rad): 60°. A plan can keep the
/// CoM in its band while it rolls the base over inside an interval.
pub const DEFAULT_FALL_TILT: f64 = std::f64::consts::FRAC_PI_3;

/// When the loop replans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// At the end of every interval of the plan (its optimised `τ_0`).
    OncePerInterval,
    /// At a fixed rate (Hz, finite, > 0 and ≤ [`MAX_RATE_HZ`]), inside the phases.
    Rate(f64),
}

/// A sudden change of the CoM velocity at a trajectory time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledPush {
    /// Trajectory time of the push (s, finite, ≥ 0).
    pub at_s: f64,
    /// Velocity change added to the CoM velocity (m/s, finite).
    pub velocity_change: Vector3<f64>,
}

/// The largest push accepted (m/s): far beyond any recoverable one, so
/// that a typo gives an error instead of a non-finite simulation.
pub const MAX_PUSH_SPEED: f64 = 100.0;

/// Tunables of a [`ClosedLoop`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// When to replan.
    pub schedule: Schedule,
    /// An optional push.
    pub push: Option<ScheduledPush>,
    /// A CoM height further than this from the reference height is a fall (m, > 0).
    pub fall_margin: f64,
    /// A base whose z axis tilts further than this from the vertical is a
    /// fall (rad, in (0, π]).
    pub fall_tilt: f64,
    /// Keep the executed motion (states, inputs, contacts of every piece
    /// the plant ran), for an animation; allocates as it grows.
    pub record: bool,
}

impl Default for LoopSettings {
    /// Once per interval, no push, [`DEFAULT_FALL_MARGIN`],
    /// [`DEFAULT_FALL_TILT`], nothing recorded.
    fn default() -> Self {
        Self {
            schedule: Schedule::OncePerInterval,
            push: None,
            fall_margin: DEFAULT_FALL_MARGIN,
            fall_tilt: DEFAULT_FALL_TILT,
            record: false,
        }
    }
}

impl LoopSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        if let Schedule::Rate(hz) = self.schedule
            && !(hz.is_finite() && hz > 0.0 && hz <= MAX_RATE_HZ)
        {
            return Err(PlannerError::invalid(
                "rate_hz",
                hz,
                "must be finite, > 0 and ≤ 10000 (10 kHz)",
            ));
        }
        if let Some(p) = self.push {
            if !(p.at_s.is_finite() && p.at_s >= 0.0) {
                return Err(PlannerError::invalid(
                    "push.at_s",
                    p.at_s,
                    "must be finite and ≥ 0",
                ));
            }
            for v in p.velocity_change.iter() {
                if !(v.is_finite() && v.abs() <= MAX_PUSH_SPEED) {
                    return Err(PlannerError::invalid(
                        "push.velocity_change",
                        *v,
                        "must be finite and at most 100 m/s in size",
                    ));
                }
            }
        }
        if !(self.fall_margin.is_finite() && self.fall_margin > 0.0) {
            return Err(PlannerError::invalid(
                "fall_margin",
                self.fall_margin,
                "must be finite and > 0",
            ));
        }
        if !(self.fall_tilt > 0.0 && self.fall_tilt <= std::f64::consts::PI) {
            return Err(PlannerError::invalid(
                "fall_tilt",
                self.fall_tilt,
                "must be in (0, π] rad",
            ));
        }
        Ok(())
    }
}

/// The largest [`RunLength::Replans`].
pub const MAX_REPLANS: usize = 10_000_000;
/// The largest [`RunLength::Duration`] (s).
pub const MAX_RUN_DURATION_S: f64 = 1e5;

/// How long [`ClosedLoop::run`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunLength {
    /// This many replans (1 … [`MAX_REPLANS`]).
    Replans(usize),
    /// This much trajectory time (s, finite, > 0, ≤ [`MAX_RUN_DURATION_S`]).
    Duration(f64),
}

impl RunLength {
    /// Checks the bound, and that a run at `schedule`'s rate lasts at least
    /// one tick (a shorter one would never replan).
    pub fn validate(&self, schedule: Schedule) -> Result<(), PlannerError> {
        match *self {
            RunLength::Replans(n) if n == 0 || n > MAX_REPLANS => Err(PlannerError::invalid(
                "replans",
                n as f64,
                "must be between 1 and 10000000",
            )),
            RunLength::Duration(s) if !(s.is_finite() && s > 0.0 && s <= MAX_RUN_DURATION_S) => {
                Err(PlannerError::invalid(
                    "duration",
                    s,
                    "must be finite, > 0 and at most 100000 s",
                ))
            }
            RunLength::Duration(s) if matches!(schedule, Schedule::Rate(hz) if s < 1.0 / hz - 1e-9) => {
                Err(PlannerError::invalid(
                    "duration",
                    s,
                    "must last at least one tick of the rate (1/rate s): a shorter run never replans",
                ))
            }
            _ => Ok(()),
        }
    }

    /// The reference's trajectory time at the end of a run from the start
    /// of `reference`'s global interval `first` (at time `t0`), if its
    /// durations were kept: where a push can still happen.
    pub fn reference_end(
        &self,
        reference: &sbcd_reference::UnboundedReference,
        first: usize,
        t0: f64,
        schedule: Schedule,
    ) -> f64 {
        match (*self, schedule) {
            (RunLength::Duration(s), _) => t0 + s,
            (RunLength::Replans(n), Schedule::Rate(hz)) => t0 + n as f64 / hz,
            (RunLength::Replans(n), Schedule::OncePerInterval) => {
                let n_ends = sbcd_ocp::WindowSource::n_ends(reference);
                let mut u = vec![0.0; sbcd_model::layout::Layout::new(n_ends).nu()];
                t0 + (first..first + n)
                    .map(|k| {
                        sbcd_ocp::WindowSource::write_input(reference, k, &mut u);
                        u[input::DURATION]
                    })
                    .sum::<f64>()
            }
        }
    }
}

/// How far the plant's state after a step is from the planner's model over
/// the same pieces from the same state (tangent norms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionError {
    /// Base orientation, `‖Log(q_plant q_model⁻¹)‖` (rad).
    pub base_rad: f64,
    /// CoM position (m).
    pub com_m: f64,
    /// CoM velocity (m/s).
    pub com_velocity: f64,
    /// Angular momentum (kg m²/s).
    pub angular_momentum: f64,
}

impl PredictionError {
    fn of(tangent_error: &DVector<f64>) -> Self {
        let norm = |at: usize| tangent_error.fixed_rows::<3>(at).norm();
        Self {
            base_rad: norm(tangent::BASE),
            com_m: norm(tangent::COM),
            com_velocity: norm(tangent::COM_VELOCITY),
            angular_momentum: norm(tangent::ANGULAR_MOMENTUM),
        }
    }

    /// The larger of each part.
    pub fn max(self, other: Self) -> Self {
        Self {
            base_rad: self.base_rad.max(other.base_rad),
            com_m: self.com_m.max(other.com_m),
            com_velocity: self.com_velocity.max(other.com_velocity),
            angular_momentum: self.angular_momentum.max(other.angular_momentum),
        }
    }
}

/// One tick: the step the plant ran and the replan after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// The replan after the step.
    pub replan: ReplanReport,
    /// Trajectory time after the step (s).
    pub time_s: f64,
    /// The step's length (s).
    pub step_s: f64,
    /// CoM position after the step.
    pub com: Vector3<f64>,
    /// Whether the push happened during this step.
    pub pushed: bool,
    /// Model against plant over the step (steps without a push).
    pub prediction: Option<PredictionError>,
    /// The CoM height range over the step.
    pub segment: PlantSegment,
    /// Phases finished since the loop began (the planner's dropped intervals).
    pub phases_finished: usize,
}

/// Why a tick did not replan: the run is over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// The CoM height left the band during the step that began at `at_s`.
    Fell {
        /// Trajectory time at the step's start (s).
        at_s: f64,
    },
    /// The plan's first duration is not positive and finite (a plan far
    /// outside its limits after a fall).
    InvalidDuration {
        /// The duration (s).
        tau: f64,
    },
    /// The step outlasted the whole plan: at a rate this low the window
    /// ends before the next tick.
    PlanRanOut {
        /// The step's length (s).
        step_s: f64,
        /// The plan's total duration, all the plant could run (s).
        planned_s: f64,
    },
    /// The simulated state is not finite (the plant diverged).
    NonFiniteState {
        /// Entry of the flat state.
        entry: usize,
        /// Its value.
        value: f64,
    },
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stop::Fell { at_s } => write!(
                f,
                "the CoM height left its band or the base tilted past the fall tilt during the step from {at_s:.3} s: fell"
            ),
            Stop::InvalidDuration { tau } => {
                write!(f, "the plan's first duration is {tau} s, not positive")
            }
            Stop::PlanRanOut { step_s, planned_s } => write!(
                f,
                "the step of {step_s} s outlasts the whole plan ({planned_s:.3} s): replan at a higher rate"
            ),
            Stop::NonFiniteState { entry, value } => {
                write!(
                    f,
                    "the simulated state is not finite (entry {entry} = {value})"
                )
            }
        }
    }
}

/// The executed motion, piece by piece (with [`LoopSettings::record`]).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The state at the start of every piece, then the last state.
    pub states: Vec<DVector<f64>>,
    /// The input of every piece, its duration the time it ran.
    pub inputs: Vec<DVector<f64>>,
    /// The contact row of every piece.
    pub contacts: Vec<Vec<Option<usize>>>,
}

/// A planner and a plant in a loop; see the [module documentation](self).
pub struct ClosedLoop {
    planner: Planner,
    plant: Plant,
    settings: LoopSettings,
    nominal_height: f64,
    x: DVector<f64>,
    next: DVector<f64>,
    applied: DVector<f64>,
    predicted: DVector<f64>,
    /// The state at the step's start, restored if the plan runs out.
    step_start: DVector<f64>,
    tangent_error: DVector<f64>,
    pending_push: Option<ScheduledPush>,
    phases_finished: usize,
    recording: Recording,
}

impl ClosedLoop {
    /// A loop from the planner's initial state. The planner must have been
    /// solved cold ([`Planner::solve_cold`]) or it starts from its reference.
    pub fn new(
        planner: Planner,
        plant: Plant,
        settings: LoopSettings,
    ) -> Result<Self, PlannerError> {
        settings.validate()?;
        let problem = planner.problem();
        if plant.layout() != problem.layout() {
            return Err(PlannerError::invalid(
                "plant.n_ends",
                plant.layout().n_ends as f64,
                "must match the planner's robot",
            ));
        }
        let x = problem.definition().initial_state.clone();
        let (nx, ndx, nu) = (x.len(), problem.tangent_size(), problem.input_size());
        let mut recording = Recording::default();
        if settings.record {
            recording.states.push(x.clone());
        }
        Ok(Self {
            nominal_height: planner.reference().com_height(),
            planner,
            plant,
            settings,
            x,
            next: DVector::zeros(nx),
            applied: DVector::zeros(nu),
            predicted: DVector::zeros(nx),
            step_start: DVector::zeros(nx),
            tangent_error: DVector::zeros(ndx),
            pending_push: settings.push,
            phases_finished: 0,
            recording,
        })
    }

    /// One control period: the step, then the replan (module documentation).
    /// `Ok(Err(stop))` ends the run; `Err` is bad input from the planner.
    pub fn tick(&mut self) -> Result<Result<Tick, Stop>, PlannerError> {
        self.tick_with_observer(&mut NoObserver)
    }

    /// [`ClosedLoop::tick`] with an observer of the replan's iterations.
    pub fn tick_with_observer(
        &mut self,
        observer: &mut impl Observer,
    ) -> Result<Result<Tick, Stop>, PlannerError> {
        let t = self.time_s();
        let tau = self.planner.input_now()[input::DURATION];
        // At a rate, a remainder the plan made ≤ 0 ends the phase at once.
        let usable = match self.settings.schedule {
            Schedule::OncePerInterval => tau > 0.0,
            Schedule::Rate(_) => true,
        };
        if !(tau.is_finite() && usable) {
            return Ok(Err(Stop::InvalidDuration { tau }));
        }
        let (mut step, push) = self.plan_step(t, tau);
        let event = push.is_some() && self.settings.schedule == Schedule::OncePerInterval;
        if event {
            step = push.map_or(step, |p| p.at_s - t);
        }
        let segment = match self.run_step(step, push) {
            Ok(segment) => segment,
            Err(planned_s) => {
                return Ok(Err(Stop::PlanRanOut {
                    step_s: step,
                    planned_s,
                }));
            }
        };
        if !(segment.min_com_height >= self.nominal_height - self.settings.fall_margin
            && segment.max_com_height <= self.nominal_height + self.settings.fall_margin
            && segment.max_tilt <= self.settings.fall_tilt)
        {
            return Ok(Err(Stop::Fell { at_s: t }));
        }
        // The model's prediction of the step from the plan, against the plant.
        let prediction = if push.is_none() {
            self.predicted.copy_from(self.planner.predict(step));
            self.planner
                .problem()
                .difference(&self.predicted, &self.x, &mut self.tangent_error);
            Some(PredictionError::of(&self.tangent_error))
        } else {
            None
        };
        let replan = if event {
            self.planner
                .replan_after_event(self.x.as_slice(), step, observer)
        } else {
            self.planner
                .replan_with_observer(self.x.as_slice(), step, observer)
        };
        let replan = match replan {
            Ok(report) => report,
            Err(PlannerError::NonFiniteState { entry, value }) => {
                return Ok(Err(Stop::NonFiniteState { entry, value }));
            }
            Err(e) => return Err(e),
        };
        self.phases_finished += replan.dropped_intervals;
        let s = StateView::new(self.x.as_slice());
        Ok(Ok(Tick {
            replan,
            time_s: s.time(),
            step_s: step,
            com: s.com(),
            pushed: push.is_some(),
            prediction,
            segment,
            phases_finished: self.phases_finished,
        }))
    }

    /// The step's length from `t` with the plan's `τ_0 = tau`, and the push
    /// that happens within it (taken from the pending one).
    fn plan_step(&mut self, t: f64, tau: f64) -> (f64, Option<ScheduledPush>) {
        let step = match self.settings.schedule {
            Schedule::OncePerInterval => tau,
            Schedule::Rate(hz) => 1.0 / hz,
        };
        let push = self
            .pending_push
            .filter(|p| p.at_s >= t && p.at_s < t + step);
        if push.is_some() {
            self.pending_push = None;
        }
        (step, push)
    }

    /// Runs the plant for `step` seconds along the plan's inputs and leaves
    /// its state in `x`; `Err` with the time it ran if the plan's durations
    /// ran out before the step did.
    fn run_step(&mut self, step: f64, push: Option<ScheduledPush>) -> Result<PlantSegment, f64> {
        self.step_start.copy_from(&self.x);
        let recorded = self.recording.inputs.len();
        let height = self.x[point::COM + 2];
        let q = &self.x.as_slice()[point::BASE..point::BASE + 4];
        let mut segment = PlantSegment {
            min_com_height: height,
            max_com_height: height,
            max_tilt: crate::plant::tilt([q[0], q[1], q[2], q[3]]),
            steps: 0,
        };
        let (mut left, mut k, mut pushed) = (step, 0, false);
        let horizon = self.planner.problem().horizon();
        while left > 0.0 && k < horizon {
            let t = self.x[point::TIME];
            self.applied.copy_from(&self.planner.inputs()[k]);
            let piece = left.min(self.applied[input::DURATION].max(0.0));
            self.applied[input::DURATION] = piece;
            if piece == 0.0 {
                k += 1;
                continue;
            }
            let kick = push
                .filter(|p| p.at_s >= t && p.at_s < t + piece)
                .map(|p| Push {
                    at: p.at_s - t,
                    velocity_change: p.velocity_change,
                });
            pushed |= kick.is_some();
            let piece_segment = self.plant.simulate_interval(
                self.x.as_slice(),
                self.applied.as_slice(),
                kick,
                self.next.as_mut_slice(),
            );
            segment.extend(&piece_segment);
            if self.settings.record {
                let problem = self.planner.problem();
                self.recording.inputs.push(self.applied.clone());
                self.recording
                    .contacts
                    .push(problem.definition().contacts.rows[k].clone());
                self.recording.states.push(self.next.clone());
            }
            std::mem::swap(&mut self.x, &mut self.next);
            left -= piece;
            k += 1;
        }
        // A push at the step's very end (an event-triggered step ends there).
        if let Some(p) = push.filter(|_| !pushed) {
            for axis in 0..3 {
                self.x[point::COM_VELOCITY + axis] += p.velocity_change[axis];
            }
        }
        if left <= 1e-12 {
            Ok(segment)
        } else {
            // Open loop past its plan the plant only diverges: keep the
            // state the step began from.
            self.x.copy_from(&self.step_start);
            let r = &mut self.recording;
            r.states
                .truncate(recorded + usize::from(self.settings.record));
            r.inputs.truncate(recorded);
            r.contacts.truncate(recorded);
            Err(step - left)
        }
    }

    /// Runs ticks for `length`, or until `interrupted` says so or the run
    /// stops; every tick is handed to `on_tick`. Returns the ticks and why
    /// the run stopped early (`None`: it ran its length, or was interrupted).
    pub fn run(
        &mut self,
        length: RunLength,
        interrupted: impl FnMut() -> bool,
        mut on_tick: impl FnMut(&Tick),
    ) -> Result<(Vec<Tick>, Option<Stop>), PlannerError> {
        self.run_with_observer(length, interrupted, &mut NoObserver, |tick, _, _| {
            on_tick(tick)
        })
    }

    /// [`ClosedLoop::run`] with an observer of every replan's iterations;
    /// `on_tick` gets the loop (its new plan) and the observer with each
    /// tick, e.g. to serve the plan to the viewer that observes the solves.
    pub fn run_with_observer<O: Observer>(
        &mut self,
        length: RunLength,
        mut interrupted: impl FnMut() -> bool,
        observer: &mut O,
        mut on_tick: impl FnMut(&Tick, &Self, &mut O),
    ) -> Result<(Vec<Tick>, Option<Stop>), PlannerError> {
        length.validate(self.settings.schedule)?;
        let start = self.time_s();
        let mut ticks = Vec::new();
        loop {
            let done = match length {
                RunLength::Replans(n) => ticks.len() >= n,
                RunLength::Duration(s) => self.time_s() - start >= s - 1e-9,
            };
            if done || interrupted() {
                return Ok((ticks, None));
            }
            match self.tick_with_observer(observer)? {
                Ok(tick) => {
                    on_tick(&tick, self, observer);
                    ticks.push(tick);
                }
                Err(stop) => return Ok((ticks, Some(stop))),
            }
        }
    }

    /// Trajectory time of the plant (s).
    pub fn time_s(&self) -> f64 {
        self.x[point::TIME]
    }

    /// The plant's state.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The planner, to change its settings between ticks.
    pub fn planner_mut(&mut self) -> &mut Planner {
        &mut self.planner
    }

    /// The settings.
    pub fn settings(&self) -> &LoopSettings {
        &self.settings
    }

    /// The push still to come, if any.
    pub fn pending_push(&self) -> Option<ScheduledPush> {
        self.pending_push
    }

    /// The reference CoM height the fall band is centred on (m).
    pub fn nominal_height(&self) -> f64 {
        self.nominal_height
    }

    /// The executed motion (empty unless [`LoopSettings::record`]).
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    /// The contact sequence of the planner's current window.
    pub fn contacts(&self) -> &ContactSequence {
        self.planner.contacts()
    }
}

/// The figures of a run: what `sbcd mpc` and the benchmarks report.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopSummary {
    /// Replans made.
    pub replans: usize,
    /// Replans that converged.
    pub converged: usize,
    /// Replans that were retried.
    pub retried: usize,
    /// Iterations per replan: median, 95th and 99th percentile, largest.
    pub iterations: Percentiles,
    /// Latency per replan (s): median, 95th and 99th percentile, largest.
    pub latency_s: Percentiles,
    /// Whether the run stopped early.
    pub stop: Option<Stop>,
    /// Lowest and highest CoM height over the run (m).
    pub com_height_range: [f64; 2],
    /// CoM x travelled (m).
    pub distance_x: f64,
    /// Phases finished.
    pub phases_finished: usize,
    /// Smallest constraint over the plans' rows the plans can change.
    pub min_plan_constraint: f64,
    /// Smallest kinematic-box row at knot 0 (fixed by the measured state).
    pub min_measured_constraint: f64,
    /// Smallest constraint over every row, as the solver reports it.
    pub min_constraint: f64,
    /// Largest dynamics gap of any plan.
    pub max_gap: f64,
    /// Largest model-against-plant error over the steps without a push.
    pub max_prediction_error: Option<PredictionError>,
    /// Largest iteration count from the push's replan on.
    pub max_iterations_after_push: Option<usize>,
}

/// Order statistics of a sample (nearest rank; NaN for no sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    /// The median (the mean of the two middle values for an even count).
    pub median: f64,
    /// The 95th percentile.
    pub p95: f64,
    /// The 99th percentile.
    pub p99: f64,
    /// The largest value.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (sorted here).
    pub fn of(values: &mut [f64]) -> Self {
        if values.is_empty() {
            return Self {
                median: f64::NAN,
                p95: f64::NAN,
                p99: f64::NAN,
                max: f64::NAN,
            };
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let rank = |p: f64| values[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        let median = if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        };
        Self {
            median,
            p95: rank(0.95),
            p99: rank(0.99),
            max: values[n - 1],
        }
    }
}

impl LoopSummary {
    /// The figures of `ticks`, a run from `start_x` (CoM x) that ended at
    /// `end_x`, stopped by `stop` if it did.
    pub fn of(ticks: &[Tick], start_x: f64, end_x: f64, stop: Option<Stop>) -> Self {
        let mut iterations: Vec<f64> = ticks.iter().map(|t| t.replan.iterations as f64).collect();
        let mut latency: Vec<f64> = ticks.iter().map(|t| t.replan.latency_s).collect();
        let smallest = |of: fn(&ReplanReport) -> f64| {
            ticks
                .iter()
                .map(|t| of(&t.replan))
                .fold(f64::INFINITY, f64::min)
        };
        let push_index = ticks.iter().position(|t| t.pushed);
        Self {
            replans: ticks.len(),
            converged: ticks
                .iter()
                .filter(|t| t.replan.status.is_converged())
                .count(),
            retried: ticks.iter().filter(|t| t.replan.retried).count(),
            iterations: Percentiles::of(&mut iterations),
            latency_s: Percentiles::of(&mut latency),
            stop,
            com_height_range: [
                ticks
                    .iter()
                    .map(|t| t.segment.min_com_height)
                    .fold(f64::INFINITY, f64::min),
                ticks
                    .iter()
                    .map(|t| t.segment.max_com_height)
                    .fold(f64::NEG_INFINITY, f64::max),
            ],
            distance_x: end_x - start_x,
            phases_finished: ticks.last().map_or(0, |t| t.phases_finished),
            min_plan_constraint: smallest(|r| r.min_plan_constraint),
            min_measured_constraint: smallest(|r| r.min_measured_constraint),
            min_constraint: smallest(|r| r.min_constraint),
            max_gap: ticks.iter().map(|t| t.replan.max_gap).fold(0.0, f64::max),
            max_prediction_error: ticks
                .iter()
                .filter_map(|t| t.prediction)
                .reduce(PredictionError::max),
            max_iterations_after_push: push_index.map(|i| {
                ticks[i..]
                    .iter()
                    .map(|t| t.replan.iterations)
                    .max()
                    .unwrap_or(0)
            }),
        }
    }

    /// Whether every row the plans can change holds to `max_violation`
    /// and every figure is finite: never true for a run with no replan.
    pub fn feasible(&self, max_violation: f64) -> bool {
        self.replans > 0
            && self.min_plan_constraint.is_finite()
            && self.min_plan_constraint >= -max_violation
            && self.max_gap.is_finite()
            && self.distance_x.is_finite()
    }
}
