//! The solver: Gauss-Newton multiple-shooting iLQR (FDDP-style) with relaxed
//! log barriers, adaptive regularisation and a merit line search. The maths
//! is in the crate documentation; the iteration itself is in `run`.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use crate::barrier::StageBarrier;
use crate::knot::{BarrierCurvature, Order, all_finite, evaluate_knot, linearize_knot};
use crate::observer::{IterationInfo, Observer, ObserverAction, Rollout};
use crate::parallel::{KnotParallelism, Phase};
use crate::problem::Problem;
use crate::settings::Settings;
use crate::status::{SolveReport, SolverError};
use crate::trial::Evaluation;
use crate::workspace::{LinearizeScratch, Workspace};

/// A constrained iLQR solver for problems of type `P` and one set of sizes.
///
/// [`Solver::new`] allocates every buffer once; [`Solver::solve`] can then be
/// called any number of times, with new problem instances of the same sizes
/// (horizon, state, tangent and input sizes, constraint rows per knot),
/// without allocating (with `threads > 1`, a solve that enters the pool
/// allocates one small block in 63; iterations never allocate: the
/// knot-parallel phases split with `join`, whose jobs live on the stack).
pub struct Solver<P: Problem> {
    pub(crate) settings: Settings,
    pub(crate) ws: Workspace<P::KnotData>,
    pub(crate) parallel: KnotParallelism,
    report: Option<SolveReport>,
    pub(crate) work: WorkCounts,
}

/// A quadratic model of the cost-to-go at one knot ([`Solver::value_function`]).
#[derive(Debug, Clone, Copy)]
pub struct ValueFunction<'a> {
    /// The state `x̄` the model is taken about (the last linearisation point).
    pub point: &'a DVector<f64>,
    /// `V_x` at `x̄` (tangent, `ndx`).
    pub gradient: &'a DVector<f64>,
    /// `V_xx` (`ndx × ndx`, symmetric).
    pub hessian: &'a DMatrix<f64>,
}

/// Backward passes and trial points of the current solve, and their values
/// when the current iteration began.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct WorkCounts {
    pub backward_passes: usize,
    pub trials: usize,
    backward_passes_before: usize,
    trials_before: usize,
}

impl WorkCounts {
    pub fn begin_iteration(&mut self) {
        self.backward_passes_before = self.backward_passes;
        self.trials_before = self.trials;
    }

    /// `info` with this iteration's counts.
    pub fn fill(&self, info: &IterationInfo) -> IterationInfo {
        IterationInfo {
            backward_passes: self.backward_passes - self.backward_passes_before,
            trials: self.trials - self.trials_before,
            ..*info
        }
    }
}

/// Checks the problem's sizes: a horizon and a state of at least one.
pub(crate) fn check_problem<P: Problem>(problem: &P) -> Result<(), SolverError> {
    let bad = |what, value| SolverError::InvalidProblem {
        what,
        value,
        requirement: "at least 1",
    };
    if problem.horizon() == 0 {
        return Err(bad("horizon", 0));
    }
    if problem.state_size() == 0 {
        return Err(bad("state_size", 0));
    }
    if problem.tangent_size() == 0 {
        return Err(bad("tangent_size", 0));
    }
    (0..=problem.horizon()).try_for_each(|knot| {
        check_mirrored_rows(problem, knot)?;
        check_compact_rows(problem, knot)
    })
}

