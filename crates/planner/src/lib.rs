//! Receding-horizon replanning: the call a controller makes every cycle.
//!
//! A [`Planner`] owns an [`SbcdProblem`] of `N` intervals (a window of an
//! [`UnboundedReference`], starting at global interval `j_0`), the solver
//! with its workspace, and the last plan. [`Planner::replan`] takes the
//! measured state and the time elapsed since the last replan and:
//!
//! 1. drops the intervals that have finished: with the plan's optimised
//!    durations `τ_0, τ_1, …`, the largest `c` with `τ_0 + … + τ_{c−1} ≤`
//!    the elapsed time. A remainder (a replan inside interval `c`, e.g.
//!    right after a push) is absorbed: interval `c` becomes interval 0 and
//!    starts at the measured state with what is left of its duration,
//!    re-optimised from there, and its warm start moves the CMP offsets by
//!    the CoM's displacement since the interval began, so that it starts
//!    with the forces the old plan had at the interval's start (the
//!    constraint rows hold there, not inside an interval). With less than
//!    the shortest duration left (a push late in the interval), interval
//!    `c` counts as finished and the next one starts at the measured state;
//! 2. shifts the window by `c` ([`SbcdProblem::shift_window`]): `j_0 += c`,
//!    `c` new intervals from the reference at the back, so a walk goes on
//!    for ever, and makes the previous solve's value function one gait
//!    period before the new terminal knot the window's terminal cost
//!    ([`TerminalCost::ValueFunction`]);
//! 3. sets `x_0` to the measured state and re-anchors the reference time
//!    at its `t` ([`SbcdProblem::anchor_reference_time`]);
//! 4. warm-starts from the shifted plan: `x_k ← x_{k+c}`, `u_k ← u_{k+c}`,
//!    the new tail as [`TailGuess`] says (the solver accepts the gaps that
//!    the measured `x_0` leaves: multiple shooting), and the barrier's
//!    multipliers shifted the same way ([`ReplanBarrier`]);
//! 5. solves with an iteration cap and an optional wall-clock deadline (one
//!    accepted step in [`PlannerSettings::real_time_iteration`] mode), the
//!    convergence after a full step confirmed by the chord test
//!    ([`PlannerSettings::chord_stopping_test`]: a gradient pass instead of
//!    a linearisation and a backward pass), the multipliers moved by the
//!    full dual step after a short step
//!    ([`PlannerSettings::full_dual_step`]); a solve that fails (line
//!    search, regularisation limit, non-finite value, or the cap of a
//!    warm-barrier solve) is solved once more from the same warm start
//!    with the problem's own barrier schedule, forward pass and damped dual
//!    step, within what is left of the deadline
//!    ([`PlannerSettings::retry_regularization`]), and if that fails too,
//!    from the window's reference ([`PlannerSettings::reference_retry`]:
//!    after a push the reference can be nearer the new optimum than the
//!    disturbed plan).
//!
//! The solve's status is reported, never turned into an error: a replan
//! that cannot converge keeps the best iterate found. Errors are for bad
//! input only (a measured state of the wrong size, non-finite, or with a
//! non-unit quaternion; a negative or non-finite elapsed time; settings out
//! of range), and a failed call changes nothing.
//!
//! After the first solve every buffer is in place: a replan allocates
//! nothing (with one thread; a rayon pool may allocate when it schedules
//! work), which `tests/allocations.rs` checks with a counting
//! global allocator.
//!
//! [`plant`] holds a simulated robot for closed-loop runs, and
//! [`interval_check`] measures a plan between its knots with it.

pub mod interval_check;
pub mod plant;

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use sbcd_solver::{
    BarrierSettings, ForwardPass, NoObserver, Observer, Problem, Settings, SolveReport, Solver,
    SolverError, Status,
};

use sbcd_model::layout::input;
use sbcd_model::layout::{point, tangent};
use sbcd_model::robot::ModelError;
use sbcd_ocp::{ContactSequence, OcpDefinition, OcpError, SbcdKnotData, SbcdProblem, constraint};
use sbcd_reference::{ReferenceError, UnboundedReference};

/// Durations within this of an interval's end count as having finished it
/// (s): a controller that measures `τ_0` after rounding still drops it.
const ELAPSED_TOLERANCE: f64 = 1e-9;

