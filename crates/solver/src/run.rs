//! One solve: the iteration loop, with the solve's running state in one
//! struct (barrier, regularisation, merit weight, current figures) and the
//! iteration split into linearisation, backward pass, stopping test,
//! barrier stages and line search.

use std::ops::ControlFlow;
use std::time::Instant;

use crate::barrier::{StageBarrier, StepLengths};
use crate::knot::{BarrierCurvature, Order};
use crate::observer::{IterationInfo, IterationTimes, Observer, ObserverAction};
use crate::problem::Problem;
use crate::riccati::{BackwardFailure, Model};
use crate::settings::{ForwardPass, Settings};
use crate::solver::{Solver, seconds_since};
use crate::status::{SolveReport, Status};
use crate::trial::Evaluation;

/// Accepted steps at least this long lower the regularisation.
const STEP_LOWERS_REGULARIZATION: f64 = 0.5;
/// Accepted steps at most this long raise it (the model is poor).
const STEP_RAISES_REGULARIZATION: f64 = 0.01;
/// Accepted steps whose actual merit decrease is below this share of the
/// predicted one raise it too (the trust-region ratio test, Nocedal &
/// Wright Algorithm 4.1): else a step the model overrates is cut to the
/// same short length iteration after iteration.
const DECREASE_SHARE_RAISES_REGULARIZATION: f64 = 0.25;
/// An accepted step whose actual merit decrease is at least this share of
/// the predicted one is very successful (the ratio test's expansion
/// threshold): the next line search starts at the full step whatever
/// [`Settings::step_growth`] says, which keeps Newton's quadratic
/// convergence near a solution.
const VERY_SUCCESSFUL_DECREASE_SHARE: f64 = 0.75;
/// Share of the gap reduction that the merit weight must leave as predicted
/// merit decrease (Nocedal & Wright, eq. 18.36, ρ).
const MERIT_WEIGHT_MARGIN: f64 = 0.1;

/// The running state of one solve.
struct SolveState {
    settings: Settings,
    start: Instant,
    /// The barrier in force (its weight and thresholds).
    barrier: StageBarrier,
    /// The barrier stage in force (0: the first).
    stage: usize,
    /// The step accepted since the last linearisation, with the barrier it
    /// was computed under: the multipliers follow it at the next one.
    dual_step: Option<(StageBarrier, StepLengths)>,
    /// Whether the multipliers have been set in this solve.
    multipliers_set: bool,
    regularization: f64,
    gap_weight: f64,
    current: Evaluation,
    info: IterationInfo,
    totals: IterationTimes,
    iterations: usize,
    need_linearize: bool,
    /// The last accepted step, where the next line search may start.
    last_alpha: f64,
    last_step_very_successful: bool,
    /// Steps accepted so far.
    steps: usize,
    /// The last iteration ended with a full, very successful step at the
    /// last barrier stage, from an unregularised backward pass: its
    /// factorisation may test the new point ([`Settings::chord_stopping_test`]).
    chord_ready: bool,
}

/// What an iteration asks of the loop once its times are booked.
struct IterationEnd {
    /// Show the iteration to the observer.
    observe: bool,
    /// End the solve with this status.
    status: Option<Status>,
}

impl IterationEnd {
    const CONTINUE: Self = Self {
        observe: true,
        status: None,
    };

    fn finish(status: Status) -> Self {
        Self {
            observe: true,
            status: Some(status),
        }
    }

    fn abort(status: Status) -> Self {
        Self {
            observe: false,
            status: Some(status),
        }
    }
}

impl SolveState {
    /// The state at the start of a solve; a problem without rows, and a
    /// warm start (multipliers given), start at the last barrier stage (the
    /// stages would change nothing, or have been passed already).
    fn new(settings: Settings, start: Instant, has_rows: bool, warm: bool) -> Self {
        let b = &settings.barrier;
        // The last stage's index only says that the late rows are in.
        let (rows, stage) = if has_rows && !warm {
            (b.initial(), 0)
        } else {
            (b.last(), b.late_rows_stage)
        };
        let barrier = b.stage(stage, rows);
        Self {
            settings,
            start,
            barrier,
            stage,
            dual_step: None,
            multipliers_set: warm,
            regularization: settings.regularization_initial,
            gap_weight: settings.gap_merit_weight,
            current: Evaluation::NAN,
            info: IterationInfo {
                regularization: settings.regularization_initial,
                barrier_weight: barrier.rows.weight,
                ..IterationInfo::default()
            },
            totals: IterationTimes::default(),
            iterations: 0,
            need_linearize: true,
            last_alpha: 1.0,
            last_step_very_successful: true,
            steps: 0,
            chord_ready: false,
        }
    }

