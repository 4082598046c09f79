//! The solver: Gauss-Newton multiple-shooting iLQR (FDDP-style) with relaxed
//! log barriers, adaptive regularisation and a merit line search. The maths
//! is in the crate documentation.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use crate::barrier::RelaxedLogBarrier;
use crate::dense::{self, Part, Shape, SparseColumns};
use crate::observer::{IterationInfo, IterationTimes, Observer, ObserverAction, Rollout};
use crate::parallel::{KnotParallelism, Phase};
use crate::problem::{KnotDerivatives, Problem};
use crate::settings::{ForwardPass, Settings};
use crate::status::{SolveReport, SolverError, Status};
use crate::workspace::{Jacobian, KnotEval, KnotWork, LinearizeScratch, Workspace};

/// Accepted steps at least this long lower the regularisation.
const STEP_LOWERS_REGULARIZATION: f64 = 0.5;
/// Accepted steps at most this long raise it (the model is poor).
const STEP_RAISES_REGULARIZATION: f64 = 0.01;
/// Accepted steps whose actual merit decrease is below this share of the
/// predicted one raise it too (the trust-region ratio test, Nocedal &
/// Wright Algorithm 4.1): else a step the model overrates by 20× is cut to
/// the same short length iteration after iteration (one walk spent 350
/// iterations at α = 1/64 so). Over 45 walk variants this removed the
/// failures at no cost in iterations; 0.05 and 0.5 did worse.
const DECREASE_SHARE_RAISES_REGULARIZATION: f64 = 0.25;
/// An accepted step whose actual merit decrease is at least this share of
/// the predicted one is very successful (the trust-region ratio test's
/// expansion threshold, Nocedal & Wright Algorithm 4.1): the model is
/// trusted and the next line search starts at the full step whatever
/// [`Settings::step_growth`] says, so that Newton's quadratic convergence
/// near a solution is kept.
const VERY_SUCCESSFUL_DECREASE_SHARE: f64 = 0.75;
/// The backward pass takes a knot's Jacobians as sparse when at most one
/// entry in this many is non-zero (both `F_x` and `F_u`): then the axpys
/// over the non-zeros beat the register-blocked dense products.
const SPARSE_SHARE: usize = 4;
/// Share of the gap reduction that the merit weight must leave as predicted
/// merit decrease (Nocedal & Wright, eq. 18.36, ρ).
const MERIT_WEIGHT_MARGIN: f64 = 0.1;

/// A constrained iLQR solver for problems of type `P` and one set of sizes.
///
/// [`Solver::new`] allocates every buffer once; [`Solver::solve`] can then be
/// called any number of times, with new problem instances of the same sizes
/// (horizon, state, tangent and input sizes, constraint rows per knot),
/// without allocating (with `threads > 1`, a solve that enters the pool
/// allocates one small block in 63; iterations never allocate: the
/// knot-parallel phases split with `join`, whose jobs live on the stack).
pub struct Solver<P: Problem> {
    settings: Settings,
    ws: Workspace<P::KnotData>,
    parallel: KnotParallelism,
    report: Option<SolveReport>,
    work: WorkCounts,
}

/// Backward passes and trial points of the current solve, and their values
/// when the current iteration began.
#[derive(Clone, Copy, Debug, Default)]
struct WorkCounts {
    backward_passes: usize,
    trials: usize,
    backward_passes_before: usize,
    trials_before: usize,
}

impl WorkCounts {
    fn begin_iteration(&mut self) {
        self.backward_passes_before = self.backward_passes;
        self.trials_before = self.trials;
    }

    /// `info` with this iteration's counts.
    fn fill(&self, info: &IterationInfo) -> IterationInfo {
        IterationInfo {
            backward_passes: self.backward_passes - self.backward_passes_before,
            trials: self.trials - self.trials_before,
            ..*info
        }
    }
}

/// The figures of one evaluated rollout.
#[derive(Clone, Copy, Debug)]
struct Evaluation {
    task_cost: f64,
    barrier_cost: f64,
    max_gap: f64,
    gap_l1: f64,
    min_constraint: f64,
}

impl Evaluation {
    fn cost(&self) -> f64 {
        self.task_cost + self.barrier_cost
    }
    fn merit(&self, gap_weight: f64) -> f64 {
        self.cost() + gap_weight * self.gap_l1
    }
}

/// The quadratic model along the search direction: the cost changes by
/// `α slope + ½ α² curvature`.
#[derive(Clone, Copy, Debug)]
struct Model {
    slope: f64,
    curvature: f64,
    feedforward_norm: f64,
}

enum BackwardFailure {
    /// `Q_uu + ρI` is not positive definite at this knot.
    Factorization,
    /// The value function became non-finite at this knot.
    NonFinite(usize),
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
    Ok(())
}

fn all_finite(v: &[f64]) -> bool {
    dense::all_finite(v)
}

fn derivatives_finite(d: &KnotDerivatives, terminal: bool) -> bool {
    let common = all_finite(d.cost_x.as_slice())
        && all_finite(d.cost_xx.as_slice())
        && all_finite(d.constraint.as_slice())
        && all_finite(d.constraint_x.as_slice());
    if terminal {
        common
    } else {
        common
            && all_finite(d.fx.as_slice())
            && all_finite(d.fu.as_slice())
            && all_finite(d.cost_u.as_slice())
            && all_finite(d.cost_uu.as_slice())
            && all_finite(d.cost_ux.as_slice())
            && all_finite(d.constraint_u.as_slice())
    }
}

/// Step (for `knot < N`), cost and barrier of one knot at `(x, u)`.
fn evaluate_knot<P: Problem>(
    problem: &P,
    knot: usize,
    terminal: bool,
    x: &DVector<f64>,
    u: &DVector<f64>,
    kw: &mut KnotWork<P::KnotData>,
    barrier: RelaxedLogBarrier,
    weight: f64,
) -> KnotEval {
    let mut finite = true;
    if !terminal {
        problem.step(knot, x, u, &mut kw.data, &mut kw.x_next);
        finite = all_finite(kw.x_next.as_slice());
    }
    let task_cost = problem.cost(knot, x, u, &mut kw.data);
    let mut barrier_cost = 0.0;
    let mut min_constraint = f64::INFINITY;
    if kw.nc > 0 {
        problem.constraints(knot, x, u, &mut kw.data, &mut kw.g);
        for &g in kw.g.iter() {
            barrier_cost += weight * barrier.value(g);
            min_constraint = min_constraint.min(g);
            // `min` ignores NaN: catch it here.
            finite &= g.is_finite();
        }
    }
    finite &= task_cost.is_finite() && barrier_cost.is_finite();
    KnotEval {
        task_cost,
        barrier_cost,
        min_constraint,
        finite,
    }
}

