//! The [`Planner`]: a window, its solver and the last plan, replanned in
//! five steps (the crate documentation lists them).

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use sbcd_solver::{NoObserver, Observer, Problem, Settings, SolveReport, Solver, Status};

use sbcd_model::layout::input;
use sbcd_model::layout::{point, tangent};
use sbcd_ocp::{
    ContactSequence, OcpDefinition, SHORTEST_REMAINDER, SbcdKnotData, SbcdProblem, constraint,
};
use sbcd_reference::UnboundedReference;

use crate::cold::{self, GuessSolve, Solvers};
use crate::settings::{problem_settings, solver_settings};
use crate::{PlannerError, PlannerSettings, ReplanBarrier, ReplanReport, TailGuess, TerminalCost};

/// A tick within this of an interval's end finishes it (s): a remainder
/// cannot be shorter ([`SHORTEST_REMAINDER`]), and a controller that
/// measures `τ_0` after rounding still drops it.
const ELAPSED_TOLERANCE: f64 = SHORTEST_REMAINDER;

/// The largest departure (tangent entries, m, rad, m/s, …) of the
/// feedback rollout of a steady tick from the last plan: an undisturbed
/// tick departs by about 1e-5 (the model's discretisation).
const ROLLOUT_DEVIATION: f64 = 1e-3;

/// Where a retry of a failed replan starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RetryGuess {
    /// The warm start of the failed solve.
    Plan,
    /// The window's reference from the measured state.
    Reference,
}

/// What triggered a replan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trigger {
    /// The controller's clock.
    Tick,
    /// A tick whose measured state is off the plan's prediction by more
    /// than [`PlannerSettings::disturbance_threshold`]: a tick solved to
    /// convergence (one step cannot absorb a disturbance).
    Disturbance,
    /// An event (a push the controller reports): solved to convergence,
    /// free to re-choose the running phase's input and to end it at once.
    Event,
}

/// Where the elapsed time of a replan leaves the window (step 1).
#[derive(Debug, Clone, Copy, PartialEq)]
struct PhaseAdvance {
    /// Intervals finished, dropped from the front.
    dropped: usize,
    /// Time into the new interval 0 beyond the dropped ones, measured
    /// from where the last plan's interval (`dropped` of it) began for it.
    into: f64,
    /// Seconds of the new interval 0 that have run: the phase clock.
    phase_elapsed: f64,
}

/// The solves of one replan.
#[derive(Debug, Clone, Copy)]
struct SolveOutcome {
    iterations: usize,
    solve_time_s: f64,
    retried: bool,
    from_reference: bool,
    /// The last solve's report: its plan stands.
    last: SolveReport,
}

/// A solve that failed outright (not just out of iterations).
fn hard_failure(status: Status) -> bool {
    matches!(
        status,
        Status::LineSearchFailed | Status::RegularizationLimit | Status::NonFinite { .. }
    )
}