    /// The cost `J` the mode reports: the problem's alone in the
    /// interior-point mode, with the barrier terms in the fixed mode.
    fn reported_cost(&self, e: &Evaluation) -> f64 {
        if self.settings.barrier.is_interior_point() {
            e.problem_cost
        } else {
            e.penalized_cost()
        }
    }

    /// Copies the current figures into the iteration's record.
    fn fill_info(&mut self) {
        let e = self.current;
        let cost = self.reported_cost(&e);
        let info = &mut self.info;
        info.cost = cost;
        info.problem_cost = e.problem_cost;
        info.barrier_cost = e.barrier_cost;
        info.merit = e.merit(self.gap_weight);
        info.max_gap = e.max_gap;
        info.min_constraint = e.min_constraint;
        info.barrier_weight = self.barrier.rows.weight;
    }

    /// Starts the iteration's record from the model its stopping test read.
    fn record_model(&mut self, model: &Model) {
        self.info = IterationInfo {
            iteration: self.iterations,
            regularization: self.regularization,
            feedforward_norm: model.feedforward_norm,
            expected_decrease: model.full_step_decrease(),
            ..IterationInfo::default()
        };
        self.fill_info();
    }

    /// How this solve's linearisation curves the barrier.
    fn curvature(&self) -> BarrierCurvature {
        if !self.settings.barrier.is_interior_point() {
            return BarrierCurvature::GaussNewton;
        }
        BarrierCurvature::PrimalDual {
            step: if self.multipliers_set {
                // A stage change without a step keeps the multipliers.
                Some(self.dual_step.unwrap_or((self.barrier, StepLengths::NONE)))
            } else {
                None
            },
        }
    }

    fn raise_regularization(&mut self) {
        let s = &self.settings;
        self.regularization = if self.regularization > 0.0 {
            self.regularization * s.regularization_factor
        } else {
            s.regularization_min
        };
    }

    /// The barrier stage after the one in force, `None` at the last.
    fn next_stage(&self) -> Option<StageBarrier> {
        let b = &self.settings.barrier;
        let next = b.next_stage(&self.barrier.rows)?;
        Some(b.stage(self.stage + 1, next))
    }

    /// Whether the barrier stage in force is solved well enough to lower
    /// the weight, after a predicted full-step decrease `decrease` at gaps
    /// `max_gap` (see [`crate::BarrierSettings`]).
    fn stage_solved(&self, decrease: f64, max_gap: f64) -> bool {
        let s = &self.settings;
        let tolerance = s.barrier.stage_tolerance * self.barrier.rows.weight;
        decrease.abs() <= tolerance && max_gap <= s.gap_tolerance.max(tolerance)
    }

    /// Whether the final problem is solved: no decrease predicted (or a
    /// tiny feedforward) and every gap closed.
    fn solved(&self, model: &Model) -> bool {
        let s = &self.settings;
        (model.full_step_decrease().abs() <= s.decrease_tolerance
            || model.feedforward_norm <= s.feedforward_tolerance)
            && self.current.max_gap <= s.gap_tolerance
    }

    fn finish(&self, status: Status) -> SolveReport {
        let e = &self.current;
        SolveReport {
            status,
            iterations: self.iterations,
            cost: self.reported_cost(e),
            problem_cost: e.problem_cost,
            barrier_cost: e.barrier_cost,
            merit: e.merit(self.gap_weight),
            max_gap: e.max_gap,
            min_constraint: e.min_constraint,
            barrier_weight: self.barrier.rows.weight,
            solve_time_s: seconds_since(self.start),
            times: self.totals,
            backward_passes: 0,
            trials: 0,
            last: self.info,
        }
    }
}

