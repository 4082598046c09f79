//! The planner's tunables: a plain struct with a documented `Default` and
//! `validate()`, and the choices it names.

#[cfg(doc)]
use crate::Planner;
#[cfg(doc)]
use sbcd_ocp::SbcdProblem;
#[cfg(doc)]
use sbcd_reference::UnboundedReference;
#[cfg(doc)]
use sbcd_solver::Solver;

use std::time::Duration;

use sbcd_solver::{BarrierSettings, ForwardPass, Settings};

use crate::PlannerError;

/// The default [`PlannerSettings::retry_regularization`]: none beyond the
/// solver's own adaptation; the retry's barrier schedule and multiple-shooting
/// forward pass are what differ from a failed warm replan.
pub const DEFAULT_RETRY_REGULARIZATION: f64 = 0.0;

/// The longest [`PlannerSettings::deadline_s`]: an hour.
pub const MAX_DEADLINE_S: f64 = 3600.0;

/// The default [`PlannerSettings::running_input_weight`].
pub const DEFAULT_RUNNING_INPUT_WEIGHT: f64 = 1e8;

/// The factor on the problem's barrier threshold with
/// [`PlannerSettings::interior_rows`] on, for every solve with the rows
/// (the two-phase cold solve's second phase, the replans, their retries):
/// the relaxed barrier of the rows inside the intervals, whose curvature
/// `w/δ²` at the task's threshold defeats the factorisation
/// (docs/problem.md, section 5, "The choice today").
pub const INTERIOR_THRESHOLD_SCALE: f64 = 100.0;