/// A receding-horizon planner; see the [module documentation](crate).
pub struct Planner {
    problem: SbcdProblem,
    solver: Solver<SbcdProblem>,
    /// With [`PlannerSettings::interior_rows`], a workspace for the problem
    /// without the rows inside the intervals: the first phase of a solve
    /// from the reference ([`cold::solve_from_guess`]).
    rows_off_solver: Option<Solver<SbcdProblem>>,
    reference: UnboundedReference,
    settings: PlannerSettings,
    warm: Settings,
    cold: Settings,
    first_interval: usize,
    guess_states: Vec<DVector<f64>>,
    guess_inputs: Vec<DVector<f64>>,
    tangent: DVector<f64>,
    knot_data: SbcdKnotData,
    /// The last plan's prediction of the measured state, and scratch.
    predicted: DVector<f64>,
    predicted_next: DVector<f64>,
    predicted_input: DVector<f64>,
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
    /// Seconds of window interval 0 that have run (the phase clock).
    phase_elapsed: f64,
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
        let base = problem_settings(&problem.knot_row_settings(), &settings);
        let (warm, cold) = solver_settings(&base, &settings);
        // Every buffer below is sized for the problem with its rows.
        let rows_off_solver = if settings.interior_rows {
            let solver = Solver::new(&problem, cold)?;
            problem.set_interior_rows(true);
            Some(solver)
        } else {
            None
        };
        let solver = Solver::new(&problem, warm)?;
        let (guess_states, guess_inputs) = problem.reference_guess();
        let tangent = DVector::zeros(problem.layout().ndx());
        let knot_data = problem.create_knot_data(0);
        let rows = DVector::zeros(problem.num_constraints(0));
        let terminal_rows = DVector::zeros(problem.num_constraints(problem.horizon()));
        let multipliers = (0..=problem.horizon())
            .map(|k| DVector::zeros(problem.num_constraints(k)))
            .collect();
        let (nx, ndx, nu) = (
            problem.layout().nx(),
            problem.layout().ndx(),
            problem.layout().nu(),
        );
        Ok(Self {
            problem,
            solver,
            rows_off_solver,
            reference,
            settings,
            warm,
            cold,
            first_interval: 0,
            guess_states,
            guess_inputs,
            tangent,
            knot_data,
            predicted: DVector::zeros(nx),
            predicted_next: DVector::zeros(nx),
            predicted_input: DVector::zeros(nu),
            rows,
            terminal_rows,
            multipliers,
            terminal_offset: DVector::zeros(ndx),
            terminal_gradient: DVector::zeros(ndx),
            terminal_hessian: DMatrix::zeros(ndx, ndx),
            has_plan: false,
            phase_elapsed: 0.0,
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
        self.phase_elapsed = 0.0;
        self.problem.set_first_interval_elapsed(0.0)?;
        self.problem.clear_running_input_anchor();
        self.problem.clear_terminal_value();
        self.problem.anchor_reference_time(t0);
        self.reference_guess();
        let first = self.solve_rows_inside_last(self.cold, observer)?;
        let mut solve = first.last;
        self.has_plan = true;
        let (mut iterations, mut solve_time_s) = (first.iterations, first.solve_time_s);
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
        let outcome = SolveOutcome {
            iterations,
            solve_time_s,
            retried: false,
            from_reference: false,
            last: solve,
        };
        Ok(self.finish_report(start, outcome, 0))
    }

    /// Replans from `measured_state` (flat state, length `nx`) after
    /// `elapsed_time` seconds since the last (re)plan, on the controller's
    /// clock (a tick); see the [crate documentation](crate).
    /// Allocation-free once running.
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
        self.replan_as(measured_state, elapsed_time, Trigger::Tick, observer)
    }

    /// [`Planner::replan_with_observer`] triggered by an event (a detected
    /// push) rather than the clock: solved to convergence even in
    /// real-time-iteration mode, since one step cannot absorb a disturbance.
    pub fn replan_after_event(
        &mut self,
        measured_state: &[f64],
        elapsed_time: f64,
        observer: &mut impl Observer,
    ) -> Result<ReplanReport, PlannerError> {
        self.replan_as(measured_state, elapsed_time, Trigger::Event, observer)
    }

    fn replan_as(
        &mut self,
        measured_state: &[f64],
        elapsed_time: f64,
        trigger: Trigger,
        observer: &mut impl Observer,
    ) -> Result<ReplanReport, PlannerError> {
        let start = Instant::now();
        self.check_measured_state(measured_state)?;
        let trigger = if trigger == Trigger::Tick && self.disturbed(measured_state, elapsed_time) {
            Trigger::Disturbance
        } else {
            trigger
        };
        let advance = self.advance(elapsed_time, trigger)?;
        // The terminal value's source in the previous plan, read before the
        // shift rewrites the reference.
        let source = if self.settings.terminal == TerminalCost::ValueFunction {
            self.terminal_source(advance.dropped)
                .filter(|&src| self.capture_terminal_value(src))
        } else {
            None
        };
        self.move_window(measured_state, &advance, source)?;
        self.warm_start(measured_state, &advance, trigger);
        let warm_barrier = self.settings.barrier == ReplanBarrier::WarmInteriorPoint;
        if warm_barrier {
            self.warm_multipliers(advance.dropped);
        }
        let outcome = self.solve_with_retries(trigger, warm_barrier, start, observer)?;
        self.has_plan = true;
        self.phase_elapsed = advance.phase_elapsed;
        Ok(self.finish_report(start, outcome, advance.dropped))
    }