/// Checks that knot `knot`'s compact rows ([`Problem::compact_rows`]) are
/// increasing, within its rows and none a mirrored pair's upper row, and
/// their columns increasing and within `G`'s.
fn check_compact_rows<P: Problem>(problem: &P, knot: usize) -> Result<(), SolverError> {
    let Some(compact) = problem.compact_rows(knot) else {
        return Ok(());
    };
    let (nc, n) = (
        problem.num_constraints(knot),
        problem.tangent_size() + problem.input_size(),
    );
    let increasing_below = |v: &[usize], end: usize| {
        v.windows(2).all(|w| w[0] < w[1]) && v.last().is_none_or(|&last| last < end)
    };
    let upper = |r: usize| {
        problem
            .mirrored_rows(knot)
            .iter()
            .any(|p| (p.first + p.count..p.first + 2 * p.count).contains(&r))
    };
    let bad = |what, value| SolverError::InvalidProblem {
        what,
        value,
        requirement: "increasing, within the knot's rows (columns of [∂g/∂x ∂g/∂u]), no row the upper row of a mirrored pair",
    };
    if !increasing_below(&compact.rows, nc) || compact.rows.iter().any(|&r| upper(r)) {
        return Err(bad("compact_rows.rows", compact.rows.len()));
    }
    if !increasing_below(&compact.columns, n) {
        return Err(bad("compact_rows.columns", compact.columns.len()));
    }
    Ok(())
}

/// Checks that knot `knot`'s mirrored row pairs ([`Problem::mirrored_rows`])
/// are in increasing order, do not overlap, and lie within its rows.
fn check_mirrored_rows<P: Problem>(problem: &P, knot: usize) -> Result<(), SolverError> {
    let nc = problem.num_constraints(knot);
    let mut next = 0;
    for pair in problem.mirrored_rows(knot) {
        if pair.count == 0 || pair.first < next || pair.first + 2 * pair.count > nc {
            return Err(SolverError::InvalidProblem {
                what: "mirrored_rows",
                value: pair.first,
                requirement: "the first of count ≥ 1 lower rows, after the last pair, with its upper rows within the knot's rows",
            });
        }
        next = pair.first + 2 * pair.count;
    }
    Ok(())
}