/// The default [`PlannerSettings::retry_regularization`]: none beyond the
/// solver's own adaptation; the retry's barrier schedule and multiple-shooting
/// forward pass are what differ from a failed warm replan.
pub const DEFAULT_RETRY_REGULARIZATION: f64 = 0.0;

/// Tunables of a [`Planner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSettings {
    /// Iteration cap of a warm replan's solve, and of its retry (≥ 1).
    pub max_iterations: usize,
    /// Wall-clock budget of a warm replan's solve, seconds (`None`: none;
    /// else finite and ≥ 1e-9). Checked by the solver before each iteration.
    pub deadline_s: Option<f64>,
    /// Iteration cap of the cold solve [`Planner::solve_cold`] (`None`: the
    /// problem's own, [`SbcdProblem::solver_settings`]; else ≥ 1).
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
    /// [`SbcdProblem::solver_settings`]).
    pub forward_pass: Option<ForwardPass>,
    /// A warm replan whose solve fails (line search, regularisation limit,
    /// non-finite value, or the iteration cap when its barrier or forward
    /// pass are not the problem's own) is solved once more from the same
    /// warm start with the problem's own barrier schedule and forward pass
    /// ([`SbcdProblem::solver_settings`]: the cold solve's robust path) and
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

/// Where a retry of a failed replan starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RetryGuess {
    /// The warm start of the failed solve.
    Plan,
    /// The window's reference from the measured state.
    Reference,
}