/// Tunables of a [`Planner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSettings {
    /// Iteration cap of a warm replan's solve, and of its retry (≥ 1).
    pub max_iterations: usize,
    /// Wall-clock budget of a warm replan's solve, seconds (`None`: none;
    /// else finite, ≥ 1e-9 and ≤ [`MAX_DEADLINE_S`]). Checked by the solver before each iteration.
    pub deadline_s: Option<f64>,
    /// Iteration cap of the cold solve [`Planner::solve_cold`] (`None`: the
    /// problem's own, [`SbcdProblem::knot_row_settings`]; else ≥ 1).
    pub cold_max_iterations: Option<usize>,
    /// Threads for the knot-parallel linearisation (≥ 1).
    pub threads: usize,
    /// Stopping test of a warm replan: converged when the predicted cost
    /// decrease of a full step is below this (cost units, ≥ 0). A
    /// controller needs far less than the cold solve's 1e-9.
    pub decrease_tolerance: f64,
    /// Stopping test of a warm replan: every dynamics gap below this (≥ 0).
    pub gap_tolerance: f64,
    /// How the intervals appended at the back are guessed.
    pub tail: TailGuess,
    /// Forward pass of a warm replan (`None`: the problem's own, from
    /// [`SbcdProblem::knot_row_settings`]).
    pub forward_pass: Option<ForwardPass>,
    /// A warm replan whose solve fails (line search, regularisation limit,
    /// non-finite value, or the iteration cap when its barrier or forward
    /// pass are not the problem's own) is solved once more from the same
    /// warm start with the problem's own barrier schedule and forward pass
    /// ([`SbcdProblem::knot_row_settings`]: the cold solve's robust path) and
    /// this initial regularisation of `Q_uu`, within what is left of the
    /// deadline and with the same iteration cap (`None`: no retry; else
    /// finite and ≥ 0; capped at the solver's `regularization_max`). An
    /// observer sees both solves, the retry's iterations numbered from 0.
    pub retry_regularization: Option<f64>,
    /// How a warm replan treats the barrier.
    pub barrier: ReplanBarrier,
    /// The terminal cost of a shifted window.
    pub terminal: TerminalCost,
    /// With [`TerminalCost::ValueFunction`], the cold solve is followed by
    /// this many re-solves of the same window, each with the window's own
    /// value function one gait period before its end as its terminal cost
    /// (from the interior-point final stage, warm), so that the first
    /// replans start from a window that already looks as far ahead as
    /// later ones. Stops early at a re-solve that does not converge.
    pub cold_terminal_rounds: usize,
    /// Real-time iteration: one accepted step per replan (linearise at the
    /// shifted plan, a backward pass, a line search; repeated with more
    /// regularisation only if no step passed), as OCS2 and acados run MPC.
    /// The replan's status is then `step_limit` unless its first backward
    /// pass found the plan converged; a failed one is retried like any
    /// other. A replan inside an interval (event-triggered, e.g. by a push)
    /// is solved to convergence: one step cannot absorb a disturbance that
    /// the plant then runs open loop for an interval. Needs a barrier other
    /// than [`ReplanBarrier::Schedule`], whose first stages solve another
    /// problem.
    pub real_time_iteration: bool,
    /// Confirm a replan's convergence with the chord test
    /// ([`Settings::chord_stopping_test`]): after a full step, the last
    /// backward pass's factorisation measures the new point, and a replan
    /// converged by it skips the backward pass that would only confirm it
    /// (its feedback gains are then those of the point one step before).
    pub chord_stopping_test: bool,
    /// With [`ReplanBarrier::WarmInteriorPoint`], take the full dual step
    /// ([`Settings::full_dual_step`]): the shifted multipliers are nearly
    /// the new window's, and a row that cuts a step short gets the
    /// multiplier that stops the next step at it at once. The retries keep
    /// the damped dual step of the cold solve.
    pub full_dual_step: bool,
    /// A replan whose retry ([`PlannerSettings::retry_regularization`])
    /// fails too (line search, regularisation limit, non-finite value, or
    /// the iteration cap) is
    /// solved once more, the same way, from the window's reference (its
    /// states and inputs, `x_0` measured), within what is left of the
    /// deadline: after a push the reference can be closer to the new
    /// optimum than the disturbed plan. The last solve's plan stands.
    pub reference_retry: bool,
    /// A replan inside a phase (or a tick that shifts the window further
    /// into the next phase than [`sbcd_ocp::SHORTEST_REMAINDER`], which has
    /// run since on the last plan's input) commits the running phase to the input the
    /// last plan gave it ([`SbcdProblem::set_running_input_anchor`] with
    /// this weight `ρ`, ≥ 0; 0: none), so that it solves the phase-start
    /// problem again. Free, every tick re-optimises the phase's remainder
    /// with inputs that the last plan had to share with the part already
    /// run, so a fast loop keeps revising (and lengthening) the phase. The
    /// default, 1e8, is a commitment (docs/design.md, "The phase clock").
    ///
    /// [`SbcdProblem::set_running_input_anchor`]: sbcd_ocp::SbcdProblem::set_running_input_anchor
    pub running_input_weight: f64,
    /// A tick whose measured CoM velocity is further than this (m/s, > 0)
    /// from the last plan's prediction is solved to convergence, also in
    /// real-time-iteration mode, where one step cannot absorb it (`None`:
    /// never). It stays a tick: the running phase keeps its input and its
    /// clock. Freeing them, as [`crate::Planner::replan_after_event`] does,
    /// kept the walk at 50 Hz going after 31 of 36 pushes of 0.3 m/s against
    /// 34 (`benches/mpc_pushes.py`, measured with the duration committed too).
    pub disturbance_threshold: Option<f64>,
    /// The rows inside the intervals ([`SbcdProblem::set_interior_rows`],
    /// docs/problem.md, section 5): every plan then holds its wrench, box,
    /// extent and clearance rows along its intervals, not only at their
    /// starts. Their barrier threshold is the problem's times
    /// [`INTERIOR_THRESHOLD_SCALE`], and a solve from the reference (the
    /// cold solve, the reference retry) runs in two phases: without the
    /// rows, then with them from that plan. Decided when the planner is
    /// built, since it sizes the problem: [`Planner::set_settings`]
    /// refuses a change.
    pub interior_rows: bool,
}

/// Which [`ReplanBarrier`] a front-end asks for, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplanBarrierKind {
    /// [`ReplanBarrier::WarmInteriorPoint`].
    Warm,
    /// [`ReplanBarrier::Schedule`].
    Schedule,
    /// [`ReplanBarrier::Fixed`].
    Fixed,
}