/// Checks that `states` (`horizon + 1` points of size `nx`) and `inputs`
/// (`horizon` vectors of size `nu`) have the problem's sizes and finite
/// entries.
pub(crate) fn check_sequences(
    states: &[DVector<f64>],
    inputs: &[DVector<f64>],
    horizon: usize,
    nx: usize,
    nu: usize,
) -> Result<(), SolverError> {
    for (what, seq, len, size) in [
        ("states", states, horizon + 1, nx),
        ("inputs", inputs, horizon, nu),
    ] {
        if seq.len() != len {
            return Err(SolverError::WrongLength {
                what,
                expected: len,
                got: seq.len(),
            });
        }
        for (knot, v) in seq.iter().enumerate() {
            if v.len() != size {
                return Err(SolverError::WrongDimension {
                    what,
                    knot,
                    expected: size,
                    got: v.len(),
                });
            }
            if let Some((entry, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(SolverError::NonFiniteInput {
                    what,
                    knot,
                    entry,
                    value,
                });
            }
        }
    }
    Ok(())
}

pub(crate) fn seconds_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

impl<P: Problem> Solver<P> {
    /// Builds a solver for problems of `problem`'s sizes: validates the
    /// settings and allocates the whole workspace (and a thread pool when
    /// `settings.threads > 1`).
    pub fn new(problem: &P, settings: Settings) -> Result<Self, SolverError> {
        settings.validate()?;
        check_problem(problem)?;
        let parallel = KnotParallelism::new(settings.threads)?;
        Ok(Self {
            settings,
            ws: Workspace::new(problem, settings.threads),
            parallel,
            report: None,
            work: WorkCounts::default(),
        })
    }

    /// The settings in force.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces the settings (validated; the thread pool is rebuilt, which
    /// allocates, when the thread count changes).
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), SolverError> {
        settings.validate()?;
        if settings.threads != self.settings.threads {
            self.parallel = KnotParallelism::new(settings.threads)?;
            let ws = &mut self.ws;
            ws.linearize_scratch =
                LinearizeScratch::per_thread(settings.threads, ws.ndx, ws.nu, &ws.num_constraints);
        }
        self.settings = settings;
        Ok(())
    }

    /// States `x_0 … x_N` of the kept iterate.
    pub fn states(&self) -> &[DVector<f64>] {
        &self.ws.states
    }

    /// Inputs `u_0 … u_{N−1}` of the kept iterate.
    pub fn inputs(&self) -> &[DVector<f64>] {
        &self.ws.inputs
    }

    /// Dynamics gaps `f(x_{k−1}, u_{k−1}) ⊖ x_k` of the kept iterate (entry 0 is zero).
    pub fn gaps(&self) -> &[DVector<f64>] {
        &self.ws.gaps
    }

    /// Feedforward terms `k_0 … k_{N−1}` of the last backward pass.
    ///
    /// After a converged solve the last backward pass ran at the kept
    /// iterate, so `u_k + α k_k + K_k (x ⊖ x_k)` is its local policy; a
    /// solve that the chord test ended ([`Settings::chord_stopping_test`])
    /// has the chord's feedforward at the kept iterate and the gains `K_k`
    /// of the iterate one step before.
    pub fn feedforward(&self) -> &[DVector<f64>] {
        &self.ws.feedforward
    }

    /// Feedback gains `K_0 … K_{N−1}` (`nu × ndx`) of the last backward pass:
    /// an MPC applies `u_k + K_k (x ⊖ x_k)` to a measured state `x`.
    pub fn feedback(&self) -> &[DMatrix<f64>] {
        &self.ws.feedback
    }

    /// The report of the last solve, if any.
    pub fn last_report(&self) -> Option<&SolveReport> {
        self.report.as_ref()
    }

    fn check_sizes(&self, problem: &P) -> Result<(), SolverError> {
        let ws = &self.ws;
        let mismatch = |what, expected, got| SolverError::ProblemMismatch {
            what,
            expected,
            got,
        };
        if problem.horizon() != ws.horizon {
            return Err(mismatch("horizon", ws.horizon, problem.horizon()));
        }
        if problem.state_size() != ws.nx {
            return Err(mismatch("state_size", ws.nx, problem.state_size()));
        }
        if problem.tangent_size() != ws.ndx {
            return Err(mismatch("tangent_size", ws.ndx, problem.tangent_size()));
        }
        if problem.input_size() != ws.nu {
            return Err(mismatch("input_size", ws.nu, problem.input_size()));
        }
        for (k, &nc) in ws.num_constraints.iter().enumerate() {
            let got = problem.num_constraints(k);
            if got != nc {
                return Err(mismatch("num_constraints", nc, got));
            }
            check_mirrored_rows(problem, k)?;
            check_compact_rows(problem, k)?;
        }
        Ok(())
    }

    /// Solves the problem from the warm start `(states, inputs)`:
    /// `states[0]` is the fixed initial state `x_0`, the rest (and `inputs`)
    /// the initial guess, which may have dynamics gaps and violate
    /// constraints. The observer sees the initial guess (iteration 0) and
    /// every iteration after it.
    ///
    /// Returns `Err` only for bad input (sizes, non-finite entries); every
    /// numerical outcome is a [`crate::Status`] in the report, and the kept iterate
    /// ([`Solver::states`], [`Solver::inputs`]) is the best one found.
    pub fn solve(
        &mut self,
        problem: &P,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        observer: &mut impl Observer,
    ) -> Result<SolveReport, SolverError> {
        self.solve_from(problem, states, inputs, None, observer)
    }

    /// [`Solver::solve`] warm-started in the barrier too: the
    /// interior-point mode starts at its last stage
    /// ([`crate::BarrierSettings::final_weight`]) with the given per-row
    /// multipliers (`multipliers[k]` has [`Problem::num_constraints`]`(k)`
    /// entries, finite and ≥ 0) instead of the whole schedule from
    /// [`crate::BarrierSettings::weight`], as a receding horizon re-solving
    /// a shifted optimum wants. The fixed mode ignores the multipliers.
    /// Allocation-free like [`Solver::solve`].
    pub fn solve_warm(
        &mut self,
        problem: &P,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        multipliers: &[DVector<f64>],
        observer: &mut impl Observer,
    ) -> Result<SolveReport, SolverError> {
        self.solve_from(problem, states, inputs, Some(multipliers), observer)
    }

    fn check_multipliers(&self, multipliers: &[DVector<f64>]) -> Result<(), SolverError> {
        let what = "multipliers";
        if multipliers.len() != self.ws.horizon + 1 {
            return Err(SolverError::WrongLength {
                what,
                expected: self.ws.horizon + 1,
                got: multipliers.len(),
            });
        }
        for (knot, (z, &nc)) in multipliers.iter().zip(&self.ws.num_constraints).enumerate() {
            if z.len() != nc {
                return Err(SolverError::WrongDimension {
                    what,
                    knot,
                    expected: nc,
                    got: z.len(),
                });
            }
            if let Some((entry, &value)) = z
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v >= 0.0))
            {
                return Err(SolverError::InvalidMultiplier { knot, entry, value });
            }
        }
        Ok(())
    }

    fn solve_from(
        &mut self,
        problem: &P,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        multipliers: Option<&[DVector<f64>]>,
        observer: &mut impl Observer,
    ) -> Result<SolveReport, SolverError> {
        let start = Instant::now();
        self.check_sizes(problem)?;
        check_sequences(states, inputs, self.ws.horizon, self.ws.nx, self.ws.nu)?;
        if let Some(z) = multipliers {
            self.check_multipliers(z)?;
            for (kw, z) in self.ws.knots.iter_mut().zip(z) {
                kw.multipliers.as_mut_slice().copy_from_slice(z.as_slice());
            }
        }
        let warm = multipliers.is_some();
        for (k, kw) in self.ws.knots.iter_mut().enumerate() {
            for (row, late) in kw.late_rows.iter_mut().enumerate() {
                *late = problem.late_constraint_row(k, row);
            }
        }
        for (dst, src) in self.ws.states.iter_mut().zip(states) {
            dst.copy_from(src);
        }
        for (dst, src) in self.ws.inputs.iter_mut().zip(inputs) {
            dst.copy_from(src);
        }
        self.work = WorkCounts::default();
        // While a phase has use for the pool, the whole solve runs on one of
        // its workers, so that the knot-parallel phases split with
        // stack-allocated `join` jobs (see `KnotParallelism::install_pool`).
        let mut report = match self.parallel.install_pool() {
            Some(pool) => {
                let (report, entry_s) = pool.run(|| self.run(problem, observer, start, warm));
                self.parallel.record_entry(entry_s);
                report
            }
            None => self.run(problem, observer, start, warm),
        };
        report.backward_passes = self.work.backward_passes;
        report.trials = self.work.trials;
        report.last = self.work.fill(&report.last);
        self.report = Some(report);
        Ok(report)
    }

    /// Multiplier estimates `z ≥ 0` of knot `knot`'s rows at the kept
    /// iterate (interior-point mode; one per row, empty without rows): what
    /// [`Solver::solve_warm`] takes back, shifted with the window.
    pub fn multipliers(&self, knot: usize) -> &DVector<f64> {
        &self.ws.knots[knot].multipliers
    }

    /// The last backward pass's quadratic model of the cost-to-go from
    /// knot `knot` (`0 ..= N`), barrier terms included:
    /// `V(x) ≈ V_x·(x ⊖ x̄) + ½ (x ⊖ x̄)ᵀ V_xx (x ⊖ x̄)` about the point
    /// `x̄` it linearised at (a constant left out). A receding horizon can
    /// make it the terminal cost of the next window. After the chord test
    /// ended a solve, `V_x` is the chord's at the kept iterate and `V_xx`
    /// the backward pass's one step before.
    pub fn value_function(&self, knot: usize) -> ValueFunction<'_> {
        ValueFunction {
            point: &self.ws.linearized_states[knot],
            gradient: &self.ws.value_gradient[knot],
            hessian: &self.ws.vxx[knot],
        }
    }

    /// Evaluates the current iterate knot-parallel under `barrier`:
    /// transitions, gaps, costs. Returns the figures or the first knot with
    /// a non-finite value.
    pub(crate) fn evaluate_current(
        &mut self,
        problem: &P,
        barrier: &StageBarrier,
    ) -> Result<Evaluation, usize> {
        let ws = &mut self.ws;
        let n = ws.horizon;
        let states = &ws.states;
        let inputs = &ws.inputs;
        self.parallel
            .for_each_knot(Phase::Evaluate, &mut ws.knots, |k, kw| {
                let u = &inputs[k.min(n - 1)];
                kw.eval = evaluate_knot(problem, k, k == n, &states[k], u, kw, barrier);
            });
        let mut e = Evaluation::EMPTY;
        ws.gaps[0].as_mut_slice().fill(0.0);
        for k in 0..=n {
            let kw = &ws.knots[k];
            if e.add_knot(&kw.eval).is_err() {
                return Err(k);
            }
            if k < n {
                problem.difference(&ws.states[k + 1], &kw.x_next, &mut ws.gaps[k + 1]);
                let gap = &ws.gaps[k + 1];
                if !all_finite(gap.as_slice()) {
                    return Err(k + 1);
                }
                e.max_gap = e.max_gap.max(gap.amax());
                e.gap_l1 += gap.lp_norm(1);
            }
        }
        Ok(e)
    }

    /// Linearises every knot (knot-parallel) under `barrier`, with the
    /// barrier curvature `mode`. Returns the first knot with a non-finite
    /// derivative.
    pub(crate) fn linearize(
        &mut self,
        problem: &P,
        barrier: &StageBarrier,
        mode: BarrierCurvature,
        order: Order,
    ) -> Result<(), usize> {
        let ws = &mut self.ws;
        let n = ws.horizon;
        for (kept, x) in ws.linearized_states.iter_mut().zip(&ws.states) {
            kept.as_mut_slice().copy_from_slice(x.as_slice());
        }
        let states = &ws.states;
        let inputs = &ws.inputs;
        self.parallel.for_each_knot_with(
            Phase::Linearize,
            &mut ws.knots,
            &ws.linearize_scratch,
            |k, kw, scratch| {
                let u = &inputs[k.min(n - 1)];
                kw.eval.finite = linearize_knot(
                    problem,
                    k,
                    k == n,
                    &states[k],
                    u,
                    kw,
                    scratch,
                    barrier,
                    mode,
                    order,
                );
            },
        );
        match ws.knots.iter().position(|kw| !kw.eval.finite) {
            Some(k) => Err(k),
            None => Ok(()),
        }
    }

    /// The smallest row value at the last linearisation point, leaving out
    /// the rows of knot 0 that no input moves (the fixed initial state sets
    /// them) and late rows not yet in under `barrier`.
    pub(crate) fn min_free_constraint(&self, barrier: &StageBarrier) -> f64 {
        let mut min = f64::INFINITY;
        for (k, kw) in self.ws.knots.iter().enumerate() {
            for (i, &g) in kw.linearized_g.iter().enumerate() {
                let counted = barrier.of_row(kw.late_rows[i]).is_some();
                if counted && !(k == 0 && kw.fixed_rows[i]) {
                    min = min.min(g);
                }
            }
        }
        min
    }

    /// Hands `info` and read access to the current iterate to the observer.
    pub(crate) fn observe(
        &self,
        observer: &mut impl Observer,
        info: &IterationInfo,
    ) -> ObserverAction {
        observer.observe(
            &self.work.fill(info),
            Rollout {
                states: &self.ws.states,
                inputs: &self.ws.inputs,
            },
        )
    }

    /// Makes the trial iterate the current one.
    pub(crate) fn accept_trial(&mut self) {
        let ws = &mut self.ws;
        std::mem::swap(&mut ws.states, &mut ws.trial_states);
        std::mem::swap(&mut ws.inputs, &mut ws.trial_inputs);
        std::mem::swap(&mut ws.gaps, &mut ws.trial_gaps);
    }
}