    /// The report of a (re)plan that began at `start`, dropped `dropped`
    /// intervals and ended with `outcome`; kept as the last report.
    fn finish_report(
        &mut self,
        start: Instant,
        outcome: SolveOutcome,
        dropped: usize,
    ) -> ReplanReport {
        let (min_plan_constraint, min_measured_constraint) = self.constraint_split();
        let solve = outcome.last;
        let report = ReplanReport {
            status: solve.status,
            iterations: outcome.iterations,
            retried: outcome.retried,
            from_reference: outcome.from_reference,
            latency_s: start.elapsed().as_secs_f64(),
            solve_time_s: outcome.solve_time_s,
            dropped_intervals: dropped,
            first_interval: self.first_interval,
            time_into_interval_s: self.phase_elapsed,
            phase_duration_s: self.phase_elapsed + self.solver.inputs()[0][input::DURATION],
            cost: solve.cost,
            max_gap: solve.max_gap,
            min_constraint: solve.min_constraint,
            min_plan_constraint,
            min_measured_constraint,
        };
        self.report = Some(report);
        report
    }

    /// Whether the measured CoM velocity is further than
    /// [`PlannerSettings::disturbance_threshold`] from what the last plan
    /// predicts after `elapsed` seconds: a push, seen at the next tick,
    /// which the replan then solves to convergence.
    fn disturbed(&mut self, measured_state: &[f64], elapsed: f64) -> bool {
        let Some(threshold) = self.settings.disturbance_threshold else {
            return false;
        };
        if !(self.has_plan && elapsed.is_finite() && elapsed > 0.0) {
            return false;
        }
        let predicted = self.predict(elapsed);
        let gap: f64 = (0..3)
            .map(|i| {
                let e =
                    measured_state[point::COM_VELOCITY + i] - predicted[point::COM_VELOCITY + i];
                e * e
            })
            .sum();
        gap.sqrt() > threshold
    }

    /// The state the plan's model reaches `elapsed` seconds after its
    /// `x_0`, along its inputs (across interval ends). Allocation-free.
    pub fn predict(&mut self, elapsed: f64) -> &DVector<f64> {
        let (states, inputs) = (self.solver.states(), self.solver.inputs());
        self.predicted.copy_from(&states[0]);
        let (mut left, mut k) = (elapsed, 0);
        while left > 0.0 && k < inputs.len() {
            self.predicted_input.copy_from(&inputs[k]);
            let piece = left.min(self.predicted_input[input::DURATION].max(0.0));
            self.predicted_input[input::DURATION] = piece;
            self.problem.step(
                k,
                &self.predicted,
                &self.predicted_input,
                &mut self.knot_data,
                &mut self.predicted_next,
            );
            std::mem::swap(&mut self.predicted, &mut self.predicted_next);
            left -= piece;
            k += 1;
        }
        &self.predicted
    }

    /// Step 1 of a replan: which intervals `elapsed_time` finished, by the
    /// plan's own durations (`τ_0` is the remainder of the running phase),
    /// and how far into the next one it reaches. After an event (a push)
    /// in a phase that has run its shortest duration and has less than that
    /// left, the phase ends at once: the robot steps now rather than
    /// finishing a phase planned for the undisturbed motion. Fails on an
    /// elapsed time that is negative, not finite, or past the window's end.
    fn advance(&self, elapsed_time: f64, trigger: Trigger) -> Result<PhaseAdvance, PlannerError> {
        let horizon = self.problem.horizon();
        let durations: &[DVector<f64>] = if self.has_plan {
            self.solver.inputs()
        } else {
            &self.problem.definition().reference_inputs
        };
        let window: f64 = durations.iter().map(|u| u[input::DURATION].max(0.0)).sum();
        if !(elapsed_time.is_finite() && elapsed_time >= 0.0 && elapsed_time < window) {
            return Err(PlannerError::InvalidElapsedTime {
                value: elapsed_time,
                window_s: window,
            });
        }
        // An interval lasts max(τ, 0), as the plant and `predict` run it: a
        // failed solve's iterate can leave τ < 0 (its duration row relaxed),
        // and counting it as such would put the phase clock ahead of the
        // robot by |τ| in the next phase.
        let duration = |k: usize| durations[k][input::DURATION].max(0.0);
        let (mut into, mut dropped) = (elapsed_time, 0);
        while dropped < horizon && into + ELAPSED_TOLERANCE >= duration(dropped) {
            into -= duration(dropped);
            dropped += 1;
        }
        let mut into = into.max(0.0);
        let mut phase_elapsed = if dropped == 0 {
            self.phase_elapsed + into
        } else {
            into
        };
        let shortest = self.problem.definition().limits.duration[0];
        if trigger == Trigger::Event
            && dropped < horizon
            && phase_elapsed >= shortest
            && duration(dropped) - into < shortest
        {
            dropped += 1;
            (into, phase_elapsed) = (0.0, 0.0);
        }
        Ok(PhaseAdvance {
            dropped,
            into,
            phase_elapsed,
        })
    }