/// The warm start of the intervals a shift appends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TailGuess {
    /// The plan one gait period earlier ([`UnboundedReference::period`]
    /// intervals), states and inputs moved along by the reference's change
    /// over that period (the stride), the time made consistent with the
    /// plan: `x_k = x_{k−P} ⊕ (x_k^ref ⊖ x_{k−P}^ref)`,
    /// `u_{k−1} = u_{k−1−P} + (u_{k−1}^ref − u_{k−1−P}^ref)`. This covers the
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
            && !(v.is_finite() && v >= 1e-9)
        {
            return Err(PlannerError::invalid(
                "deadline_s",
                v,
                "must be finite and ≥ 1e-9 (a nanosecond)",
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

/// Bad input to the planner. Numerical trouble is not an error: it is the
/// [`ReplanReport::status`] of a returned plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// The measured state has the wrong number of entries.
    #[error("measured_state has {got} entries, expected {expected}")]
    StateSize {
        /// Entries required (`nx`).
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// An entry of the measured state is NaN or infinite.
    #[error("measured_state[{entry}] = {value} is not finite")]
    NonFiniteState {
        /// Index of the entry (flat state layout).
        entry: usize,
        /// Its value.
        value: f64,
    },
    /// The measured state is otherwise unusable (a non-unit quaternion).
    #[error("measured_state: {0}")]
    InvalidState(OcpError),
    /// The elapsed time is negative or not finite.
    #[error("elapsed_time = {value} s: must be finite and ≥ 0")]
    InvalidElapsedTime {
        /// The value given.
        value: f64,
    },
    /// A setting out of range.
    #[error("planner setting {field} = {value}: {requirement}")]
    InvalidSetting {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The problem definition or the window shift was rejected.
    #[error(transparent)]
    Problem(#[from] OcpError),
    /// The reference generator was rejected.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The robot or model parameters were rejected.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The solver rejected its input or settings.
    #[error(transparent)]
    Solver(#[from] SolverError),
}

impl PlannerError {
    pub(crate) fn invalid(field: &'static str, value: f64, requirement: &'static str) -> Self {
        Self::InvalidSetting {
            field,
            value,
            requirement,
        }
    }
}

/// The figures of one (re)plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplanReport {
    /// How the solve ended; only [`Status::Converged`] passed the stopping test.
    pub status: Status,
    /// Solver iterations, including the one that confirms convergence (by
    /// a backward pass or the chord test), and those of the retries.
    pub iterations: usize,
    /// Whether the first solve failed and was retried
    /// ([`PlannerSettings::retry_regularization`]); `status` is the retry's.
    pub retried: bool,
    /// Whether the retry failed too and the last solve started from the
    /// reference ([`PlannerSettings::reference_retry`]).
    pub from_reference: bool,
    /// Wall-clock time of the whole call (shift, warm start, solve), seconds.
    pub latency_s: f64,
    /// Wall-clock time of the solve alone, seconds.
    pub solve_time_s: f64,
    /// Intervals dropped from the front of the window by this call.
    pub dropped_intervals: usize,
    /// Global index `j_0` of the window's first interval after this call.
    pub first_interval: usize,
    /// Elapsed time beyond the dropped intervals (s), absorbed into the
    /// new first interval (0 when replanning once per interval).
    pub time_into_interval_s: f64,
    /// Cost including barrier terms.
    pub cost: f64,
    /// Largest dynamics gap of the plan.
    pub max_gap: f64,
    /// Smallest constraint value over every row of the horizon, as the
    /// solver reports it.
    pub min_constraint: f64,
    /// Smallest constraint value over the rows the plan can change: all
    /// but the kinematic boxes at knot 0, which depend on the measured
    /// state alone (`≥ 0`: the plan is feasible).
    pub min_plan_constraint: f64,
    /// Smallest kinematic-box row at knot 0: the measured feet against the
    /// measured base, which no input can change (negative when the plant
    /// has left the model's boxes).
    pub min_measured_constraint: f64,
}

/// A receding-horizon planner; see the [module documentation](self).
pub struct Planner {
    problem: SbcdProblem,
    solver: Solver<SbcdProblem>,
    reference: UnboundedReference,
    settings: PlannerSettings,
    warm: Settings,
    cold: Settings,
    first_interval: usize,
    guess_states: Vec<DVector<f64>>,
    guess_inputs: Vec<DVector<f64>>,
    tangent: DVector<f64>,
    knot_data: SbcdKnotData,
    /// Constraint values of one running knot, then of the terminal knot.
    rows: DVector<f64>,
    terminal_rows: DVector<f64>,
    /// Per-knot multipliers handed to the warm interior-point solve.
    multipliers: Vec<DVector<f64>>,
    /// The terminal value taken from the previous plan: the source knot's
    /// offset from its reference, `V_x` and `V_xx`.
    terminal_offset: DVector<f64>,
    terminal_gradient: DVector<f64>,
    terminal_hessian: DMatrix<f64>,
    has_plan: bool,
    report: Option<ReplanReport>,
}

impl Planner {
    /// A planner over `definition`'s horizon, whose window is rewritten from
    /// `reference` starting at global interval 0 (its initial state, robot,
    /// limits and weights are kept). Builds the solver's workspace; solves
    /// nothing yet.
    pub fn new(
        definition: OcpDefinition,
        reference: UnboundedReference,
        settings: PlannerSettings,
    ) -> Result<Self, PlannerError> {
        settings.validate()?;
        let mut problem = SbcdProblem::new(definition)?;
        problem.rewrite_window(0, &reference)?;
        let base = problem.solver_settings();
        let (warm, cold) = solver_settings(&base, &settings);
        let solver = Solver::new(&problem, warm)?;
        let (guess_states, guess_inputs) = problem.reference_guess();
        let tangent = DVector::zeros(problem.layout().ndx());
        let knot_data = problem.create_knot_data(0);
        let rows = DVector::zeros(problem.num_constraints(0));
        let terminal_rows = DVector::zeros(problem.num_constraints(problem.horizon()));
        let multipliers = (0..=problem.horizon())
            .map(|k| DVector::zeros(problem.num_constraints(k)))
            .collect();
        let ndx = problem.layout().ndx();
        Ok(Self {
            problem,
            solver,
            reference,
            settings,
            warm,
            cold,
            first_interval: 0,
            guess_states,
            guess_inputs,
            tangent,
            knot_data,
            rows,
            terminal_rows,
            multipliers,
            terminal_offset: DVector::zeros(ndx),
            terminal_gradient: DVector::zeros(ndx),
            terminal_hessian: DMatrix::zeros(ndx, ndx),
            has_plan: false,
            report: None,
        })
    }

    /// Solves the current window from the reference guess (states from the
    /// reference, `x_0` the problem's initial state) with
    /// [`PlannerSettings::cold_max_iterations`], no deadline and the
    /// problem's own tolerances. Call once
    /// before the loop; later calls start over from the reference.
    pub fn solve_cold(&mut self) -> Result<ReplanReport, PlannerError> {
        self.solve_cold_with_observer(&mut NoObserver)
    }

    /// [`Planner::solve_cold`] with an observer of the solver's iterations.
    pub fn solve_cold_with_observer(
        &mut self,
        observer: &mut impl Observer,
    ) -> Result<ReplanReport, PlannerError> {
        let start = Instant::now();
        let t0 = self.problem.definition().initial_state[point::TIME];
        self.problem.clear_terminal_value();
        self.problem.anchor_reference_time(t0);
        self.reference_guess();
        let mut solve = self.solve_guess_with(self.cold, false, observer)?;
        self.has_plan = true;
        let (mut iterations, mut solve_time_s) = (solve.iterations, solve.solve_time_s);
        // Terminal rounds: the window's own value function one period
        // before its end becomes its terminal cost, as a replan's would.
        for _ in 0..self.settings.cold_terminal_rounds {
            let (horizon, period) = (self.problem.horizon(), self.reference.period());
            if self.settings.terminal != TerminalCost::ValueFunction
                || !solve.status.is_converged()
                || period > horizon
            {
                break;
            }
            let src = horizon - period;
            if !(self.capture_terminal_value(src) && self.set_terminal_value(src)) {
                break;
            }
            for (g, x) in self.guess_states.iter_mut().zip(self.solver.states()) {
                g.copy_from(x);
            }
            for (g, u) in self.guess_inputs.iter_mut().zip(self.solver.inputs()) {
                g.copy_from(u);
            }
            for (k, z) in self.multipliers.iter_mut().enumerate() {
                z.copy_from(self.solver.multipliers(k));
            }
            solve = self.solve_guess_with(self.cold, true, observer)?;
            iterations += solve.iterations;
            solve_time_s += solve.solve_time_s;
        }
        let (min_plan_constraint, min_measured_constraint) = self.constraint_split();
        let report = ReplanReport {
            status: solve.status,
            iterations,
            retried: false,
            from_reference: false,
            latency_s: start.elapsed().as_secs_f64(),
            solve_time_s,
            dropped_intervals: 0,
            first_interval: self.first_interval,
            time_into_interval_s: 0.0,
            cost: solve.cost,
            max_gap: solve.max_gap,
            min_constraint: solve.min_constraint,
            min_plan_constraint,
            min_measured_constraint,
        };
        self.report = Some(report);
        Ok(report)
    }

    /// Replans from `measured_state` (flat state, length `nx`) after
    /// `elapsed_time` seconds since the last (re)plan; see the
    /// [module documentation](self). Allocation-free once running.
    pub fn replan(
        &mut self,
        measured_state: &[f64],
        elapsed_time: f64,
    ) -> Result<ReplanReport, PlannerError> {
        self.replan_with_observer(measured_state, elapsed_time, &mut NoObserver)
    }

    /// [`Planner::replan`] with an observer of the solver's iterations.
    pub fn replan_with_observer(
        &mut self,
        measured_state: &[f64],
        elapsed_time: f64,
        observer: &mut impl Observer,
    ) -> Result<ReplanReport, PlannerError> {
        let start = Instant::now();
        self.check_measured_state(measured_state)?;
        if !(elapsed_time.is_finite() && elapsed_time >= 0.0) {
            return Err(PlannerError::InvalidElapsedTime {
                value: elapsed_time,
            });
        }
        let horizon = self.problem.horizon();

        // 1. Finished intervals, by the plan's own durations.
        let durations: &[DVector<f64>] = if self.has_plan {
            self.solver.inputs()
        } else {
            &self.problem.definition().reference_inputs
        };
        let mut remainder = elapsed_time;
        let mut count = 0;
        while count < horizon && remainder + ELAPSED_TOLERANCE >= durations[count][input::DURATION]
        {
            remainder -= durations[count][input::DURATION];
            count += 1;
        }
        let mut remainder = remainder.max(0.0);
        let inside_interval = remainder > 0.0;
        // Less than the shortest duration left of the running interval (a
        // push late in it): it counts as finished, and the next starts now.
        let shortest = self.problem.definition().limits.duration[0];
        if remainder > 0.0
            && count < horizon
            && durations[count][input::DURATION] - remainder < shortest
        {
            count += 1;
            remainder = 0.0;
        }

        // The terminal value's source in the previous plan, read before the
        // shift rewrites the reference.
        let source = if self.settings.terminal == TerminalCost::ValueFunction {
            self.terminal_source(count)
                .filter(|&src| self.capture_terminal_value(src))
        } else {
            None
        };

        // 2–3. Shift the window and set x_0 (checked above, cannot fail now
        // except for a reference naming an unknown surface, which then
        // leaves the problem as it was).
        self.problem
            .shift_window(count, self.first_interval + count, &self.reference)?;
        self.problem
            .set_initial_state(measured_state)
            .map_err(PlannerError::InvalidState)?;
        self.first_interval += count;

        self.problem
            .anchor_reference_time(measured_state[point::TIME]);
        // Without a shift the terminal knot is the same: its cost stays.
        if count > 0 && !source.is_some_and(|src| self.set_terminal_value(src - count)) {
            self.problem.clear_terminal_value();
        }

        // 4. Warm start from the shifted plan; the tail from the reference.
        let d = self.problem.definition();
        let kept = if self.has_plan { horizon - count } else { 0 };
        let (plan_states, plan_inputs) = (self.solver.states(), self.solver.inputs());
        for k in 0..horizon {
            let source = if k < kept {
                &plan_inputs[k + count]
            } else {
                &d.reference_inputs[k]
            };
            self.guess_inputs[k].copy_from(source);
        }
        if kept > 0 && remainder > 0.0 {
            // Replanning inside an interval: the CoM has moved by Δp since
            // the interval began, and with the same CMP offsets the spring
            // forces at the new start, m λ² (p − p_l − r), are the old
            // plan's mid-interval forces, which its constraint rows never
            // checked (they hold at interval starts) and which can leave
            // the friction cone (by 5 N after the seed walk's push at 8.5 s,
            // which failed its replan). Moving the offsets by Δp
            // starts the re-planned interval with the forces the old plan
            // had at its start, which satisfied every row.
            let interval_start = &plan_states[count];
            let u = &mut self.guess_inputs[0];
            // What is left of the interval (at least the shortest duration, above).
            u[input::DURATION] -= remainder;
            for l in 0..self.problem.layout().n_ends {
                let offset = input::ENDS + l * input::PER_END + input::CMP_OFFSET;
                for axis in 0..3 {
                    u[offset + axis] +=
                        measured_state[point::COM + axis] - interval_start[point::COM + axis];
                }
            }
        }
        self.guess_states[0]
            .as_mut_slice()
            .copy_from_slice(measured_state);
        // Periodic tail: the last `period − 1` kept knots carry the old
        // horizon's end effects, so they are rebuilt along with the new ones.
        let period = self.reference.period();
        let periodic_from = if self.settings.tail == TailGuess::Periodic && count > 0 {
            kept.saturating_sub(period - 1) + 1
        } else {
            usize::MAX
        };
        for k in 1..=horizon {
            let periodic = kept > 0 && k >= periodic_from && k > period;
            if k <= kept && !periodic {
                self.guess_states[k].copy_from(&plan_states[k + count]);
            } else if periodic {
                // The plan one gait period earlier, moved along by the
                // reference's stride: x_k = x_{k−P} ⊕ (x_k^ref ⊖ x_{k−P}^ref),
                // u_{k−1} = u_{k−1−P} + (u_{k−1}^ref − u_{k−1−P}^ref).
                self.problem.difference(
                    &d.reference_states[k - period],
                    &d.reference_states[k],
                    &mut self.tangent,
                );
                let (done, rest) = self.guess_states.split_at_mut(k);
                self.problem
                    .integrate(&done[k - period], &self.tangent, &mut rest[0]);
                let (earlier, later) = self.guess_inputs.split_at_mut(k - 1);
                let u = &mut later[0];
                u.copy_from(&earlier[k - 1 - period]);
                u.axpy(1.0, &d.reference_inputs[k - 1], 1.0);
                u.axpy(-1.0, &d.reference_inputs[k - 1 - period], 1.0);
                rest[0][point::TIME] = done[k - 1][point::TIME] + u[input::DURATION];
            } else if kept > 0 && self.settings.tail == TailGuess::Rollout {
                let (done, rest) = self.guess_states.split_at_mut(k);
                self.problem.step(
                    k - 1,
                    &done[k - 1],
                    &self.guess_inputs[k - 1],
                    &mut self.knot_data,
                    &mut rest[0],
                );
            } else {
                // Reference positions and velocities; time consistent with
                // the previous knot, so the time row has no gap.
                let t = self.guess_states[k - 1][point::TIME]
                    + self.guess_inputs[k - 1][input::DURATION];
                self.guess_states[k].copy_from(&d.reference_states[k]);
                self.guess_states[k][point::TIME] = t;
            }
        }

        let warm_barrier = self.settings.barrier == ReplanBarrier::WarmInteriorPoint;
        if warm_barrier {
            self.warm_multipliers(count);
        }

        // 5. Solve within the budget, and once more if that failed.
        // An event-triggered replan (inside an interval, e.g. after a push)
        // converges even in real-time-iteration mode.
        let first = if inside_interval {
            Settings {
                max_steps: None,
                ..self.warm
            }
        } else {
            self.warm
        };
        let mut solve = self.solve_guess_with(first, warm_barrier, observer)?;
        let (mut iterations, mut solve_time_s, mut retried) =
            (solve.iterations, solve.solve_time_s, false);
        let base = self.problem.solver_settings();
        let robust = Settings {
            barrier: base.barrier,
            forward_pass: base.forward_pass,
            full_dual_step: false,
            ..self.warm
        };
        let hard_failure = |status: Status| {
            matches!(
                status,
                Status::LineSearchFailed | Status::RegularizationLimit | Status::NonFinite { .. }
            )
        };
        let failed = hard_failure(solve.status)
            || (solve.status == Status::IterationLimit && robust != self.warm);
        let budget = self.warm.deadline;
        let time_left = || budget.map(|d| d.saturating_sub(start.elapsed()));
        let mut from_reference = false;
        if let Some(regularization) = self.settings.retry_regularization
            && failed
        {
            let retry = Settings {
                regularization_initial: regularization.min(self.warm.regularization_max),
                ..robust
            };
            // The warm start again, then the reference (which a push can
            // leave closer to the new optimum than the plan it disturbed).
            for guess in [RetryGuess::Plan, RetryGuess::Reference] {
                let deadline = time_left();
                if deadline.is_some_and(|t| t.is_zero())
                    || (guess == RetryGuess::Reference
                        && !(self.settings.reference_retry
                            && (hard_failure(solve.status)
                                || solve.status == Status::IterationLimit)))
                {
                    break;
                }
                if guess == RetryGuess::Reference {
                    self.reference_guess();
                    from_reference = true;
                }
                let settings = Settings { deadline, ..retry };
                solve = self.solve_guess_with(settings, false, observer)?;
                iterations += solve.iterations;
                solve_time_s += solve.solve_time_s;
                retried = true;
            }
        }
        self.has_plan = true;
        let (min_plan_constraint, min_measured_constraint) = self.constraint_split();
        let report = ReplanReport {
            status: solve.status,
            iterations,
            retried,
            from_reference,
            latency_s: start.elapsed().as_secs_f64(),
            solve_time_s,
            dropped_intervals: count,
            first_interval: self.first_interval,
            time_into_interval_s: remainder,
            cost: solve.cost,
            max_gap: solve.max_gap,
            min_constraint: solve.min_constraint,
            min_plan_constraint,
            min_measured_constraint,
        };
        self.report = Some(report);
        Ok(report)
    }

    /// The reference as the guess: its states (their times anchored) and
    /// inputs, `x_0` the problem's initial state.
    fn reference_guess(&mut self) {
        let d = self.problem.definition();
        for (g, r) in self.guess_states.iter_mut().zip(&d.reference_states) {
            g.copy_from(r);
        }
        self.guess_states[0].copy_from(&d.initial_state);
        for (g, r) in self.guess_inputs.iter_mut().zip(&d.reference_inputs) {
            g.copy_from(r);
        }
    }

    /// Solves from the guess with `settings` (the warm ones restored
    /// after), from the multipliers in hand when `warm_barrier`.
    fn solve_guess_with(
        &mut self,
        settings: Settings,
        warm_barrier: bool,
        observer: &mut impl Observer,
    ) -> Result<SolveReport, PlannerError> {
        if settings != self.warm {
            self.solver.set_settings(settings)?;
        }
        let (problem, states, inputs) = (&self.problem, &self.guess_states, &self.guess_inputs);
        let result = if warm_barrier {
            self.solver
                .solve_warm(problem, states, inputs, &self.multipliers, observer)
        } else {
            self.solver.solve(problem, states, inputs, observer)
        };
        if settings != self.warm {
            self.solver.set_settings(self.warm)?;
        }
        Ok(result?)
    }

    /// The knot of the last plan whose value function becomes the terminal
    /// cost after dropping `count` intervals: one gait period (at least one
    /// interval) before the new terminal knot, `N + c − P (⌊c/P⌋ + 1)` in
    /// the old window, if that knot is still in the new window.
    fn terminal_source(&self, count: usize) -> Option<usize> {
        let (horizon, period) = (self.problem.horizon(), self.reference.period());
        let back = period * (count / period + 1);
        let usable = self.has_plan && count > 0 && back <= horizon;
        let report = self.solver.last_report()?;
        // The last solve's backward pass must have run to knot 0.
        let complete = report.backward_passes > 0
            && !matches!(
                report.status,
                Status::RegularizationLimit | Status::NonFinite { .. }
            );
        (usable && complete).then(|| horizon + count - back)
    }

    /// Copies the last plan's value function at old knot `src` and its
    /// offset from that knot's reference; false if it is not finite.
    fn capture_terminal_value(&mut self, src: usize) -> bool {
        let v = self.solver.value_function(src);
        let finite = |x: &[f64]| x.iter().all(|v| v.is_finite());
        if !(finite(v.point.as_slice())
            && finite(v.gradient.as_slice())
            && finite(v.hessian.as_slice()))
        {
            return false;
        }
        self.problem.difference(
            &self.problem.definition().reference_states[src],
            v.point,
            &mut self.terminal_offset,
        );
        self.terminal_gradient.copy_from(v.gradient);
        self.terminal_hessian.copy_from(v.hessian);
        true
    }

    /// Makes the captured value function the terminal cost, its source now
    /// at knot `at` of the shifted window; false (nothing set) if the
    /// reference rotates between `at` and the terminal knot, where the
    /// value function's tangent coordinates would not carry over.
    fn set_terminal_value(&mut self, at: usize) -> bool {
        let d = self.problem.definition();
        let horizon = self.problem.horizon();
        self.problem.difference(
            &d.reference_states[at],
            &d.reference_states[horizon],
            &mut self.tangent,
        );
        let ends = self.problem.layout().n_ends;
        let rotates = std::iter::once(tangent::BASE)
            .chain(
                (0..ends).map(|l| tangent::ENDS + l * tangent::PER_END + tangent::END_ORIENTATION),
            )
            .any(|at| (0..3).any(|i| self.tangent[at + i] != 0.0));
        !rotates
            && self
                .problem
                .set_terminal_value(
                    self.terminal_offset.as_slice(),
                    self.terminal_gradient.as_slice(),
                    &self.terminal_hessian,
                )
                .is_ok()
    }

    /// Multipliers for the warm interior-point solve after dropping `count`
    /// intervals: a knot whose warm start is the last plan's (knot 0 with
    /// the measured state included) keeps that knot's multipliers; the
    /// rebuilt ones take the final barrier's primal estimate at their guess.
    fn warm_multipliers(&mut self, count: usize) {
        let horizon = self.problem.horizon();
        let barrier = self.warm.barrier.last();
        let (plan_states, plan_inputs) = (self.solver.states(), self.solver.inputs());
        for k in 0..=horizon {
            if self.multipliers[k].is_empty() {
                continue;
            }
            let old = k + count;
            let copied = self.has_plan
                && old < horizon
                && (k == 0
                    || (self.guess_states[k] == plan_states[old]
                        && self.guess_inputs[k] == plan_inputs[old]));
            let z = &mut self.multipliers[k];
            if copied {
                let kept = self.solver.multipliers(old);
                if kept.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    z.copy_from(kept);
                    continue;
                }
            }
            let g = if k < horizon {
                &mut self.rows
            } else {
                &mut self.terminal_rows
            };
            let u = &self.guess_inputs[k.min(horizon - 1)];
            self.problem
                .constraints(k, &self.guess_states[k], u, &mut self.knot_data, g);
            for (z, &g) in z.iter_mut().zip(g.iter()) {
                *z = barrier.primal_multiplier(g);
            }
        }
    }

    /// The plan's smallest constraint values: over the rows it can change,
    /// and over the kinematic boxes at knot 0, which the measured state
    /// fixes (see [`ReplanReport::min_plan_constraint`]). Evaluates every
    /// knot into buffers of its own: no allocation.
    fn constraint_split(&mut self) -> (f64, f64) {
        let n = self.problem.horizon();
        let ends = self.problem.layout().n_ends;
        let (states, inputs) = (self.solver.states(), self.solver.inputs());
        let (mut plan, mut measured) = (f64::INFINITY, f64::INFINITY);
        for k in 0..=n {
            let g = if k < n {
                &mut self.rows
            } else {
                &mut self.terminal_rows
            };
            if g.is_empty() {
                continue;
            }
            self.problem
                .constraints(k, &states[k], &inputs[k.min(n - 1)], &mut self.knot_data, g);
            for (i, &v) in g.iter().enumerate() {
                let fixed_by_measurement = k == 0
                    && (0..ends).any(|l| {
                        let first = constraint::end_row(l) + constraint::BOX;
                        (first..first + 6).contains(&i)
                    });
                if fixed_by_measurement {
                    measured = measured.min(v);
                } else {
                    plan = plan.min(v);
                }
            }
        }
        (plan, measured)
    }

    fn check_measured_state(&self, x: &[f64]) -> Result<(), PlannerError> {
        let nx = self.problem.layout().nx();
        if x.len() != nx {
            return Err(PlannerError::StateSize {
                expected: nx,
                got: x.len(),
            });
        }
        if let Some(entry) = x.iter().position(|v| !v.is_finite()) {
            return Err(PlannerError::NonFiniteState {
                entry,
                value: x[entry],
            });
        }
        self.problem
            .check_initial_state(x)
            .map_err(PlannerError::InvalidState)
    }

    /// States `x_0 … x_N` of the current plan (`x_0` the measured state).
    pub fn states(&self) -> &[DVector<f64>] {
        self.solver.states()
    }

    /// Inputs `u_0 … u_{N−1}` of the current plan.
    pub fn inputs(&self) -> &[DVector<f64>] {
        self.solver.inputs()
    }

    /// The input to apply now: `u_0` of the plan (its `x_0` is the measured
    /// state, so the feedback term is zero at the start of the interval).
    pub fn input_now(&self) -> &DVector<f64> {
        &self.solver.inputs()[0]
    }

    /// Feedback gains `K_0 … K_{N−1}` (`nu × ndx`) of the last backward pass.
    pub fn feedback(&self) -> &[DMatrix<f64>] {
        self.solver.feedback()
    }

    /// Feedforward terms `k_0 … k_{N−1}` of the last backward pass.
    pub fn feedforward(&self) -> &[DVector<f64>] {
        self.solver.feedforward()
    }

    /// The local policy at knot `knot < N`: `out = u_k + K_k (x ⊖ x_k)` for
    /// a state `x` near the plan's `x_k` (e.g. measured between replans).
    /// Allocation-free.
    pub fn policy_input(&mut self, knot: usize, x: &DVector<f64>, out: &mut DVector<f64>) {
        self.problem
            .difference(&self.solver.states()[knot], x, &mut self.tangent);
        out.copy_from(&self.solver.inputs()[knot]);
        out.gemv(1.0, &self.solver.feedback()[knot], &self.tangent, 1.0);
    }

    /// The problem of the current window.
    pub fn problem(&self) -> &SbcdProblem {
        &self.problem
    }

    /// Contact rows of the current window (row 0 is the interval starting now).
    pub fn contacts(&self) -> &ContactSequence {
        &self.problem.definition().contacts
    }

    /// The reference the window slides along.
    pub fn reference(&self) -> &UnboundedReference {
        &self.reference
    }

    /// Global index `j_0` of the window's first interval.
    pub fn first_interval(&self) -> usize {
        self.first_interval
    }

    /// The report of the last (re)plan.
    pub fn last_report(&self) -> Option<&ReplanReport> {
        self.report.as_ref()
    }

    /// The settings in force.
    pub fn settings(&self) -> &PlannerSettings {
        &self.settings
    }

    /// Replaces the settings (the thread pool is rebuilt, which allocates,
    /// when the thread count changes).
    pub fn set_settings(&mut self, settings: PlannerSettings) -> Result<(), PlannerError> {
        settings.validate()?;
        let base = self.problem.solver_settings();
        let (warm, cold) = solver_settings(&base, &settings);
        self.solver.set_settings(warm)?;
        self.settings = settings;
        self.warm = warm;
        self.cold = cold;
        Ok(())
    }
}

/// Warm and cold solver settings from the problem's and the planner's.
fn solver_settings(base: &Settings, settings: &PlannerSettings) -> (Settings, Settings) {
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
