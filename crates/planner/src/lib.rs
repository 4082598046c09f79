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
//!    starts at the measured state, its duration re-optimised from there,
//!    and its warm start moves the CMP offsets by the CoM's displacement
//!    since the interval began, so that it starts with the forces the old
//!    plan had at the interval's start (the constraint rows hold there,
//!    not inside an interval);
//! 2. shifts the window by `c` ([`SbcdProblem::shift_window`]): `j_0 += c`,
//!    `c` new intervals from the reference at the back, so a walk goes on
//!    for ever;
//! 3. sets `x_0` to the measured state and re-anchors the reference time
//!    at its `t` ([`SbcdProblem::anchor_reference_time`]);
//! 4. warm-starts from the shifted plan: `x_k ← x_{k+c}`, `u_k ← u_{k+c}`,
//!    the new tail's inputs from the reference and its states as
//!    [`TailGuess`] says (the solver accepts the gaps that the measured
//!    `x_0` leaves: multiple shooting);
//! 5. solves with an iteration cap and an optional wall-clock deadline; a
//!    solve that fails (line search, regularisation limit, non-finite
//!    value) is solved once more from the same warm start with a large
//!    initial regularisation, within what is left of the deadline
//!    ([`PlannerSettings::retry_regularization`]).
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
//! [`plant`] holds a simulated robot for closed-loop runs.

pub mod plant;

use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector};
use sbcd_solver::{
    ForwardPass, NoObserver, Observer, Problem, Settings, SolveReport, Solver, SolverError, Status,
};

use sbcd_model::layout::input;
use sbcd_model::layout::point;
use sbcd_model::robot::ModelError;
use sbcd_ocp::{ContactSequence, OcpDefinition, OcpError, SbcdKnotData, SbcdProblem, constraint};
use sbcd_reference::{ReferenceError, UnboundedReference};

/// Durations within this of an interval's end count as having finished it
/// (s): a controller that measures `τ_0` after rounding still drops it.
const ELAPSED_TOLERANCE: f64 = 1e-9;

/// The default [`PlannerSettings::retry_regularization`].
pub const DEFAULT_RETRY_REGULARIZATION: f64 = 1e2;