    /// Steps 2–3: shifts the window by the dropped intervals, sets `x_0`,
    /// the phase clock and the reference time (anchored where the running
    /// phase began), and the terminal cost. `measured_state` was checked,
    /// so this fails only for a reference naming an unknown surface, which
    /// leaves the problem as it was.
    fn move_window(
        &mut self,
        measured_state: &[f64],
        advance: &PhaseAdvance,
        source: Option<usize>,
    ) -> Result<(), PlannerError> {
        let count = advance.dropped;
        self.problem
            .shift_window(count, self.first_interval + count, &self.reference)?;
        self.problem
            .set_initial_state(measured_state)
            .map_err(PlannerError::InvalidState)?;
        self.problem
            .set_first_interval_elapsed(advance.phase_elapsed)?;
        self.first_interval += count;
        self.problem
            .anchor_reference_time(measured_state[point::TIME] - advance.phase_elapsed);
        // Without a shift the terminal knot is the same: its cost stays.
        if count > 0 && !source.is_some_and(|src| self.set_terminal_value(src - count)) {
            self.problem.clear_terminal_value();
        }
        Ok(())
    }

    /// Step 4: the warm start, the last plan advanced by the elapsed time.
    /// Its kept knots and inputs move forward by the dropped intervals;
    /// interval 0's duration is what is left of it (within its range); the
    /// held inputs make the plan from the measured state the same motion
    /// as before (the dynamics inside an interval are autonomous). The
    /// intervals appended at the back come from [`TailGuess`].
    fn warm_start(&mut self, measured_state: &[f64], advance: &PhaseAdvance, trigger: Trigger) {
        let horizon = self.problem.horizon();
        let count = advance.dropped;
        let kept = if self.has_plan { horizon - count } else { 0 };
        let d = self.problem.definition();
        let plan_inputs = self.solver.inputs();
        for k in 0..horizon {
            let source = if k < kept {
                &plan_inputs[k + count]
            } else {
                &d.reference_inputs[k]
            };
            self.guess_inputs[k].copy_from(source);
        }
        if kept > 0 && advance.into > 0.0 {
            let [lo, hi] = self.problem.duration_range(0);
            let tau = &mut self.guess_inputs[0][input::DURATION];
            *tau = (*tau - advance.into).clamp(lo, hi);
        }
        // A phase running on the last plan's input keeps it, unless an event
        // (a push) calls for a new one or the last replan failed (its input
        // is no plan to keep; a real-time iteration's one step is one). That
        // is a phase already running at the last replan, and one that began
        // since, more than the clock's tolerance ago (a tick that shifts the
        // window into it): the robot has run its input, which met the
        // phase's start rows, and the rows at `x_0` are no longer its start.
        let weight = self.settings.running_input_weight;
        let started = if count == 0 { 0.0 } else { ELAPSED_TOLERANCE };
        let running = advance.phase_elapsed > started;
        let usable = self
            .solver
            .last_report()
            .is_some_and(|r| r.status.is_converged() || r.status == Status::StepLimit);
        let steady = kept > 0 && trigger != Trigger::Event && usable;
        if steady && running && weight > 0.0 {
            let anchor = self.guess_inputs[0].as_slice();
            if self
                .problem
                .set_running_input_anchor(anchor, weight)
                .is_err()
            {
                self.problem.clear_running_input_anchor();
            }
        } else {
            self.problem.clear_running_input_anchor();
        }
        self.guess_states[0]
            .as_mut_slice()
            .copy_from_slice(measured_state);
        self.warm_start_states(count, kept);
        if steady && count == 0 && !self.roll_out_with_feedback(kept) {
            // Diverged: the advanced plan itself, as for a shifted window.
            self.warm_start_states(count, kept);
            let plan_inputs = self.solver.inputs();
            for k in 1..kept {
                self.guess_inputs[k].copy_from(&plan_inputs[k]);
            }
        }
    }