/// How a warm replan treats the barrier of the problem's rows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum ReplanBarrier {
    /// The problem's own barrier settings: in the interior-point mode every
    /// replan runs the whole schedule again from its first weight.
    Schedule,
    /// Interior point from the problem's final weight, warm-started with
    /// the previous plan's multipliers shifted with the window
    /// ([`Solver::solve_warm`]); knots whose warm start is rebuilt (the new
    /// tail) take the barrier's primal estimate `w (−B′(g))` at their guess.
    /// The problem is the same constrained one as the cold solve's.
    #[default]
    WarmInteriorPoint,
    /// A fixed barrier of this weight and threshold (the relaxed barrier of
    /// OCS2's MPC): each replan minimises the penalised cost `J + w Σ B(g)`.
    Fixed {
        /// Barrier weight (> 0).
        weight: f64,
        /// Threshold below which the barrier is quadratic (> 0).
        threshold: f64,
    },
}

impl ReplanBarrier {
    /// The default weight of [`ReplanBarrier::Fixed`] (OCS2-like).
    pub const DEFAULT_FIXED_WEIGHT: f64 = 1e-5;

    /// A fixed barrier of `weight`, its threshold `weight / 100` unless given.
    pub fn fixed(weight: f64, threshold: Option<f64>) -> Self {
        Self::Fixed {
            weight,
            threshold: threshold.unwrap_or(weight / 100.0),
        }
    }

    /// The barrier a front-end's choices name: `kind` (unless given: fixed
    /// for real-time iteration or when a weight or threshold is, warm
    /// otherwise), and the fixed barrier's weight and threshold, which a
    /// warm or scheduled barrier refuses rather than ignores (the field
    /// `barrier.weight` or `barrier.threshold` in the error).
    pub fn chosen(
        kind: Option<ReplanBarrierKind>,
        real_time_iteration: bool,
        weight: Option<f64>,
        threshold: Option<f64>,
    ) -> Result<Self, PlannerError> {
        let kind = kind.unwrap_or(
            if real_time_iteration || weight.is_some() || threshold.is_some() {
                ReplanBarrierKind::Fixed
            } else {
                ReplanBarrierKind::Warm
            },
        );
        if kind != ReplanBarrierKind::Fixed {
            let given = [("barrier.weight", weight), ("barrier.threshold", threshold)];
            if let Some((field, Some(value))) = given.into_iter().find(|(_, v)| v.is_some()) {
                return Err(PlannerError::invalid(
                    field,
                    value,
                    "sets a fixed barrier: not with the warm or the scheduled one",
                ));
            }
        }
        Ok(match kind {
            ReplanBarrierKind::Warm => Self::WarmInteriorPoint,
            ReplanBarrierKind::Schedule => Self::Schedule,
            ReplanBarrierKind::Fixed => {
                Self::fixed(weight.unwrap_or(Self::DEFAULT_FIXED_WEIGHT), threshold)
            }
        })
    }

    /// The barrier a mode takes unless told otherwise: the fixed default
    /// for real-time iteration (one step cannot follow a barrier schedule),
    /// the warm interior point otherwise.
    pub fn default_for(real_time_iteration: bool) -> Self {
        if real_time_iteration {
            Self::fixed(Self::DEFAULT_FIXED_WEIGHT, None)
        } else {
            Self::WarmInteriorPoint
        }
    }
}

/// The terminal cost of a window after a shift.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TerminalCost {
    /// The task's terminal tracking term, whatever the shift.
    Tracking,
    /// The previous solve's value function (its quadratic model, barrier
    /// terms included) at the knot one gait period before the new terminal
    /// knot (at least one interval back; [`UnboundedReference::period`]),
    /// moved along with the reference: its centre is the new terminal
    /// reference plus that knot's offset from its own reference. A window
    /// whose terminal cost is the cost-to-go of the gait beyond it is
    /// shift-consistent: its optimum shifted by the period is the next
    /// window's (Tazaki's MPC takes its terminal cost from a value
    /// function too, `useQuadWeight` in ytazz/dymp). The cold solve, and a
    /// replan whose source is missing or non-finite or whose reference
    /// rotates between the two knots, use [`TerminalCost::Tracking`].
    #[default]
    ValueFunction,
}