/// Adds a trial knot's gap to `e`; `Err` if the knot's state or gap is not finite.
fn add_trial_gap(e: &mut Evaluation, state: &DVector<f64>, gap: &DVector<f64>) -> Result<(), ()> {
    if !all_finite(state.as_slice()) || !all_finite(gap.as_slice()) {
        return Err(());
    }
    e.max_gap = e.max_gap.max(gap.amax());
    e.gap_l1 += gap.lp_norm(1);
    Ok(())
}

/// Adds the terminal knot of the trial iterate to `e`; `Err` if it is not finite.
fn add_terminal_trial<P: Problem>(
    problem: &P,
    ws: &mut Workspace<P::KnotData>,
    barrier: RelaxedLogBarrier,
    weight: f64,
    mut e: Evaluation,
) -> Result<Evaluation, ()> {
    let n = ws.horizon;
    let ev = evaluate_knot(
        problem,
        n,
        true,
        &ws.trial_states[n],
        &ws.trial_inputs[n - 1],
        &mut ws.knots[n],
        barrier,
        weight,
    );
    if !ev.finite {
        return Err(());
    }
    e.task_cost += ev.task_cost;
    e.barrier_cost += ev.barrier_cost;
    e.min_constraint = e.min_constraint.min(ev.min_constraint);
    Ok(e)
}

/// Derivatives of one knot plus the Gauss-Newton barrier terms, computed in
/// the thread's `scratch`; the knot keeps what later phases read.
#[allow(clippy::too_many_arguments)]
fn linearize_knot<P: Problem>(
    problem: &P,
    knot: usize,
    terminal: bool,
    x: &DVector<f64>,
    u: &DVector<f64>,
    kw: &mut KnotWork<P::KnotData>,
    scratch: &mut LinearizeScratch,
    barrier: RelaxedLogBarrier,
    weight: f64,
) -> bool {
    let nc = kw.nc;
    if nc == 0 {
        // Without constraint rows the knot's own buffers have the problem's
        // shape: no scratch and no copy.
        problem.linearize(knot, x, u, &mut kw.data, &mut kw.derivs);
        if !derivatives_finite(&kw.derivs, terminal) {
            return false;
        }
        kw.sparse_dynamics = !terminal
            && compress_if_sparse(
                &kw.derivs.fx,
                &kw.derivs.fu,
                &mut kw.fx_sparse,
                &mut kw.fu_sparse,
            );
        return true;
    }
    let LinearizeScratch {
        by_rows,
        barrier_slope,
        barrier_curvature,
        gx_columns,
        gu_columns,
    } = scratch;
    let rows = by_rows
        .iter_mut()
        .find(|r| r.nc == nc)
        .expect("a scratch for every row count of the horizon");
    let d = &mut rows.derivs;
    problem.linearize(knot, x, u, &mut kw.data, d);
    let ndx = d.cost_x.len();
    let nu = d.cost_u.len();
    {
        let slope = &mut barrier_slope[..nc];
        let curvature = &mut barrier_curvature[..nc];
        for i in 0..nc {
            let g = d.constraint[i];
            slope[i] = weight * barrier.first_derivative(g);
            curvature[i] = weight * barrier.second_derivative(g);
        }
        // Gauss-Newton barrier terms `∇gᵀ diag(w B′)` and `∇gᵀ diag(w B″) ∇g`
        // over the Jacobians' non-zero columns only: a constraint row
        // usually involves a few of the variables, and a row of an
        // inactive constraint none.
        let (slope, curvature) = (&*slope, &*curvature);
        let scale_columns = |g: &[f64], scaled: &mut [f64], columns: &[usize]| {
            for &j in columns {
                let (column, out) = (&g[j * nc..(j + 1) * nc], &mut scaled[j * nc..(j + 1) * nc]);
                for ((o, v), c) in out.iter_mut().zip(column).zip(curvature) {
                    *o = c * v;
                }
            }
        };
        let gx = d.constraint_x.as_slice();
        dense::nonzero_columns(gx, nc, gx_columns);
        scale_columns(gx, rows.scaled_gx.as_mut_slice(), gx_columns);
        let sgx = rows.scaled_gx.as_slice();
        for &i in gx_columns.iter() {
            d.cost_x[i] += dense::dot(&gx[i * nc..(i + 1) * nc], slope);
        }
        dense::gemm_tn_on_columns(
            d.cost_xx.as_mut_slice(),
            ndx,
            nc,
            1.0,
            gx,
            gx_columns,
            sgx,
            gx_columns,
            true,
        );
        dense::mirror_lower(d.cost_xx.as_mut_slice(), ndx);
        if !terminal {
            let gu = d.constraint_u.as_slice();
            dense::nonzero_columns(gu, nc, gu_columns);
            scale_columns(gu, rows.scaled_gu.as_mut_slice(), gu_columns);
            let sgu = rows.scaled_gu.as_slice();
            for &i in gu_columns.iter() {
                d.cost_u[i] += dense::dot(&gu[i * nc..(i + 1) * nc], slope);
            }
            dense::gemm_tn_on_columns(
                d.cost_uu.as_mut_slice(),
                nu,
                nc,
                1.0,
                gu,
                gu_columns,
                sgu,
                gu_columns,
                true,
            );
            dense::mirror_lower(d.cost_uu.as_mut_slice(), nu);
            dense::gemm_tn_on_columns(
                d.cost_ux.as_mut_slice(),
                nu,
                nc,
                1.0,
                gu,
                gu_columns,
                sgx,
                gx_columns,
                false,
            );
        }
        problem.add_constraint_curvature(knot, x, u, &mut kw.data, slope, d);
    }
    if !derivatives_finite(d, terminal) {
        return false;
    }
    // Keep what the backward pass, the model along the step and the
    // corrections read (slice copies: nalgebra's `copy_from` walks dynamic
    // matrices entry by entry).
    let kept = &mut kw.derivs;
    let copy = |to: &mut DMatrix<f64>, from: &DMatrix<f64>| {
        to.as_mut_slice().copy_from_slice(from.as_slice());
    };
    kept.cost_x
        .as_mut_slice()
        .copy_from_slice(d.cost_x.as_slice());
    copy(&mut kept.cost_xx, &d.cost_xx);
    kw.sparse_dynamics = false;
    if !terminal {
        kept.cost_u
            .as_mut_slice()
            .copy_from_slice(d.cost_u.as_slice());
        copy(&mut kept.cost_uu, &d.cost_uu);
        copy(&mut kept.cost_ux, &d.cost_ux);
        kw.sparse_dynamics = compress_if_sparse(&d.fx, &d.fu, &mut kw.fx_sparse, &mut kw.fu_sparse);
        if !kw.sparse_dynamics {
            copy(&mut kept.fx, &d.fx);
            copy(&mut kept.fu, &d.fu);
        }
    }
    true
}