/// Tunables of a [`Planner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSettings {
    /// Iteration cap of a warm replan (≥ 1).
    pub max_iterations: usize,
    /// Wall-clock budget of a warm replan's solve, seconds (`None`: none;
    /// else finite and > 0). Checked by the solver before each iteration.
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
    /// non-finite value) is solved once more from the same warm start with
    /// this initial regularisation of `Q_uu`, within what is left of the
    /// deadline and with its own iteration cap (`None`: no retry; else
    /// finite and > 0; capped at the solver's `regularization_max`). Large
    /// values start with short, gradient-like steps where the failed
    /// solve's Gauss-Newton steps were rejected. An observer sees both
    /// solves, the retry's iterations numbered from 0 again.
    pub retry_regularization: Option<f64>,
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
    /// (nothing dropped) keeps the plan as it is. The default: on the seed's
    /// walk a steady replan takes about 20 iterations against about 50 with
    /// [`TailGuess::Reference`], and the walk keeps going after 32 of the 36
    /// pushes of `benches/mpc_pushes.py` (0.3 m/s, lateral both ways and
    /// forward, at 12 times), against 31 of 36 (33 and 30 uncapped).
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
    /// `max_iterations` 200, no deadline, the problem's own cold iteration
    /// cap, one thread, `decrease_tolerance` 1e-6, `gap_tolerance` 1e-8,
    /// [`TailGuess::Periodic`], the problem's own forward pass.
    ///
    /// A failed replan is retried once with `retry_regularization` 1e2: on
    /// the 36 pushes of `benches/mpc_pushes.py` the walk goes on after 32
    /// of them with the retry and 28 without (1e1: 30; 1e2–1e4: 31–32),
    /// at this cap.
    ///
    /// The cap is the seed walk's: its steady replans need a median of about
    /// 20 iterations and at most about 150, and a replan cut off far from
    /// convergence (caps of 10–50) hands the plant inputs that make the
    /// robot fall within a few intervals. The replan right after a push
    /// often needs hundreds; at this cap the walk goes on after 32 of the
    /// 36 pushes of `benches/mpc_pushes.py`, with no cap 33.
    fn default() -> Self {
        Self {
            max_iterations: 200,
            deadline_s: None,
            cold_max_iterations: None,
            threads: 1,
            decrease_tolerance: 1e-6,
            gap_tolerance: 1e-8,
            tail: TailGuess::Periodic,
            forward_pass: None,
            retry_regularization: Some(DEFAULT_RETRY_REGULARIZATION),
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
        for (field, value) in [
            ("deadline_s", self.deadline_s),
            ("retry_regularization", self.retry_regularization),
        ] {
            if let Some(v) = value
                && !(v.is_finite() && v > 0.0)
            {
                return Err(PlannerError::invalid(field, v, "must be finite and > 0"));
            }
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
    /// Solver iterations (backward passes), including a confirming one, and
    /// those of a retry.
    pub iterations: usize,
    /// Whether the first solve failed and was retried
    /// ([`PlannerSettings::retry_regularization`]); `status` is the retry's.
    pub retried: bool,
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
        self.problem.anchor_reference_time(t0);
        let d = self.problem.definition();
        for (g, r) in self.guess_states.iter_mut().zip(&d.reference_states) {
            g.copy_from(r);
        }
        self.guess_states[0].copy_from(&d.initial_state);
        for (g, r) in self.guess_inputs.iter_mut().zip(&d.reference_inputs) {
            g.copy_from(r);
        }
        let solve = self.solve_guess_with(self.cold, observer)?;
        self.has_plan = true;
        let (min_plan_constraint, min_measured_constraint) = self.constraint_split();
        let report = ReplanReport {
            status: solve.status,
            iterations: solve.iterations,
            retried: false,
            latency_s: start.elapsed().as_secs_f64(),
            solve_time_s: solve.solve_time_s,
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
        let remainder = remainder.max(0.0);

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

        // 5. Solve within the budget, and once more if that failed.
        let mut solve = self.solver.solve(
            &self.problem,
            &self.guess_states,
            &self.guess_inputs,
            observer,
        )?;
        let (mut iterations, mut solve_time_s, mut retried) =
            (solve.iterations, solve.solve_time_s, false);
        let failed = matches!(
            solve.status,
            Status::LineSearchFailed | Status::RegularizationLimit | Status::NonFinite { .. }
        );
        let time_left = self
            .warm
            .deadline
            .map(|d| d.saturating_sub(start.elapsed()));
        if let Some(regularization) = self.settings.retry_regularization
            && failed
            && time_left.is_none_or(|t| !t.is_zero())
        {
            let retry = Settings {
                regularization_initial: regularization.min(self.warm.regularization_max),
                deadline: time_left,
                ..self.warm
            };
            solve = self.solve_guess_with(retry, observer)?;
            iterations += solve.iterations;
            solve_time_s += solve.solve_time_s;
            retried = true;
        }
        self.has_plan = true;
        let (min_plan_constraint, min_measured_constraint) = self.constraint_split();
        let report = ReplanReport {
            status: solve.status,
            iterations,
            retried,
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

    /// Solves from the guess with `settings` instead of the warm ones, which
    /// are restored after.
    fn solve_guess_with(
        &mut self,
        settings: Settings,
        observer: &mut impl Observer,
    ) -> Result<SolveReport, PlannerError> {
        self.solver.set_settings(settings)?;
        let result = self.solver.solve(
            &self.problem,
            &self.guess_states,
            &self.guess_inputs,
            observer,
        );
        self.solver.set_settings(self.warm)?;
        Ok(result?)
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
    let warm = Settings {
        max_iterations: settings.max_iterations,
        deadline: settings.deadline_s.map(Duration::from_secs_f64),
        threads: settings.threads,
        decrease_tolerance: settings.decrease_tolerance,
        gap_tolerance: settings.gap_tolerance,
        forward_pass: settings.forward_pass.unwrap_or(base.forward_pass),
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