/// The warm start of the intervals a shift appends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TailGuess {
    /// The plan one gait period earlier ([`UnboundedReference::period`]
    /// intervals), states and inputs moved along by the reference's change
    /// over that period (the stride), the time made consistent with the
    /// plan: `x_k = x_{k−P} ⊕ (x_k^ref ⊖ x_{k−P}^ref)`,
    /// `u_k = u_{k−P} + (u_k^ref − u_{k−P}^ref)`, each state with the input
    /// of the interval it starts, whose rows it is evaluated with (paired
    /// with the kept state before it, the first rebuilt input put the
    /// centre-of-pressure rows there at their boundary, and the shift's
    /// first step was cut to 1/32–1/2). This covers the
    /// appended knots and the last `P − 1` kept ones, which carry the old
    /// horizon's end effects (its terminal CoM lags the gait by centimetres,
    /// and a periodic input appended to that state leaves a gap of metres
    /// per second after a 1 s stance). A steady gait's optimum is nearly
    /// periodic, so the tail starts close to it where the reference inputs
    /// (no CMP offsets) start far away. Knots closer than a period to `x_0`
    /// fall back to [`TailGuess::Reference`]. A replan inside an interval
    /// (nothing dropped) keeps the plan as it is. The default.
    #[default]
    Periodic,
    /// Reference inputs and states, with the time made consistent with the
    /// plan (the solver closes the remaining gaps). Not a rollout: the model
    /// is open-loop unstable (`cosh(λ̄τ)` ≈ 20 over a 1 s stance), so a
    /// rollout turns a millimetre at the plan's end into centimetres.
    Reference,
    /// Reference inputs, states rolled out through the model from the
    /// shifted plan's last state (no gaps, but see above).
    Rollout,
}

impl Default for PlannerSettings {
    /// | field | default |
    /// |---|---|
    /// | `max_iterations` | 200 |
    /// | `deadline_s` | `None` |
    /// | `cold_max_iterations` | `None` (the problem's own) |
    /// | `threads` | 1 |
    /// | `decrease_tolerance` | 1e-6 |
    /// | `gap_tolerance` | 1e-8 |
    /// | `tail` | [`TailGuess::Periodic`] |
    /// | `forward_pass` | [`ForwardPass::Nonlinear`] (the closed-loop rollout closes the gap the measured state leaves in one step) |
    /// | `retry_regularization` | [`DEFAULT_RETRY_REGULARIZATION`] |
    /// | `barrier` | [`ReplanBarrier::WarmInteriorPoint`] |
    /// | `terminal` | [`TerminalCost::ValueFunction`] |
    /// | `cold_terminal_rounds` | 3 |
    /// | `real_time_iteration` | false |
    /// | `chord_stopping_test` | true |
    /// | `full_dual_step` | true |
    /// | `reference_retry` | true |
    /// | `running_input_weight` | [`DEFAULT_RUNNING_INPUT_WEIGHT`] |
    /// | `disturbance_threshold` | 0.05 m/s (a model-exact plant errs by 1e-14 per tick) |
    /// | `interior_rows` | false (the rows at interval starts only) |
    fn default() -> Self {
        Self {
            max_iterations: 200,
            deadline_s: None,
            cold_max_iterations: None,
            threads: 1,
            decrease_tolerance: 1e-6,
            gap_tolerance: 1e-8,
            tail: TailGuess::Periodic,
            forward_pass: Some(ForwardPass::Nonlinear),
            retry_regularization: Some(DEFAULT_RETRY_REGULARIZATION),
            barrier: ReplanBarrier::WarmInteriorPoint,
            terminal: TerminalCost::ValueFunction,
            cold_terminal_rounds: 3,
            real_time_iteration: false,
            chord_stopping_test: true,
            full_dual_step: true,
            reference_retry: true,
            running_input_weight: DEFAULT_RUNNING_INPUT_WEIGHT,
            disturbance_threshold: Some(0.05),
            interior_rows: false,
        }
    }
}