impl<P: Problem> Solver<P> {
    /// Runs one solve from the iterate in the workspace; `warm`: from the
    /// multipliers in the workspace, at the last barrier stage.
    pub(crate) fn run(
        &mut self,
        problem: &P,
        observer: &mut impl Observer,
        start: Instant,
        warm: bool,
    ) -> SolveReport {
        let has_rows = self.ws.num_constraints.iter().any(|&nc| nc > 0);
        let mut st = SolveState::new(self.settings, start, has_rows, warm);
        let t = Instant::now();
        let first = self.evaluate_current(problem, &st.barrier);
        st.totals.forward_s += seconds_since(t);
        match first {
            Ok(e) => st.current = e,
            Err(knot) => return st.finish(Status::NonFinite { knot }),
        }
        if warm {
            // The given multipliers hold at the guess: the first
            // linearisation takes them as a step of length zero from here.
            for kw in &mut self.ws.knots {
                kw.linearized_g.copy_from(&kw.g);
            }
        }
        st.fill_info();
        if self.observe(observer, &st.info) == ObserverAction::Stop {
            return st.finish(Status::StoppedByObserver);
        }
        loop {
            if let ControlFlow::Break(status) = self.iterate(problem, observer, &mut st) {
                return st.finish(status);
            }
        }
    }

    /// One iteration, its times booked and the observer called.
    fn iterate(
        &mut self,
        problem: &P,
        observer: &mut impl Observer,
        st: &mut SolveState,
    ) -> ControlFlow<Status> {
        let s = st.settings;
        if st.iterations >= s.max_iterations {
            return ControlFlow::Break(Status::IterationLimit);
        }
        if s.deadline.is_some_and(|d| st.start.elapsed() >= d) {
            return ControlFlow::Break(Status::Deadline);
        }
        st.iterations += 1;
        self.work.begin_iteration();
        let mut times = IterationTimes::default();
        let end = self.iteration(problem, st, &mut times);
        st.totals.linearize_s += times.linearize_s;
        st.totals.backward_s += times.backward_s;
        st.totals.forward_s += times.forward_s;
        st.info.times = times;
        if end.observe {
            let action = self.observe(observer, &st.info);
            if end.status.is_none() && action == ObserverAction::Stop {
                return ControlFlow::Break(Status::StoppedByObserver);
            }
        }
        match end.status {
            Some(status) => ControlFlow::Break(status),
            None => ControlFlow::Continue(()),
        }
    }

    /// Linearisation (when the iterate or the barrier changed), backward
    /// pass, stopping test, and a step or a new barrier stage.
    fn iteration(
        &mut self,
        problem: &P,
        st: &mut SolveState,
        times: &mut IterationTimes,
    ) -> IterationEnd {
        // After a full, very successful step the chord test may find the
        // new point converged from its gradients alone.
        if std::mem::take(&mut st.chord_ready) {
            if let Err(status) = self.linearize_at(problem, st, Order::First, times) {
                return IterationEnd::abort(status);
            }
            let t = Instant::now();
            let model = self.ws.chord_model();
            times.backward_s = seconds_since(t);
            if st.solved(&model) {
                st.record_model(&model);
                return IterationEnd::finish(self.final_status(st));
            }
            // Not converged: the same point again, with its curvature (the
            // multipliers stay as the first pass updated them).
            st.need_linearize = true;
        }
        if st.need_linearize
            && let Err(status) = self.linearize_at(problem, st, Order::Second, times)
        {
            return IterationEnd::abort(status);
        }
        let t = Instant::now();
        let model = self.backward_regularized(st);
        times.backward_s += seconds_since(t);
        let model = match model {
            Ok(model) => model,
            Err(status) => return IterationEnd::abort(status),
        };
        st.record_model(&model);

        match st.next_stage() {
            Some(next) if st.stage_solved(model.full_step_decrease(), st.current.max_gap) => {
                return match self.lower_barrier(problem, st, next, times) {
                    Ok(()) => IterationEnd::CONTINUE,
                    Err(status) => IterationEnd::abort(status),
                };
            }
            None if st.solved(&model) => return IterationEnd::finish(self.final_status(st)),
            _ => {}
        }
        self.step(problem, st, &model, times)
    }