/// Stores `F_x` and `F_u` without their zeros when both are mostly zero
/// (identity and zero rows of states that only integrate their inputs), for
/// every product with F until the next linearisation; returns whether it did.
fn compress_if_sparse(
    fx: &DMatrix<f64>,
    fu: &DMatrix<f64>,
    fx_sparse: &mut SparseColumns,
    fu_sparse: &mut SparseColumns,
) -> bool {
    let (ndx, nu) = (fx.nrows(), fu.ncols());
    let sparse = !dense::is_small(ndx, nu)
        && dense::at_most_nonzeros(fx.as_slice(), ndx * ndx / SPARSE_SHARE)
        && dense::at_most_nonzeros(fu.as_slice(), ndx * nu / SPARSE_SHARE);
    if sparse {
        fx_sparse.compress(fx.as_slice());
        fu_sparse.compress(fu.as_slice());
    }
    sparse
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

fn seconds_since(t: Instant) -> f64 {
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
    /// iterate, so `u_k + α k_k + K_k (x ⊖ x_k)` is its local policy.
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
    /// numerical outcome is a [`Status`] in the report, and the kept iterate
    /// ([`Solver::states`], [`Solver::inputs`]) is the best one found.
    pub fn solve(
        &mut self,
        problem: &P,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        observer: &mut impl Observer,
    ) -> Result<SolveReport, SolverError> {
        let start = Instant::now();
        self.check_sizes(problem)?;
        check_sequences(states, inputs, self.ws.horizon, self.ws.nx, self.ws.nu)?;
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
                let asked = Instant::now();
                let (report, entered_s, left) = pool.install(|| {
                    let entered_s = seconds_since(asked);
                    let report = self.run(problem, observer, start);
                    (report, entered_s, Instant::now())
                });
                self.parallel.record_entry(entered_s + seconds_since(left));
                report
            }
            None => self.run(problem, observer, start),
        };
        report.backward_passes = self.work.backward_passes;
        report.trials = self.work.trials;
        report.last = self.work.fill(&report.last);
        self.report = Some(report);
        Ok(report)
    }

    /// Evaluates the current iterate knot-parallel: transitions, gaps, costs.
    /// Returns the figures or the first knot with a non-finite value.
    fn evaluate_current(
        &mut self,
        problem: &P,
        barrier: RelaxedLogBarrier,
        weight: f64,
    ) -> Result<Evaluation, usize> {
        let ws = &mut self.ws;
        let n = ws.horizon;
        let states = &ws.states;
        let inputs = &ws.inputs;
        self.parallel
            .for_each_knot(Phase::Evaluate, &mut ws.knots, |k, kw| {
                let u = &inputs[k.min(n - 1)];
                kw.eval = evaluate_knot(problem, k, k == n, &states[k], u, kw, barrier, weight);
            });
        let mut e = Evaluation {
            task_cost: 0.0,
            barrier_cost: 0.0,
            max_gap: 0.0,
            gap_l1: 0.0,
            min_constraint: f64::INFINITY,
        };
        ws.gaps[0].as_mut_slice().fill(0.0);
        for k in 0..=n {
            let kw = &ws.knots[k];
            if !kw.eval.finite {
                return Err(k);
            }
            e.task_cost += kw.eval.task_cost;
            e.barrier_cost += kw.eval.barrier_cost;
            e.min_constraint = e.min_constraint.min(kw.eval.min_constraint);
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

    /// Linearises every knot (knot-parallel). Returns the first knot with a
    /// non-finite derivative.
    fn linearize(
        &mut self,
        problem: &P,
        barrier: RelaxedLogBarrier,
        weight: f64,
    ) -> Result<(), usize> {
        let ws = &mut self.ws;
        let n = ws.horizon;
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
                    weight,
                );
            },
        );
        match ws.knots.iter().position(|kw| !kw.eval.finite) {
            Some(k) => Err(k),
            None => Ok(()),
        }
    }

    /// The Riccati recursion with gaps, regularisation `reg` on `Q_uu`.
    fn backward(&mut self, reg: f64) -> Result<(), BackwardFailure> {
        self.work.backward_passes += 1;
        let ws = &mut self.ws;
        let n = ws.horizon;
        let (ndx, nu) = (ws.ndx, ws.nu);
        use Part::{Full, Lower};
        use Shape::Dense;
        let small = dense::is_small(ndx, nu);
        {
            let d = &ws.knots[n].derivs;
            let vxx = &mut ws.vxx[n];
            // Symmetrise: the recursion relies on V_xx = V_xxᵀ exactly.
            for j in 0..ndx {
                for i in j..ndx {
                    let s = 0.5 * (d.cost_xx[(i, j)] + d.cost_xx[(j, i)]);
                    vxx[(i, j)] = s;
                    vxx[(j, i)] = s;
                }
            }
            ws.vx[n].as_mut_slice().copy_from_slice(d.cost_x.as_slice());
            dense::gemv_acc(
                ws.vx[n].as_mut_slice(),
                1.0,
                vxx.as_slice(),
                ws.gaps[n].as_slice(),
            );
            if !all_finite(ws.vx[n].as_slice()) {
                return Err(BackwardFailure::NonFinite(n));
            }
        }
        for k in (0..n).rev() {
            let kw = &ws.knots[k];
            let d = &kw.derivs;
            let (vxx_now, vxx_rest) = ws.vxx.split_at_mut(k + 1);
            let (vx_now, vx_rest) = ws.vx.split_at_mut(k + 1);
            let vxx_next = vxx_rest[0].as_slice();
            let vx_next = vx_rest[0].as_slice();
            let (fx, fu) = (d.fx.as_slice(), d.fu.as_slice());
            // Mostly-zero F (see `linearize_knot`) runs the four F products
            // over its non-zeros: M = V'F_x and N = V'F_u as column axpys,
            // then Q_xx = MᵀF_x, Q_ux = NᵀF_x, Q_uu = NᵀF_u on the
            // transposes of M and N (V' symmetric, so Mᵀ = F_xᵀV').
            if kw.sparse_dynamics {
                let (sfx, sfu) = (&kw.fx_sparse, &kw.fu_sparse);
                let (m, nn) = (ws.vxx_fx.as_mut_slice(), ws.vxx_fu.as_mut_slice());
                m.fill(0.0);
                dense::gemm_acc_sparse_right(m, ndx, vxx_next, sfx);
                nn.fill(0.0);
                dense::gemm_acc_sparse_right(nn, ndx, vxx_next, sfu);
                // F_xᵀ and F_uᵀ are not needed here: their buffers hold Mᵀ and Nᵀ.
                let (m_t, n_t) = (ws.fx_t.as_mut_slice(), ws.fu_t.as_mut_slice());
                dense::transpose(m_t, m, ndx, ndx);
                dense::transpose(n_t, nn, ndx, nu);
                ws.qxx.as_mut_slice().copy_from_slice(d.cost_xx.as_slice());
                dense::gemm_acc_sparse_right(ws.qxx.as_mut_slice(), ndx, m_t, sfx);
                ws.qux.as_mut_slice().copy_from_slice(d.cost_ux.as_slice());
                dense::gemm_acc_sparse_right(ws.qux.as_mut_slice(), nu, n_t, sfx);
                ws.quu.as_mut_slice().copy_from_slice(d.cost_uu.as_slice());
                dense::gemm_acc_sparse_right(ws.quu.as_mut_slice(), nu, n_t, sfu);
            } else {
                // V'F (V' symmetric, so V'ᵀF = V'F): V' itself serves as its
                // own transpose for either kernel.
                let (vxx_fx, vxx_fu) = (ws.vxx_fx.as_mut_slice(), ws.vxx_fu.as_mut_slice());
                let scratch = &mut ws.gemm_scratch;
                for (c, f, cols) in [(vxx_fx, fx, ndx), (vxx_fu, fu, nu)] {
                    dense::gemm_tn_via_transpose(
                        small, c, ndx, cols, ndx, 1.0, vxx_next, vxx_next, f, 0.0, Full, Dense,
                        scratch,
                    );
                }
                // Q blocks (lower triangles of the symmetric ones) as NN products
                // with Fᵀ on explicit transposes (n² copies against n³ products).
                let (fx_t, fu_t) = (ws.fx_t.as_mut_slice(), ws.fu_t.as_mut_slice());
                if !small {
                    dense::transpose(fx_t, fx, ndx, ndx);
                    dense::transpose(fu_t, fu, ndx, nu);
                }
                let (vxx_fx, vxx_fu) = (ws.vxx_fx.as_slice(), ws.vxx_fu.as_slice());
                let (fx_t, fu_t) = (ws.fx_t.as_slice(), ws.fu_t.as_slice());
                // Q_xx = l_xx + F_xᵀ(V'F_x), Q_ux = l_ux + F_uᵀ(V'F_x), Q_uu = l_uu + F_uᵀ(V'F_u).
                #[rustfmt::skip]
                let blocks = [
                    (ws.qxx.as_mut_slice(), d.cost_xx.as_slice(), ndx, ndx, fx, fx_t, vxx_fx, Lower),
                    (ws.qux.as_mut_slice(), d.cost_ux.as_slice(), nu, ndx, fu, fu_t, vxx_fx, Full),
                    (ws.quu.as_mut_slice(), d.cost_uu.as_slice(), nu, nu, fu, fu_t, vxx_fu, Lower),
                ];
                for (q, cost, rows, cols, f, f_t, v_f, part) in blocks {
                    q.copy_from_slice(cost);
                    dense::gemm_tn_via_transpose(
                        small,
                        q,
                        rows,
                        cols,
                        ndx,
                        1.0,
                        f,
                        f_t,
                        v_f,
                        1.0,
                        part,
                        Dense,
                        &mut ws.gemm_scratch,
                    );
                }
            }
            for i in 0..nu {
                ws.quu[(i, i)] += reg;
            }
            ws.qx.as_mut_slice().copy_from_slice(d.cost_x.as_slice());
            kw.f_gemv_tn(Jacobian::State, ws.qx.as_mut_slice(), 1.0, vx_next, 1.0);
            ws.qu.as_mut_slice().copy_from_slice(d.cost_u.as_slice());
            kw.f_gemv_tn(Jacobian::Input, ws.qu.as_mut_slice(), 1.0, vx_next, 1.0);
            if !dense::cholesky_in_place(ws.quu.as_mut_slice(), nu) {
                return Err(BackwardFailure::Factorization);
            }
            let l = ws.quu.as_slice();
            // L⁻¹ (forward substitution on I), y = L⁻¹ Q_u, Y = L⁻¹ Q_ux (a
            // product with the explicit triangular L⁻¹: register-blocked,
            // where a substitution reloads and stores Y per term; tiny
            // sizes keep the substitution).
            dense::invert_lower(
                l,
                nu,
                ws.quu_factor_inverse.as_mut_slice(),
                ws.quu_factor_reciprocals.as_mut_slice(),
            );
            ws.scaled_qu
                .as_mut_slice()
                .copy_from_slice(ws.qu.as_slice());
            dense::solve_lower_in_place(l, nu, ws.scaled_qu.as_mut_slice());
            let linv = ws.quu_factor_inverse.as_slice();
            if small {
                ws.scaled_qux
                    .as_mut_slice()
                    .copy_from_slice(ws.qux.as_slice());
                dense::solve_lower_in_place(l, nu, ws.scaled_qux.as_mut_slice());
            } else {
                dense::gemm_nn(
                    ws.scaled_qux.as_mut_slice(),
                    nu,
                    nu,
                    ndx,
                    nu,
                    1.0,
                    linv,
                    nu,
                    ws.qux.as_slice(),
                    nu,
                    0.0,
                    Full,
                    Shape::Lower,
                    &mut ws.gemm_scratch,
                );
            }
            // Kept per knot for the second-order corrections.
            ws.factor_inverses[k]
                .as_mut_slice()
                .copy_from_slice(ws.quu_factor_inverse.as_slice());
            let y = ws.scaled_qu.as_slice();
            let yy = ws.scaled_qux.as_slice();
            let yy_t = ws.scaled_qux_t.as_mut_slice();
            if !small {
                dense::transpose(yy_t, yy, nu, ndx);
            }
            // V_xx = Q_xx − Q_xuQ_uu⁻¹Q_ux = Q_xx − YᵀY, V_x = Q_x − Yᵀy.
            dense::gemm_tn_via_transpose(
                small,
                ws.qxx.as_mut_slice(),
                ndx,
                ndx,
                nu,
                -1.0,
                yy,
                yy_t,
                yy,
                1.0,
                Lower,
                Dense,
                &mut ws.gemm_scratch,
            );
            // Q_xx is not needed after this: swap it in as V_xx instead of copying.
            std::mem::swap(&mut ws.qxx, &mut vxx_now[k]);
            let vxx = &mut vxx_now[k];
            dense::mirror_lower(vxx.as_mut_slice(), ndx);
            let vx = &mut vx_now[k];
            vx.as_mut_slice().copy_from_slice(ws.qx.as_slice());
            dense::gemv_tn(vx.as_mut_slice(), -1.0, yy, y, 1.0);
            // k = −L⁻ᵀy, K = −L⁻ᵀY as products with the explicit L⁻¹ (dot
            // products and register blocks vectorise; a transposed
            // substitution does not). L⁻ᵀ is upper triangular.
            let ff = &mut ws.feedforward[k];
            let fb = &mut ws.feedback[k];
            let linv_t = ws.quu_factor_inverse_t.as_mut_slice();
            if !small {
                dense::transpose(linv_t, linv, nu, nu);
            }
            dense::gemv_tn(ff.as_mut_slice(), -1.0, linv, y, 0.0);
            dense::gemm_tn_via_transpose(
                small,
                fb.as_mut_slice(),
                nu,
                ndx,
                nu,
                -1.0,
                linv,
                linv_t,
                yy,
                0.0,
                Full,
                Shape::Upper,
                &mut ws.gemm_scratch,
            );
            if k > 0 {
                dense::gemv_acc(
                    vx.as_mut_slice(),
                    1.0,
                    vxx.as_slice(),
                    ws.gaps[k].as_slice(),
                );
            }
            if !all_finite(vx.as_slice()) || !all_finite(ff.as_slice()) {
                return Err(BackwardFailure::NonFinite(k));
            }
        }
        Ok(())
    }

    /// The second-order correction's feedforward: the response of the last
    /// backward pass's affine policy to extra gaps `soc_residual` (no cost
    /// gradient), `k^s_k = −Q_uu⁻¹ F_uᵀ v_{k+1}` with
    /// `v_k = F_xᵀ v_{k+1} + K_kᵀ F_uᵀ v_{k+1} + V_xx,k r_k`, `v_N = V_xx,N r_N`.
    fn soc_backward(&mut self) {
        let ws = &mut self.ws;
        let n = ws.horizon;
        ws.soc_v.as_mut_slice().fill(0.0);
        dense::gemv_acc(
            ws.soc_v.as_mut_slice(),
            1.0,
            ws.vxx[n].as_slice(),
            ws.soc_residual[n].as_slice(),
        );
        for k in (0..n).rev() {
            let kw = &ws.knots[k];
            let v = ws.soc_v.as_slice();
            kw.f_gemv_tn(Jacobian::Input, ws.soc_qu.as_mut_slice(), 1.0, v, 0.0);
            kw.f_gemv_tn(Jacobian::State, ws.soc_qx.as_mut_slice(), 1.0, v, 0.0);
            let linv = ws.factor_inverses[k].as_slice();
            ws.soc_y.as_mut_slice().fill(0.0);
            dense::gemv_acc(ws.soc_y.as_mut_slice(), 1.0, linv, ws.soc_qu.as_slice());
            dense::gemv_tn(
                ws.soc_feedforward[k].as_mut_slice(),
                -1.0,
                linv,
                ws.soc_y.as_slice(),
                0.0,
            );
            ws.soc_v.copy_from(&ws.soc_qx);
            dense::gemv_tn(
                ws.soc_v.as_mut_slice(),
                1.0,
                ws.feedback[k].as_slice(),
                ws.soc_qu.as_slice(),
                1.0,
            );
            if k > 0 {
                dense::gemv_acc(
                    ws.soc_v.as_mut_slice(),
                    1.0,
                    ws.vxx[k].as_slice(),
                    ws.soc_residual[k].as_slice(),
                );
            }
        }
        // The correction's own step through the linearised dynamics, once,
        // so that each corrected trial only adds it:
        // δu^s_k = k^s_k + K_k δx^s_k, δx^s_{k+1} = F_x δx^s_k + F_u δu^s_k + r_{k+1}.
        ws.soc_dx[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            let kw = &ws.knots[k];
            let (done, rest) = ws.soc_dx.split_at_mut(k + 1);
            let dx = done[k].as_slice();
            let du = &mut ws.soc_du[k];
            du.copy_from(&ws.soc_feedforward[k]);
            dense::gemv_acc(du.as_mut_slice(), 1.0, ws.feedback[k].as_slice(), dx);
            let next = &mut rest[0];
            next.copy_from(&ws.soc_residual[k + 1]);
            kw.f_gemv_acc(Jacobian::State, next.as_mut_slice(), 1.0, dx);
            kw.f_gemv_acc(Jacobian::Input, next.as_mut_slice(), 1.0, du.as_slice());
        }
    }

    /// Adds the excess of the trial's gaps over the linear model's,
    /// `ĝ_k − (1 − α) g_k`, to the correction's residuals (`fresh`: set them).
    fn accumulate_soc_residual(&mut self, alpha: f64, fresh: bool) {
        let ws = &mut self.ws;
        for k in 1..=ws.horizon {
            let r = &mut ws.soc_residual[k];
            if fresh {
                r.as_mut_slice().fill(0.0);
            }
            r.axpy(1.0, &ws.trial_gaps[k], 1.0);
            r.axpy(alpha - 1.0, &ws.gaps[k], 1.0);
        }
    }

    /// Rolls the full step through the linearised dynamics and measures the
    /// quadratic cost model along it.
    fn model_along_step(&mut self) -> Model {
        let ws = &mut self.ws;
        let n = ws.horizon;
        let mut slope = 0.0;
        let mut curvature = 0.0;
        let mut feedforward_norm: f64 = 0.0;
        ws.dx.as_mut_slice().fill(0.0);
        for k in 0..n {
            let kw = &ws.knots[k];
            let d = &kw.derivs;
            let dx = ws.dx.as_slice();
            // du = k + K dx
            ws.du.copy_from(&ws.feedforward[k]);
            dense::gemv_acc(ws.du.as_mut_slice(), 1.0, ws.feedback[k].as_slice(), dx);
            feedforward_norm = feedforward_norm.max(ws.feedforward[k].amax());
            ws.step_dx[k].copy_from(&ws.dx);
            ws.step_du[k].copy_from(&ws.du);
            let du = ws.du.as_slice();
            slope += dense::dot(d.cost_x.as_slice(), dx) + dense::dot(d.cost_u.as_slice(), du);
            // dxᵀ l_xx dx + 2 duᵀ l_ux dx + duᵀ l_uu du
            ws.tmp_x.as_mut_slice().fill(0.0);
            dense::gemv_acc(ws.tmp_x.as_mut_slice(), 1.0, d.cost_xx.as_slice(), dx);
            ws.tmp_u.as_mut_slice().fill(0.0);
            dense::gemv_acc(ws.tmp_u.as_mut_slice(), 2.0, d.cost_ux.as_slice(), dx);
            dense::gemv_acc(ws.tmp_u.as_mut_slice(), 1.0, d.cost_uu.as_slice(), du);
            curvature += dense::dot(ws.tmp_x.as_slice(), dx) + dense::dot(ws.tmp_u.as_slice(), du);
            // dx' = F_x dx + F_u du + gap
            ws.dx_next.copy_from(&ws.gaps[k + 1]);
            kw.f_gemv_acc(Jacobian::State, ws.dx_next.as_mut_slice(), 1.0, dx);
            kw.f_gemv_acc(Jacobian::Input, ws.dx_next.as_mut_slice(), 1.0, du);
            std::mem::swap(&mut ws.dx, &mut ws.dx_next);
        }
        ws.step_dx[n].copy_from(&ws.dx);
        let d = &ws.knots[n].derivs;
        let dx = ws.dx.as_slice();
        slope += dense::dot(d.cost_x.as_slice(), dx);
        ws.tmp_x.as_mut_slice().fill(0.0);
        dense::gemv_acc(ws.tmp_x.as_mut_slice(), 1.0, d.cost_xx.as_slice(), dx);
        curvature += dense::dot(ws.tmp_x.as_slice(), dx);
        Model {
            slope,
            curvature,
            feedforward_norm,
        }
    }

    /// The nonlinear rollout of step `alpha` into the trial buffers. `Err`
    /// when a non-finite value appears (the trial is then rejected).
    fn trial_rollout(
        &mut self,
        problem: &P,
        alpha: f64,
        barrier: RelaxedLogBarrier,
        weight: f64,
    ) -> Result<Evaluation, ()> {
        self.work.trials += 1;
        let ws = &mut self.ws;
        let n = ws.horizon;
        let full_step = alpha >= 1.0;
        let mut e = Evaluation {
            task_cost: 0.0,
            barrier_cost: 0.0,
            max_gap: 0.0,
            gap_l1: 0.0,
            min_constraint: f64::INFINITY,
        };
        ws.trial_states[0].copy_from(&ws.states[0]);
        ws.trial_gaps[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            problem.difference(&ws.states[k], &ws.trial_states[k], &mut ws.dx);
            let u = &mut ws.trial_inputs[k];
            u.copy_from(&ws.inputs[k]);
            u.axpy(alpha, &ws.feedforward[k], 1.0);
            dense::gemv_acc(
                u.as_mut_slice(),
                1.0,
                ws.feedback[k].as_slice(),
                ws.dx.as_slice(),
            );
            let kw = &mut ws.knots[k];
            let ev = evaluate_knot(
                problem,
                k,
                false,
                &ws.trial_states[k],
                u,
                kw,
                barrier,
                weight,
            );
            if !ev.finite {
                return Err(());
            }
            e.task_cost += ev.task_cost;
            e.barrier_cost += ev.barrier_cost;
            e.min_constraint = e.min_constraint.min(ev.min_constraint);
            let (_, after) = ws.trial_states.split_at_mut(k + 1);
            let next = &mut after[0];
            let gap = &ws.gaps[k + 1];
            if full_step || gap.iter().all(|g| *g == 0.0) {
                next.copy_from(&kw.x_next);
                ws.trial_gaps[k + 1].as_mut_slice().fill(0.0);
            } else {
                // Keep the fraction (1 − α) of the gap: x̂' = f(x̂, û) ⊕ (−(1 − α) gap).
                ws.dx_next.copy_from(gap);
                ws.dx_next.scale_mut(alpha - 1.0);
                problem.integrate(&kw.x_next, &ws.dx_next, next);
                problem.difference(next, &kw.x_next, &mut ws.trial_gaps[k + 1]);
                add_trial_gap(&mut e, next, &ws.trial_gaps[k + 1])?;
            }
        }
        add_terminal_trial(problem, ws, barrier, weight, e)
    }

    /// The multiple-shooting trial of step `alpha` ([`ForwardPass::MultipleShooting`]):
    /// states and inputs move along the linearised step and the gaps are
    /// re-evaluated. The step is linear in `alpha` (`δx_0 = 0`), so the trial
    /// scales the full step that [`Self::model_along_step`] stored and adds
    /// the correction's step when `corrected`. `Err` when a non-finite value
    /// appears.
    fn trial_step_linear(
        &mut self,
        problem: &P,
        alpha: f64,
        corrected: bool,
        barrier: RelaxedLogBarrier,
        weight: f64,
    ) -> Result<Evaluation, ()> {
        self.work.trials += 1;
        let ws = &mut self.ws;
        let n = ws.horizon;
        let mut e = Evaluation {
            task_cost: 0.0,
            barrier_cost: 0.0,
            max_gap: 0.0,
            gap_l1: 0.0,
            min_constraint: f64::INFINITY,
        };
        ws.trial_states[0].copy_from(&ws.states[0]);
        ws.trial_gaps[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            // û = u + α δu (+ δu^s)
            let u = &mut ws.trial_inputs[k];
            u.copy_from(&ws.inputs[k]);
            u.axpy(alpha, &ws.step_du[k], 1.0);
            if corrected {
                u.axpy(1.0, &ws.soc_du[k], 1.0);
            }
            let ev = evaluate_knot(
                problem,
                k,
                false,
                &ws.trial_states[k],
                u,
                &mut ws.knots[k],
                barrier,
                weight,
            );
            if !ev.finite {
                return Err(());
            }
            e.task_cost += ev.task_cost;
            e.barrier_cost += ev.barrier_cost;
            e.min_constraint = e.min_constraint.min(ev.min_constraint);
            // x̂' = x' ⊕ (α δx' (+ δx'^s))
            ws.dx.copy_from(&ws.step_dx[k + 1]);
            ws.dx.scale_mut(alpha);
            if corrected {
                ws.dx.axpy(1.0, &ws.soc_dx[k + 1], 1.0);
            }
            let (_, after) = ws.trial_states.split_at_mut(k + 1);
            let next = &mut after[0];
            problem.integrate(&ws.states[k + 1], &ws.dx, next);
            problem.difference(next, &ws.knots[k].x_next, &mut ws.trial_gaps[k + 1]);
            add_trial_gap(&mut e, next, &ws.trial_gaps[k + 1])?;
        }
        add_terminal_trial(problem, ws, barrier, weight, e)
    }

    /// The trial of step `alpha` in the configured [`ForwardPass`].
    fn trial(
        &mut self,
        problem: &P,
        alpha: f64,
        barrier: RelaxedLogBarrier,
        weight: f64,
    ) -> Result<Evaluation, ()> {
        match self.settings.forward_pass {
            ForwardPass::Nonlinear => self.trial_rollout(problem, alpha, barrier, weight),
            ForwardPass::MultipleShooting => {
                self.trial_step_linear(problem, alpha, false, barrier, weight)
            }
        }
    }

    /// Hands `info` and read access to the current iterate to the observer.
    fn observe(&self, observer: &mut impl Observer, info: &IterationInfo) -> ObserverAction {
        observer.observe(
            &self.work.fill(info),
            Rollout {
                states: &self.ws.states,
                inputs: &self.ws.inputs,
            },
        )
    }

    fn accept_trial(&mut self) {
        let ws = &mut self.ws;
        std::mem::swap(&mut ws.states, &mut ws.trial_states);
        std::mem::swap(&mut ws.inputs, &mut ws.trial_inputs);
        std::mem::swap(&mut ws.gaps, &mut ws.trial_gaps);
    }

    fn run(&mut self, problem: &P, observer: &mut impl Observer, start: Instant) -> SolveReport {
        let s = self.settings;
        let barrier = RelaxedLogBarrier::with_saturation(s.barrier_threshold, s.barrier_saturation);
        let final_weight = s.final_barrier_weight();
        let mut weight = s.initial_barrier_weight();
        let mut reg = s.regularization_initial;
        let mut gap_weight = s.gap_merit_weight;
        let mut totals = IterationTimes::default();

        let t0 = Instant::now();
        let eval0 = self.evaluate_current(problem, barrier, weight);
        totals.forward_s += seconds_since(t0);
        let mut info = IterationInfo {
            regularization: reg,
            barrier_weight: weight,
            ..IterationInfo::default()
        };
        let finish = |status: Status,
                      iterations: usize,
                      e: &Evaluation,
                      info: IterationInfo,
                      totals: IterationTimes,
                      gap_weight: f64,
                      weight: f64| SolveReport {
            status,
            iterations,
            cost: e.cost(),
            task_cost: e.task_cost,
            barrier_cost: e.barrier_cost,
            merit: e.merit(gap_weight),
            max_gap: e.max_gap,
            min_constraint: e.min_constraint,
            barrier_weight: weight,
            solve_time_s: seconds_since(start),
            times: totals,
            backward_passes: 0,
            trials: 0,
            last: info,
        };
        let mut current = match eval0 {
            Ok(e) => e,
            Err(knot) => {
                let nan = Evaluation {
                    task_cost: f64::NAN,
                    barrier_cost: f64::NAN,
                    max_gap: f64::NAN,
                    gap_l1: f64::NAN,
                    min_constraint: f64::NAN,
                };
                return finish(
                    Status::NonFinite { knot },
                    0,
                    &nan,
                    info,
                    totals,
                    gap_weight,
                    weight,
                );
            }
        };
        let fill = |info: &mut IterationInfo, e: &Evaluation, gap_weight: f64| {
            info.cost = e.cost();
            info.task_cost = e.task_cost;
            info.barrier_cost = e.barrier_cost;
            info.merit = e.merit(gap_weight);
            info.max_gap = e.max_gap;
            info.min_constraint = e.min_constraint;
        };
        fill(&mut info, &current, gap_weight);
        if self.observe(observer, &info) == ObserverAction::Stop {
            return finish(
                Status::StoppedByObserver,
                0,
                &current,
                info,
                totals,
                gap_weight,
                weight,
            );
        }

        let mut iterations = 0;
        let mut need_linearize = true;
        // The last accepted step, where the next line search starts from.
        let mut last_alpha: f64 = 1.0;
        let mut last_step_very_successful = true;
        loop {
            if iterations >= s.max_iterations {
                return finish(
                    Status::IterationLimit,
                    iterations,
                    &current,
                    info,
                    totals,
                    gap_weight,
                    weight,
                );
            }
            if s.deadline
                .is_some_and(|deadline| start.elapsed() >= deadline)
            {
                return finish(
                    Status::Deadline,
                    iterations,
                    &current,
                    info,
                    totals,
                    gap_weight,
                    weight,
                );
            }
            iterations += 1;
            self.work.begin_iteration();
            let mut times = IterationTimes::default();

            if need_linearize {
                let t = Instant::now();
                let lin = self.linearize(problem, barrier, weight);
                times.linearize_s = seconds_since(t);
                if let Err(knot) = lin {
                    totals.linearize_s += times.linearize_s;
                    return finish(
                        Status::NonFinite { knot },
                        iterations,
                        &current,
                        info,
                        totals,
                        gap_weight,
                        weight,
                    );
                }
                need_linearize = false;
            }

            let t = Instant::now();
            let backward = loop {
                match self.backward(reg) {
                    Ok(()) => break Ok(()),
                    Err(BackwardFailure::NonFinite(knot)) => break Err(Status::NonFinite { knot }),
                    Err(BackwardFailure::Factorization) => {
                        reg = if reg > 0.0 {
                            reg * s.regularization_factor
                        } else {
                            s.regularization_min
                        };
                        if reg > s.regularization_max {
                            break Err(Status::RegularizationLimit);
                        }
                    }
                }
            };
            let model = self.model_along_step();
            times.backward_s = seconds_since(t);
            if let Err(status) = backward {
                totals.linearize_s += times.linearize_s;
                totals.backward_s += times.backward_s;
                return finish(
                    status, iterations, &current, info, totals, gap_weight, weight,
                );
            }

            info = IterationInfo {
                iteration: iterations,
                regularization: reg,
                barrier_weight: weight,
                feedforward_norm: model.feedforward_norm,
                ..IterationInfo::default()
            };
            fill(&mut info, &current, gap_weight);

            // Stopping test on the full step's predicted cost decrease.
            let predicted_cost_decrease = -(model.slope + 0.5 * model.curvature);
            info.expected_decrease = predicted_cost_decrease;
            let stationary = predicted_cost_decrease.abs() <= s.decrease_tolerance
                || model.feedforward_norm <= s.feedforward_tolerance;
            if stationary && current.max_gap <= s.gap_tolerance {
                if weight > final_weight {
                    // Next continuation stage: re-evaluate under the smaller weight.
                    weight = (weight * s.barrier_continuation.map_or(1.0, |c| c.factor))
                        .max(final_weight);
                    let t = Instant::now();
                    let e = self.evaluate_current(problem, barrier, weight);
                    times.forward_s = seconds_since(t);
                    match e {
                        Ok(e) => current = e,
                        Err(knot) => {
                            totals.linearize_s += times.linearize_s;
                            totals.backward_s += times.backward_s;
                            totals.forward_s += times.forward_s;
                            return finish(
                                Status::NonFinite { knot },
                                iterations,
                                &current,
                                info,
                                totals,
                                gap_weight,
                                weight,
                            );
                        }
                    }
                    need_linearize = true;
                    fill(&mut info, &current, gap_weight);
                    info.barrier_weight = weight;
                    info.times = times;
                    totals.linearize_s += times.linearize_s;
                    totals.backward_s += times.backward_s;
                    totals.forward_s += times.forward_s;
                    if self.observe(observer, &info) == ObserverAction::Stop {
                        return finish(
                            Status::StoppedByObserver,
                            iterations,
                            &current,
                            info,
                            totals,
                            gap_weight,
                            weight,
                        );
                    }
                    continue;
                }
                info.expected_decrease = predicted_cost_decrease;
                info.times = times;
                totals.linearize_s += times.linearize_s;
                totals.backward_s += times.backward_s;
                let _ = self.observe(observer, &info);
                return finish(
                    Status::Converged,
                    iterations,
                    &current,
                    info,
                    totals,
                    gap_weight,
                    weight,
                );
            }

            // Merit weight large enough for the step to be a descent direction
            // of the merit (Nocedal & Wright 18.36).
            if current.gap_l1 > 0.0 {
                let needed = (model.slope + 0.5 * model.curvature.max(0.0))
                    / ((1.0 - MERIT_WEIGHT_MARGIN) * current.gap_l1);
                if needed > gap_weight {
                    gap_weight = needed;
                }
            }
            let merit = current.merit(gap_weight);
            info.merit = merit;

            // Backtracking line search on the merit.
            let t = Instant::now();
            let mut alpha = match s.step_growth {
                Some(growth) if !last_step_very_successful => (growth * last_alpha).min(1.0),
                _ => 1.0,
            };
            let mut accepted = None;
            while alpha >= s.min_step {
                let predicted = -(alpha * model.slope + 0.5 * alpha * alpha * model.curvature)
                    + gap_weight * alpha * current.gap_l1;
                let mut trial = self.trial(problem, alpha, barrier, weight);
                let mut corrections = 0;
                while let Ok(e) = trial {
                    let actual = merit - e.merit(gap_weight);
                    if actual >= s.armijo * predicted.max(0.0) {
                        accepted = Some((e, predicted, actual));
                        break;
                    }
                    // Rejected with the gaps short of their linear prediction:
                    // correct for the curvature of the dynamics (multiple
                    // shooting only; a nonlinear rollout closes gaps exactly).
                    let short = e.gap_l1 > (1.0 - alpha) * current.gap_l1;
                    if s.forward_pass != ForwardPass::MultipleShooting
                        || corrections >= s.second_order_corrections
                        || alpha < s.second_order_correction_min_step
                        || !short
                    {
                        break;
                    }
                    self.accumulate_soc_residual(alpha, corrections == 0);
                    self.soc_backward();
                    corrections += 1;
                    trial = self.trial_step_linear(problem, alpha, true, barrier, weight);
                }
                if accepted.is_some() {
                    break;
                }
                alpha *= s.step_reduction;
            }
            times.forward_s = seconds_since(t);
            totals.linearize_s += times.linearize_s;
            totals.backward_s += times.backward_s;
            totals.forward_s += times.forward_s;
            info.times = times;

            match accepted {
                Some((e, predicted, actual)) => {
                    self.accept_trial();
                    current = e;
                    need_linearize = true;
                    fill(&mut info, &current, gap_weight);
                    info.step = alpha;
                    last_alpha = alpha;
                    last_step_very_successful =
                        actual >= VERY_SUCCESSFUL_DECREASE_SHARE * predicted;
                    info.expected_decrease = predicted;
                    info.actual_decrease = actual;
                    if alpha >= STEP_LOWERS_REGULARIZATION {
                        reg /= s.regularization_factor;
                        if reg < s.regularization_min {
                            reg = 0.0;
                        }
                    } else if alpha <= STEP_RAISES_REGULARIZATION
                        || actual < DECREASE_SHARE_RAISES_REGULARIZATION * predicted
                    {
                        reg = (reg * s.regularization_factor).max(s.regularization_min);
                    }
                }
                None => {
                    info.step = 0.0;
                    reg = if reg > 0.0 {
                        reg * s.regularization_factor
                    } else {
                        s.regularization_min
                    };
                    if reg > s.regularization_max {
                        let _ = self.observe(observer, &info);
                        return finish(
                            Status::LineSearchFailed,
                            iterations,
                            &current,
                            info,
                            totals,
                            gap_weight,
                            weight,
                        );
                    }
                }
            }
            if self.observe(observer, &info) == ObserverAction::Stop {
                return finish(
                    Status::StoppedByObserver,
                    iterations,
                    &current,
                    info,
                    totals,
                    gap_weight,
                    weight,
                );
            }
        }
    }
}