impl PlannerSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), PlannerError> {
        if self.max_iterations == 0 {
            return Err(PlannerError::invalid(
                "max_iterations",
                0.0,
                "must be at least 1",
            ));
        }
        if self.cold_max_iterations == Some(0) {
            return Err(PlannerError::invalid(
                "cold_max_iterations",
                0.0,
                "must be at least 1",
            ));
        }
        if self.threads == 0 {
            return Err(PlannerError::invalid("threads", 0.0, "must be at least 1"));
        }
        for (field, value) in [
            ("decrease_tolerance", self.decrease_tolerance),
            ("gap_tolerance", self.gap_tolerance),
            ("running_input_weight", self.running_input_weight),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PlannerError::invalid(
                    field,
                    value,
                    "must be finite and ≥ 0",
                ));
            }
        }
        // A `Duration` counts whole nanoseconds: a shorter deadline is zero.
        if let Some(v) = self.deadline_s
            && !(v.is_finite() && (1e-9..=MAX_DEADLINE_S).contains(&v))
        {
            return Err(PlannerError::invalid(
                "deadline_s",
                v,
                "must be finite, ≥ 1e-9 (a nanosecond) and at most 3600 (an hour)",
            ));
        }
        if let Some(v) = self.disturbance_threshold
            && !(v.is_finite() && v > 0.0)
        {
            return Err(PlannerError::invalid(
                "disturbance_threshold",
                v,
                "must be finite and > 0",
            ));
        }
        if let Some(v) = self.retry_regularization
            && !(v.is_finite() && v >= 0.0)
        {
            return Err(PlannerError::invalid(
                "retry_regularization",
                v,
                "must be finite and ≥ 0",
            ));
        }
        if let ReplanBarrier::Fixed { weight, threshold } = self.barrier {
            BarrierSettings::fixed(weight, threshold)
                .validate()
                .map_err(|e| PlannerError::invalid(e.field, e.value, e.requirement))?;
        }
        if self.real_time_iteration && self.barrier == ReplanBarrier::Schedule {
            return Err(PlannerError::invalid(
                "real_time_iteration",
                1.0,
                "needs a barrier other than ReplanBarrier::Schedule",
            ));
        }
        Ok(())
    }
}

/// The problem's solver settings as the planner solves it: with the rows
/// inside the intervals on, the barrier threshold times
/// [`INTERIOR_THRESHOLD_SCALE`].
pub(crate) fn problem_settings(problem: &Settings, settings: &PlannerSettings) -> Settings {
    let mut base = *problem;
    if settings.interior_rows {
        base.barrier.threshold *= INTERIOR_THRESHOLD_SCALE;
    }
    base
}

/// Warm and cold solver settings from the problem's (as
/// [`problem_settings`] gives them) and the planner's.
pub(crate) fn solver_settings(base: &Settings, settings: &PlannerSettings) -> (Settings, Settings) {
    let barrier = match settings.barrier {
        ReplanBarrier::Schedule | ReplanBarrier::WarmInteriorPoint => base.barrier,
        ReplanBarrier::Fixed { weight, threshold } => BarrierSettings::fixed(weight, threshold),
    };
    let warm = Settings {
        max_iterations: settings.max_iterations,
        max_steps: settings.real_time_iteration.then_some(1),
        barrier,
        deadline: settings.deadline_s.map(Duration::from_secs_f64),
        threads: settings.threads,
        decrease_tolerance: settings.decrease_tolerance,
        gap_tolerance: settings.gap_tolerance,
        forward_pass: settings.forward_pass.unwrap_or(base.forward_pass),
        chord_stopping_test: settings.chord_stopping_test,
        full_dual_step: settings.full_dual_step
            && settings.barrier == ReplanBarrier::WarmInteriorPoint,
        ..*base
    };
    let cold = Settings {
        max_iterations: settings.cold_max_iterations.unwrap_or(base.max_iterations),
        deadline: None,
        threads: settings.threads,
        ..*base
    };
    (warm, cold)
}