    /// Linearises the iterate to `order` under the barrier in force (its
    /// time added to the iteration's).
    fn linearize_at(
        &mut self,
        problem: &P,
        st: &mut SolveState,
        order: Order,
        times: &mut IterationTimes,
    ) -> Result<(), Status> {
        let t = Instant::now();
        let linearized = self.linearize(problem, &st.barrier, st.curvature(), order);
        times.linearize_s += seconds_since(t);
        linearized.map_err(|knot| Status::NonFinite { knot })?;
        st.need_linearize = false;
        st.multipliers_set = true;
        st.dual_step = None;
        Ok(())
    }

    /// Converged, unless the interior-point solution leaves a row violated.
    fn final_status(&self, st: &SolveState) -> Status {
        let b = &st.settings.barrier;
        if b.is_interior_point() && self.min_free_constraint(&st.barrier) < -b.max_violation {
            Status::ConstraintsViolated
        } else {
            Status::Converged
        }
    }

    /// The backward pass, with the regularisation raised until `Q_uu`
    /// factorises; then the model along the full step.
    fn backward_regularized(&mut self, st: &mut SolveState) -> Result<Model, Status> {
        loop {
            self.work.backward_passes += 1;
            match self.ws.backward(st.regularization) {
                Ok(()) => return Ok(self.ws.model_along_step()),
                Err(BackwardFailure::NonFinite(knot)) => return Err(Status::NonFinite { knot }),
                Err(BackwardFailure::Factorization) => {
                    st.raise_regularization();
                    if st.regularization > st.settings.regularization_max {
                        return Err(Status::RegularizationLimit);
                    }
                }
            }
        }
    }

    /// Moves to the next barrier stage: the current iterate is re-evaluated
    /// under `next` and linearised at the next iteration (the multipliers
    /// carry over).
    fn lower_barrier(
        &mut self,
        problem: &P,
        st: &mut SolveState,
        next: StageBarrier,
        times: &mut IterationTimes,
    ) -> Result<(), Status> {
        if st.dual_step.is_none() {
            st.dual_step = Some((st.barrier, StepLengths::NONE));
        }
        st.barrier = next;
        st.stage += 1;
        let t = Instant::now();
        let e = self.evaluate_current(problem, &st.barrier);
        times.forward_s += seconds_since(t);
        st.current = e.map_err(|knot| Status::NonFinite { knot })?;
        st.need_linearize = true;
        st.fill_info();
        Ok(())
    }

    /// The line search along the step of `model`, and what follows from
    /// its outcome: the new iterate (and possibly the next barrier stage),
    /// or more regularisation.
    fn step(
        &mut self,
        problem: &P,
        st: &mut SolveState,
        model: &Model,
        times: &mut IterationTimes,
    ) -> IterationEnd {
        // The regularisation the backward pass factorised `Q_uu` with.
        let factored_with = st.regularization;
        // Merit weight large enough for the step to be a descent direction
        // of the merit (Nocedal & Wright 18.36).
        if st.current.gap_l1 > 0.0 {
            let needed = (model.slope + 0.5 * model.curvature.max(0.0))
                / ((1.0 - MERIT_WEIGHT_MARGIN) * st.current.gap_l1);
            st.gap_weight = st.gap_weight.max(needed);
        }
        st.info.merit = st.current.merit(st.gap_weight);
        let t = Instant::now();
        let accepted = self.line_search(problem, st, model);
        times.forward_s += seconds_since(t);
        let s = st.settings;
        let Some((e, alpha, predicted, actual)) = accepted else {
            st.info.step = 0.0;
            st.raise_regularization();
            if st.regularization > s.regularization_max {
                return IterationEnd::finish(Status::LineSearchFailed);
            }
            return IterationEnd::CONTINUE;
        };
        self.accept_trial();
        st.current = e;
        st.need_linearize = true;
        let lengths = StepLengths {
            primal: alpha,
            dual: if s.full_dual_step { 1.0 } else { alpha },
        };
        st.dual_step = Some((st.barrier, lengths));
        st.fill_info();
        st.info.step = alpha;
        st.info.expected_decrease = predicted;
        st.info.actual_decrease = actual;
        st.last_alpha = alpha;
        st.last_step_very_successful = actual >= VERY_SUCCESSFUL_DECREASE_SHARE * predicted;
        if alpha >= STEP_LOWERS_REGULARIZATION {
            st.regularization /= s.regularization_factor;
            if st.regularization < s.regularization_min {
                st.regularization = 0.0;
            }
        } else if alpha <= STEP_RAISES_REGULARIZATION
            || actual < DECREASE_SHARE_RAISES_REGULARIZATION * predicted
        {
            st.regularization =
                (st.regularization * s.regularization_factor).max(s.regularization_min);
        }
        // A full step that predicted little solved its stage: lower the
        // weight now rather than confirm it with another backward pass.
        let mut barrier_lowered = false;
        if alpha >= 1.0
            && st.stage_solved(model.full_step_decrease(), st.current.max_gap)
            && let Some(next) = st.next_stage()
        {
            if let Err(status) = self.lower_barrier(problem, st, next, times) {
                return IterationEnd::abort(status);
            }
            barrier_lowered = true;
        }
        // Regularised factors would understate the decrease.
        st.chord_ready = s.chord_stopping_test
            && factored_with == 0.0
            && alpha >= 1.0
            && st.last_step_very_successful
            && st.next_stage().is_none()
            && !barrier_lowered;
        st.steps += 1;
        if s.max_steps.is_some_and(|m| st.steps >= m) {
            return IterationEnd::finish(Status::StepLimit);
        }
        IterationEnd::CONTINUE
    }