    /// Rolls the kept knots out through the model from the measured
    /// state, each kept input corrected by the last plan's feedback,
    /// `u_k + K_k (x_k ⊖ x_k^plan)`: the model's own prediction of the
    /// plan from here, with no dynamics gaps (the advanced plan's knots
    /// differ from it by the rotation sub-steps' and the moving anchors'
    /// discretisation, about 1e-5), as the plant would follow the plan's
    /// policy. Only the first `kept` knots of a window that did not shift.
    /// False, leaving the guess to be rebuilt, if the rollout leaves the plan
    /// by more than [`ROLLOUT_DEVIATION`] (a disturbance the detector let
    /// pass, which the unstable rollout would amplify) or is not finite.
    fn roll_out_with_feedback(&mut self, kept: usize) -> bool {
        let (plan_states, gains) = (self.solver.states(), self.solver.feedback());
        for k in 1..=kept {
            let guess = (
                self.guess_states.as_mut_slice(),
                self.guess_inputs.as_slice(),
            );
            Self::step_guess(&self.problem, guess, &mut self.knot_data, k);
            self.problem
                .difference(&plan_states[k], &self.guess_states[k], &mut self.tangent);
            let finite = self.guess_states[k].iter().all(|v| v.is_finite());
            if !finite || self.tangent.amax() > ROLLOUT_DEVIATION {
                return false;
            }
            if k < kept {
                self.guess_inputs[k].gemv(1.0, &gains[k], &self.tangent, 1.0);
            }
        }
        true
    }

    /// Knot `k` of a guess: the model's step from knot `k − 1` along its input.
    fn step_guess(
        problem: &SbcdProblem,
        (states, inputs): (&mut [DVector<f64>], &[DVector<f64>]),
        data: &mut SbcdKnotData,
        k: usize,
    ) {
        let (done, rest) = states.split_at_mut(k);
        problem.step(k - 1, &done[k - 1], &inputs[k - 1], data, &mut rest[0]);
    }

    /// The states of the warm start, knots 1 … N, after dropping `count`
    /// intervals of which `kept` remain.
    fn warm_start_states(&mut self, count: usize, kept: usize) {
        let horizon = self.problem.horizon();
        let d = self.problem.definition();
        let plan_states = self.solver.states();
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
                // u_k = u_{k−P} + (u_k^ref − u_{k−P}^ref), the input of the
                // interval x_k starts (the rows of knot k pair them); the
                // interval before keeps its input, its gap closed by the solve.
                self.problem.difference(
                    &d.reference_states[k - period],
                    &d.reference_states[k],
                    &mut self.tangent,
                );
                let (done, rest) = self.guess_states.split_at_mut(k);
                self.problem
                    .integrate(&done[k - period], &self.tangent, &mut rest[0]);
                rest[0][point::TIME] =
                    done[k - 1][point::TIME] + self.guess_inputs[k - 1][input::DURATION];
                if k < horizon {
                    let (earlier, later) = self.guess_inputs.split_at_mut(k);
                    let u = &mut later[0];
                    u.copy_from(&earlier[k - period]);
                    u.axpy(1.0, &d.reference_inputs[k], 1.0);
                    u.axpy(-1.0, &d.reference_inputs[k - period], 1.0);
                }
            } else if kept > 0 && self.settings.tail == TailGuess::Rollout {
                let guess = (
                    self.guess_states.as_mut_slice(),
                    self.guess_inputs.as_slice(),
                );
                Self::step_guess(&self.problem, guess, &mut self.knot_data, k);
            } else {
                // Reference positions and velocities; time consistent with
                // the previous knot, so the time row has no gap.
                let t = self.guess_states[k - 1][point::TIME]
                    + self.guess_inputs[k - 1][input::DURATION];
                self.guess_states[k].copy_from(&d.reference_states[k]);
                self.guess_states[k][point::TIME] = t;
            }
        }
    }

    /// Step 5: solves within the budget; a solve that failed is solved once
    /// more from the same warm start with the problem's own barrier
    /// schedule and forward pass, and if that fails too, from the window's
    /// reference ([`PlannerSettings::retry_regularization`],
    /// [`PlannerSettings::reference_retry`]).
    fn solve_with_retries(
        &mut self,
        trigger: Trigger,
        warm_barrier: bool,
        start: Instant,
        observer: &mut impl Observer,
    ) -> Result<SolveOutcome, PlannerError> {
        let first = match trigger {
            Trigger::Tick => self.warm,
            // One step cannot absorb a disturbance: converge.
            Trigger::Disturbance | Trigger::Event => Settings {
                max_steps: None,
                ..self.warm
            },
        };
        let base = self.problem_settings();
        let robust = Settings {
            barrier: base.barrier,
            forward_pass: base.forward_pass,
            full_dual_step: false,
            max_steps: first.max_steps,
            ..self.warm
        };
        let solved = GuessSolve::one(self.solve_guess_with(first, warm_barrier, observer)?);
        let mut solve = solved.last;
        let mut outcome = SolveOutcome {
            iterations: solved.iterations,
            solve_time_s: solved.solve_time_s,
            retried: false,
            from_reference: false,
            last: solve,
        };
        let failed = hard_failure(solve.status)
            || (solve.status == Status::IterationLimit && robust != self.warm);
        let Some(regularization) = self.settings.retry_regularization.filter(|_| failed) else {
            return Ok(outcome);
        };
        // The retries solve the phase's remainder freely.
        self.problem.clear_running_input_anchor();
        let retry = Settings {
            regularization_initial: regularization.min(self.warm.regularization_max),
            ..robust
        };
        let budget = self.warm.deadline;
        // The warm start again, then the reference (which a push can leave
        // closer to the new optimum than the plan it disturbed).
        for guess in [RetryGuess::Plan, RetryGuess::Reference] {
            let deadline = budget.map(|d| d.saturating_sub(start.elapsed()));
            let reference_allowed = self.settings.reference_retry
                && (hard_failure(solve.status) || solve.status == Status::IterationLimit);
            if deadline.is_some_and(|t| t.is_zero())
                || (guess == RetryGuess::Reference && !reference_allowed)
            {
                break;
            }
            let settings = Settings { deadline, ..retry };
            let solved = if guess == RetryGuess::Reference {
                self.reference_guess();
                outcome.from_reference = true;
                self.solve_rows_inside_last(settings, observer)?
            } else {
                GuessSolve::one(self.solve_guess_with(settings, false, observer)?)
            };
            solve = solved.last;
            outcome.iterations += solved.iterations;
            outcome.solve_time_s += solved.solve_time_s;
            outcome.retried = true;
            outcome.last = solve;
        }
        Ok(outcome)
    }

    /// The reference as the guess: its states (their times anchored) and
    /// inputs, `x_0` the problem's initial state, and interval 0's duration
    /// what the reference leaves of the running phase (within its range).
    fn reference_guess(&mut self) {
        let d = self.problem.definition();
        for (g, r) in self.guess_states.iter_mut().zip(&d.reference_states) {
            g.copy_from(r);
        }
        self.guess_states[0].copy_from(&d.initial_state);
        for (g, r) in self.guess_inputs.iter_mut().zip(&d.reference_inputs) {
            g.copy_from(r);
        }
        let [lo, hi] = self.problem.duration_range(0);
        let tau = &mut self.guess_inputs[0][input::DURATION];
        *tau = (*tau - self.problem.first_interval_elapsed()).clamp(lo, hi);
    }

    /// The problem's solver settings as the planner solves it
    /// ([`PlannerSettings::interior_rows`] scales the barrier threshold).
    fn problem_settings(&self) -> Settings {
        problem_settings(&self.problem.knot_row_settings(), &self.settings)
    }

    /// Solves from a guess far from holding the rows inside the intervals
    /// (the reference) with `settings`: with them on, in two phases, the
    /// rows joining last ([`cold::solve_from_guess`]).
    fn solve_rows_inside_last(
        &mut self,
        settings: Settings,
        observer: &mut impl Observer,
    ) -> Result<GuessSolve, PlannerError> {
        let rows_off_barrier = self.problem.knot_row_settings().barrier;
        let solvers = Solvers {
            main: &mut self.solver,
            rows_off: self.rows_off_solver.as_mut(),
        };
        let guess = (self.guess_states.as_slice(), self.guess_inputs.as_slice());
        Ok(cold::solve_from_guess(
            &mut self.problem,
            solvers,
            (settings, rows_off_barrier),
            guess,
            observer,
        )?)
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
        if settings.interior_rows != self.settings.interior_rows {
            return Err(PlannerError::invalid(
                "interior_rows",
                f64::from(u8::from(settings.interior_rows)),
                "is decided when the planner is built (it sizes the problem): build a new Planner",
            ));
        }
        let base = problem_settings(&self.problem.knot_row_settings(), &settings);
        let (warm, cold) = solver_settings(&base, &settings);
        self.solver.set_settings(warm)?;
        self.settings = settings;
        self.warm = warm;
        self.cold = cold;
        Ok(())
    }
}