    /// Backtracking on the merit from `α = 1` (or the grown last step),
    /// with second-order corrections of rejected multiple-shooting trials.
    /// Returns the accepted trial's figures, `α`, and the predicted and
    /// actual merit decreases.
    fn line_search(
        &mut self,
        problem: &P,
        st: &SolveState,
        model: &Model,
    ) -> Option<(Evaluation, f64, f64, f64)> {
        let s = &st.settings;
        let merit = st.current.merit(st.gap_weight);
        let gap_l1 = st.current.gap_l1;
        let mut alpha = match s.step_growth {
            Some(growth) if !st.last_step_very_successful => (growth * st.last_alpha).min(1.0),
            _ => 1.0,
        };
        // `None`: not computed; `Some(None)`: no row limits the step, or used.
        let mut boundary: Option<Option<f64>> = None;
        while alpha >= s.min_step {
            let predicted = -(alpha * model.slope + 0.5 * alpha * alpha * model.curvature)
                + st.gap_weight * alpha * gap_l1;
            self.work.trials += 1;
            let mut trial = self
                .ws
                .trial(problem, s.forward_pass, alpha, false, &st.barrier);
            // The rows' linear step bound, from the first trial's rows.
            if let (Some(b), true, Ok(_)) = (s.boundary_step, boundary.is_none(), &trial)
                && st.barrier.rows.weight <= b.largest_weight
            {
                boundary = Some(self.ws.boundary_step(alpha, b.fraction, &st.barrier));
            }
            let mut corrections = 0;
            while let Ok(e) = trial {
                let actual = merit - e.merit(st.gap_weight);
                if actual >= s.armijo * predicted.max(0.0) {
                    return Some((e, alpha, predicted, actual));
                }
                // Rejected with the gaps short of their linear prediction:
                // correct for the curvature of the dynamics (multiple
                // shooting only; a nonlinear rollout closes gaps exactly).
                let short = e.gap_l1 > (1.0 - alpha) * gap_l1;
                if s.forward_pass != ForwardPass::MultipleShooting
                    || corrections >= s.second_order_corrections
                    || alpha < s.second_order_correction_min_step
                    || !short
                {
                    break;
                }
                self.ws.accumulate_soc_residual(alpha, corrections == 0);
                self.ws.soc_backward();
                corrections += 1;
                self.work.trials += 1;
                trial = self
                    .ws
                    .trial(problem, s.forward_pass, alpha, true, &st.barrier);
            }
            // The boundary step once, if it is shorter than the rejected
            // step and longer than its reduction.
            let reduced = alpha * s.step_reduction;
            alpha = match boundary {
                Some(Some(b)) if b < alpha && b > reduced => {
                    boundary = Some(None);
                    b
                }
                _ => reduced,
            };
        }
        None
    }
}
