//! Every buffer a solve needs, allocated once when the solver is built.

use std::sync::Mutex;

use nalgebra::{DMatrix, DVector};

use crate::dense::{self, SparseColumns};
use crate::problem::{CompactJacobian, DynamicsPattern, KnotDerivatives, Problem};

/// Per-knot buffers, grouped so that the knot-parallel phases can hand each
/// worker one `&mut KnotWork` and nothing else mutable.
pub(crate) struct KnotWork<D> {
    /// The problem's scratch for this knot.
    pub data: D,
    /// Derivatives at the current iterate, barrier terms included, without
    /// the constraint rows (which only the linearisation reads, in
    /// [`LinearizeScratch`]); `fx` and `fu` are left stale when
    /// `sparse_dynamics`.
    pub derivs: KnotDerivatives,
    /// Constraint rows of this knot.
    pub nc: usize,
    /// Constraint values at the last evaluated point (a trial's, during a line search).
    pub g: DVector<f64>,
    /// Constraint values at the last linearisation point (the current iterate).
    pub linearized_g: DVector<f64>,
    /// Multiplier estimates `z ≥ 0` of the rows (interior-point mode).
    pub multipliers: DVector<f64>,
    /// Rows whose input Jacobian was zero at the last linearisation (read at knot 0 only).
    pub fixed_rows: Vec<bool>,
    /// The late rows ([`crate::Problem::late_constraint_row`]), read at each solve's start.
    pub late_rows: Vec<bool>,
    /// `f_k(x_k, u_k)` at the last evaluated point (unused at the terminal knot).
    pub x_next: DVector<f64>,
    /// Whether `F_x` and `F_u` are mostly zero and their products run on
    /// [`KnotWork::fx_sparse`] and [`KnotWork::fu_sparse`] (set by the
    /// linearisation; never at the terminal knot).
    pub sparse_dynamics: bool,
    /// Whether `fx_sparse` and `fu_sparse` hold the problem's
    /// [`crate::problem::DynamicsPattern`] (mostly zero), which every
    /// linearisation fills instead of looking for the zeros.
    pub fixed_pattern: bool,
    /// `F_x` without its zeros, when `sparse_dynamics`.
    pub fx_sparse: SparseColumns,
    /// `F_u` without its zeros, when `sparse_dynamics`.
    pub fu_sparse: SparseColumns,
    /// Figures of the last evaluation: task cost, barrier cost, smallest
    /// constraint value, and whether every number was finite.
    pub eval: KnotEval,
    /// Whether the passes prefetch this knot's blocks ([`prefetches`]).
    pub prefetch: bool,
}

/// Which of a knot's dynamics Jacobians a product uses.
#[derive(Clone, Copy)]
pub(crate) enum Jacobian {
    /// `F_x`.
    State,
    /// `F_u`.
    Input,
}

impl<D> KnotWork<D> {
    /// The stored non-zeros of `which` when `sparse_dynamics`, else the dense matrix.
    fn jacobian(&self, which: Jacobian) -> Result<&SparseColumns, &[f64]> {
        match (self.sparse_dynamics, which) {
            (true, Jacobian::State) => Ok(&self.fx_sparse),
            (true, Jacobian::Input) => Ok(&self.fu_sparse),
            (false, Jacobian::State) => Err(self.derivs.fx.as_slice()),
            (false, Jacobian::Input) => Err(self.derivs.fu.as_slice()),
        }
    }

    /// `y += alpha·F x` for `F` = `which`, on the stored non-zeros when
    /// `sparse_dynamics` (bitwise the same either way).
    pub fn f_gemv_acc(&self, which: Jacobian, y: &mut [f64], alpha: f64, x: &[f64]) {
        match self.jacobian(which) {
            Ok(sparse) => sparse.gemv_acc(y, alpha, x),
            Err(f) => dense::gemv_acc(y, alpha, f, x),
        }
    }

    /// `y = beta·y + alpha·Fᵀ x` for `F` = `which`, as [`KnotWork::f_gemv_acc`].
    pub fn f_gemv_tn(&self, which: Jacobian, y: &mut [f64], alpha: f64, x: &[f64], beta: f64) {
        match self.jacobian(which) {
            Ok(sparse) => sparse.gemv_tn(y, alpha, x, beta),
            Err(f) => dense::gemv_tn(y, alpha, f, x, beta),
        }
    }
}

/// One thread's buffers for linearising a knot: the problem writes its
/// derivatives here, the barrier terms are added, and only what later
/// phases read is copied to the knot (the constraint Jacobians, and a dense
/// `F` that is stored compressed, never leave the cache).
pub(crate) struct LinearizeScratch {
    /// One set per distinct row count of the horizon's knots.
    pub by_rows: Vec<RowsScratch>,
    /// `w B′(g_i)` per row (capacity: the most rows of any knot).
    pub barrier_slope: Vec<f64>,
    /// `w B″(g_i)` per row.
    pub barrier_curvature: Vec<f64>,
    /// Columns of `∂g/∂x` with a non-zero entry (capacity `ndx`).
    pub gx_columns: Vec<usize>,
    /// Columns of `∂g/∂u` with a non-zero entry (capacity `nu`).
    pub gu_columns: Vec<usize>,
    /// The packed panel of the barrier curvature ([`crate::knot`]).
    pub panel: RowPanel,
    /// Per compact row ([`crate::CompactRows`]): its slope, minus its
    /// upper row's when it is a mirrored pair's lower row.
    pub compact_slope: Vec<f64>,
    /// Per compact row: its curvature, plus its upper row's.
    pub compact_sigma: Vec<f64>,
    /// The row ranges of `G` outside the compact rows (capacity: one more
    /// than half the most rows).
    pub g_rows: Vec<(usize, usize)>,
    /// Per row: whether it is a compact row or a compact row's upper row.
    pub left_out: Vec<bool>,
    /// Per column of `∂g/∂x`, then of `∂g/∂u`: its groups of rows with a
    /// non-zero ([`crate::knot`], below its panel's row count).
    pub column_groups: Vec<u64>,
}

/// The rows of a knot's constraint Jacobian `G = [∂g/∂x ∂g/∂u]` that carry
/// curvature, packed densely on its non-zero columns, for the barrier's
/// `Gᵀ diag(σ) G` as one register-blocked product (capacity: the most
/// rows of any knot, `ndx + nu` columns).
pub(crate) struct RowPanel {
    /// Per row: non-zero where its Jacobian has a non-zero entry (the OR
    /// of its entries' bits without the sign), and where it is not the
    /// upper row of a mirrored pair.
    pub kept: Vec<u64>,
    /// Per row: its curvature, the pair's sum on a mirrored pair's lower row.
    pub sigma: Vec<f64>,
    /// The rows kept, in increasing order.
    pub rows: Vec<usize>,
    /// The non-zero columns of `G` (`∂g/∂u`'s shifted by `ndx`).
    pub columns: Vec<usize>,
    /// `Pᵀ`, entry `(column, kept row)` at [`dense::panel_index`], padded
    /// with zero columns to whole panels of [`dense::SYRK_BLOCK`].
    pub transposed: Vec<f64>,
    /// `Pᵀ diag(σ)`, stored alike.
    pub scaled: Vec<f64>,
    /// The lower triangle of `Pᵀ diag(σ) P` (padded `columns` square).
    pub product: Vec<f64>,
    /// A column of zeros: the padding columns of the last panel.
    pub zeros: Vec<f64>,
}

impl RowPanel {
    pub(crate) fn new(ndx: usize, nu: usize, most_rows: usize) -> Self {
        let n = ndx + nu;
        let padded = n.next_multiple_of(dense::SYRK_BLOCK);
        Self {
            kept: vec![0; most_rows],
            sigma: vec![0.0; most_rows],
            rows: Vec::with_capacity(most_rows),
            columns: Vec::with_capacity(n),
            transposed: vec![0.0; most_rows * padded],
            scaled: vec![0.0; most_rows * padded],
            product: vec![0.0; padded * padded],
            zeros: vec![0.0; most_rows],
        }
    }
}

/// The buffers of [`LinearizeScratch`] whose shape depends on the number of
/// constraint rows.
pub(crate) struct RowsScratch {
    /// Constraint rows these buffers have.
    pub nc: usize,
    /// The problem's derivatives, constraint rows included.
    pub derivs: KnotDerivatives,
    /// `diag(w B″(g)) ∂g/∂x`.
    pub scaled_gx: DMatrix<f64>,
    /// `diag(w B″(g)) ∂g/∂u`.
    pub scaled_gu: DMatrix<f64>,
}

impl LinearizeScratch {
    /// One scratch per thread for knots with the given row counts.
    pub fn per_thread(
        threads: usize,
        ndx: usize,
        nu: usize,
        num_constraints: &[usize],
    ) -> Vec<Mutex<Self>> {
        (0..threads.max(1))
            .map(|_| Mutex::new(Self::new(ndx, nu, num_constraints)))
            .collect()
    }

    /// Buffers for knots with the given row counts (knots without rows
    /// linearise in place and need none).
    fn new(ndx: usize, nu: usize, num_constraints: &[usize]) -> Self {
        let mut counts: Vec<usize> = num_constraints
            .iter()
            .copied()
            .filter(|&nc| nc > 0)
            .collect();
        counts.sort_unstable();
        counts.dedup();
        let most = counts.last().copied().unwrap_or(0);
        Self {
            by_rows: counts
                .into_iter()
                .map(|nc| RowsScratch {
                    nc,
                    derivs: KnotDerivatives {
                        compact: CompactJacobian::with_capacity(nc, ndx + nu),
                        ..KnotDerivatives::zeros(ndx, nu, nc)
                    },
                    scaled_gx: DMatrix::zeros(nc, ndx),
                    scaled_gu: DMatrix::zeros(nc, nu),
                })
                .collect(),
            barrier_slope: vec![0.0; most],
            barrier_curvature: vec![0.0; most],
            gx_columns: Vec::with_capacity(ndx),
            gu_columns: Vec::with_capacity(nu),
            panel: RowPanel::new(ndx, nu, most),
            compact_slope: vec![0.0; most],
            compact_sigma: vec![0.0; most],
            g_rows: Vec::with_capacity(most / 2 + 1),
            left_out: vec![false; most],
            column_groups: vec![0; ndx + nu],
        }
    }
}

/// What evaluating one knot produced.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct KnotEval {
    /// The problem's cost at the knot (no barrier).
    pub problem_cost: f64,
    /// The barrier terms of the knot's rows.
    pub barrier_cost: f64,
    /// The smallest row value (`+∞` without rows).
    pub min_constraint: f64,
    /// Whether every number was finite.
    pub finite: bool,
}

/// The solver's workspace: iterate, trial iterate, derivatives, value
/// function, gains and scratch, sized for one problem shape.
pub(crate) struct Workspace<D> {
    pub horizon: usize,
    pub nx: usize,
    pub ndx: usize,
    pub nu: usize,
    pub num_constraints: Vec<usize>,
    pub knots: Vec<KnotWork<D>>,
    /// One linearisation scratch per thread (each locked only by its thread).
    pub linearize_scratch: Vec<Mutex<LinearizeScratch>>,
    pub states: Vec<DVector<f64>>,
    pub inputs: Vec<DVector<f64>>,
    /// `gaps[k] = f(x_{k−1}, u_{k−1}) ⊖ x_k`; `gaps[0]` stays zero (x_0 is fixed).
    pub gaps: Vec<DVector<f64>>,
    pub trial_states: Vec<DVector<f64>>,
    pub trial_inputs: Vec<DVector<f64>>,
    pub trial_gaps: Vec<DVector<f64>>,
    /// Gap-corrected value gradient `V_x + V_xx gap` per knot.
    pub vx: Vec<DVector<f64>>,
    /// The value gradient `V_x` per knot, without the gap correction.
    pub value_gradient: Vec<DVector<f64>>,
    /// The states of the last linearisation (where `V_x` and `V_xx` hold).
    pub linearized_states: Vec<DVector<f64>>,
    pub vxx: Vec<DMatrix<f64>>,
    pub feedforward: Vec<DVector<f64>>,
    pub feedback: Vec<DMatrix<f64>>,
    // Backward-pass scratch.
    pub vxx_fx: DMatrix<f64>,
    pub vxx_fu: DMatrix<f64>,
    /// `F_xᵀ` and `F_uᵀ`: explicit transposes so that `Fᵀ(V'F)` runs as an NN product.
    pub fx_t: DMatrix<f64>,
    pub fu_t: DMatrix<f64>,
    /// `F_x` and `F_u` of the knot in hand without their zeros, for the
    /// backward pass's sparse products.
    pub qx: DVector<f64>,
    pub qu: DVector<f64>,
    pub qxx: DMatrix<f64>,
    pub qux: DMatrix<f64>,
    /// Every knot's Cholesky factor `L` of `Q_uu + ρI = L Lᵀ` (its lower
    /// triangle), kept for the chord model and the second-order corrections.
    pub factors: Vec<DMatrix<f64>>,
    /// Second-order correction: gap residuals per knot (index 0 unused).
    pub soc_residual: Vec<DVector<f64>>,
    /// Second-order correction: feedforward per knot.
    pub soc_feedforward: Vec<DVector<f64>>,
    /// The full step of the linearised dynamics per knot, `δx_k` (index 0
    /// zero) and `δu_k = k_k + K_k δx_k`: a multiple-shooting trial of step
    /// `α` is `α` times it, since the step is linear in `α`.
    pub step_dx: Vec<DVector<f64>>,
    pub step_du: Vec<DVector<f64>>,
    /// The second-order correction's own step through the linearised
    /// dynamics (feedforward `k^s`, residuals `r`), added to `α` times the full step.
    pub soc_dx: Vec<DVector<f64>>,
    pub soc_du: Vec<DVector<f64>>,
    /// Second-order correction scratch: value gradient, `F_xᵀ v`, `F_uᵀ v`, `L⁻¹ F_uᵀ v`.
    pub soc_v: DVector<f64>,
    pub soc_qx: DVector<f64>,
    pub soc_qu: DVector<f64>,
    pub soc_y: DVector<f64>,
    /// `Y = L⁻¹ Q_ux`, the right factor of `YᵀY`.
    pub scaled_qux: DMatrix<f64>,
    /// The backward pass's panel `[Q_uu + ρI; Q_xu; q_uᵀ]` (`nu + ndx + 1`
    /// rows, `nu` columns), factorised in place into `[L; Yᵀ; yᵀ]`, then its
    /// lower rows into the transposed gains `[Kᵀ; kᵀ]`.
    pub factor_panel: DMatrix<f64>,
    /// `L⁻¹ Q_u`.
    pub scaled_qu: DVector<f64>,
    // Forward-pass and model-rollout scratch.
    pub dx: DVector<f64>,
    pub dx_next: DVector<f64>,
    pub du: DVector<f64>,
    pub tmp_x: DVector<f64>,
    pub tmp_u: DVector<f64>,
    /// Whether the passes prefetch the next knot's blocks ([`prefetches`]).
    pub prefetch: bool,
}

/// Above this many bytes of per-knot blocks over the horizon the passes
/// prefetch the next knot's: beyond it a miss goes to memory, below it the
/// blocks stay in cache and the hints only cost issue slots
/// (docs/design.md, "Long horizons", has the measurements).
const PREFETCH_ABOVE_BYTES: usize = 8 << 20;

/// Whether a horizon of `n` knots of these sizes is long enough to
/// prefetch: its per-knot blocks (the cost terms, `F`, `V_xx`, `K`, `L`
/// and the rows' `G`) exceed [`PREFETCH_ABOVE_BYTES`].
fn prefetches(n: usize, ndx: usize, nu: usize, num_constraints: &[usize]) -> bool {
    let blocks = 3 * ndx * ndx + 4 * ndx * nu + 2 * nu * nu;
    let rows: usize = num_constraints.iter().map(|nc| nc * (ndx + nu)).sum();
    let bytes = size_of::<f64>() * ((n + 1) * blocks + rows);
    bytes > PREFETCH_ABOVE_BYTES
}

/// Whether a problem's dynamics pattern is sparse enough for the products
/// over its entries: the test [`crate::knot`] applies to the non-zeros it
/// finds, applied to the pattern's.
fn sparse_enough(p: &DynamicsPattern, ndx: usize, nu: usize) -> bool {
    let shapes = (p.fx.rows(), p.fx.cols(), p.fu.rows(), p.fu.cols());
    assert_eq!(shapes, (ndx, ndx, ndx, nu), "dynamics pattern shapes");
    crate::knot::sparse_enough(ndx, nu, p.fx.nonzeros(), p.fu.nonzeros())
}

impl<D> Workspace<D> {
    /// Allocates everything for `problem`'s sizes (sizes validated by the caller).
    pub fn new<P: Problem<KnotData = D>>(problem: &P, threads: usize) -> Self {
        let n = problem.horizon();
        let nx = problem.state_size();
        let ndx = problem.tangent_size();
        let nu = problem.input_size();
        let num_constraints: Vec<usize> = (0..=n).map(|k| problem.num_constraints(k)).collect();
        let prefetch = prefetches(n, ndx, nu, &num_constraints);
        let knots = (0..=n)
            .map(|k| {
                let nc = num_constraints[k];
                let mut fx_sparse = SparseColumns::with_capacity(ndx, if k < n { ndx } else { 0 });
                let mut fu_sparse = SparseColumns::with_capacity(ndx, if k < n { nu } else { 0 });
                let fixed_pattern = k < n
                    && match problem.dynamics_pattern(k) {
                        Some(p) if sparse_enough(&p, ndx, nu) => {
                            fx_sparse.set_pattern(ndx, |i, j| p.fx.keeps(i, j));
                            fu_sparse.set_pattern(nu, |i, j| p.fu.keeps(i, j));
                            true
                        }
                        _ => false,
                    };
                KnotWork {
                    data: problem.create_knot_data(k),
                    derivs: KnotDerivatives::zeros(ndx, nu, 0),
                    nc,
                    g: DVector::zeros(nc),
                    linearized_g: DVector::zeros(nc),
                    multipliers: DVector::zeros(nc),
                    fixed_rows: vec![false; nc],
                    late_rows: vec![false; nc],
                    x_next: DVector::zeros(nx),
                    sparse_dynamics: false,
                    fixed_pattern,
                    // Only a running knot has dynamics to compress.
                    fx_sparse,
                    fu_sparse,
                    eval: KnotEval::default(),
                    prefetch,
                }
            })
            .collect();
        let linearize_scratch = LinearizeScratch::per_thread(threads, ndx, nu, &num_constraints);
        let vecs = |len: usize, size: usize| vec![DVector::zeros(size); len];
        Self {
            horizon: n,
            nx,
            ndx,
            nu,
            num_constraints,
            knots,
            linearize_scratch,
            states: vecs(n + 1, nx),
            inputs: vecs(n, nu),
            gaps: vecs(n + 1, ndx),
            trial_states: vecs(n + 1, nx),
            trial_inputs: vecs(n, nu),
            trial_gaps: vecs(n + 1, ndx),
            vx: vecs(n + 1, ndx),
            value_gradient: vecs(n + 1, ndx),
            linearized_states: vecs(n + 1, nx),
            vxx: vec![DMatrix::zeros(ndx, ndx); n + 1],
            feedforward: vecs(n, nu),
            feedback: vec![DMatrix::zeros(nu, ndx); n],
            vxx_fx: DMatrix::zeros(ndx, ndx),
            vxx_fu: DMatrix::zeros(ndx, nu),
            fx_t: DMatrix::zeros(ndx, ndx),
            fu_t: DMatrix::zeros(nu, ndx),
            qx: DVector::zeros(ndx),
            qu: DVector::zeros(nu),
            qxx: DMatrix::zeros(ndx, ndx),
            qux: DMatrix::zeros(nu, ndx),
            factors: vec![DMatrix::zeros(nu, nu); n],
            soc_residual: vecs(n + 1, ndx),
            soc_feedforward: vecs(n, nu),
            step_dx: vecs(n + 1, ndx),
            step_du: vecs(n, nu),
            soc_dx: vecs(n + 1, ndx),
            soc_du: vecs(n, nu),
            soc_v: DVector::zeros(ndx),
            soc_qx: DVector::zeros(ndx),
            soc_qu: DVector::zeros(nu),
            soc_y: DVector::zeros(nu),
            scaled_qux: DMatrix::zeros(nu, ndx),
            factor_panel: DMatrix::zeros(nu + ndx + 1, nu),
            scaled_qu: DVector::zeros(nu),
            dx: DVector::zeros(ndx),
            dx_next: DVector::zeros(ndx),
            du: DVector::zeros(nu),
            tmp_x: DVector::zeros(ndx),
            tmp_u: DVector::zeros(nu),
            prefetch,
        }
    }
}

/// How many knots ahead of the one in hand the backward pass and the model
/// along the step prefetch: one knot's work covers its misses, and the
/// blocks of a knot further ahead would be pushed out of L1 again before
/// use (docs/design.md, "Long horizons").
const PREFETCH_AHEAD: usize = 1;

impl<D> KnotWork<D> {
    /// Prefetches the knot's own fields (where its buffers are and their
    /// sizes), which the hints on its buffers read first: asked for one
    /// knot before those hints, so that they do not wait on a miss.
    fn prefetch_fields(&self) {
        let d = &self.derivs;
        for block in [&d.fx, &d.fu, &d.cost_xx, &d.cost_uu, &d.cost_ux] {
            dense::prefetch_start(block);
        }
        for v in [&d.cost_x, &d.cost_u, &self.g, &self.x_next] {
            dense::prefetch_start(v);
        }
        dense::prefetch_start(&self.fx_sparse);
        dense::prefetch_start(&self.fu_sparse);
        dense::prefetch_start(&self.late_rows);
        dense::prefetch_start(&self.data);
    }

    /// Prefetches the knot's cost terms: gradients and Hessian blocks.
    fn prefetch_cost_terms(&self) {
        dense::prefetch_start(&self.derivs);
        let d = &self.derivs;
        for block in [&d.cost_x, &d.cost_u] {
            dense::prefetch(block.as_slice());
        }
        for block in [&d.cost_xx, &d.cost_ux, &d.cost_uu] {
            dense::prefetch(block.as_slice());
        }
    }

    /// Prefetches the knot's derivatives that the backward pass and the
    /// model along the step read: the cost terms and `F` as stored.
    fn prefetch_derivatives(&self) {
        self.prefetch_cost_terms();
        self.prefetch_dynamics();
    }

    /// Prefetches `F` as stored: its non-zeros when `sparse_dynamics`,
    /// else the dense matrices.
    fn prefetch_dynamics(&self) {
        dense::prefetch_start(&self.fx_sparse);
        if self.sparse_dynamics {
            self.fx_sparse.prefetch();
            self.fu_sparse.prefetch();
        } else {
            dense::prefetch(self.derivs.fx.as_slice());
            dense::prefetch(self.derivs.fu.as_slice());
        }
    }

    /// Prefetches, at the start of the knot's linearisation, the problem's
    /// data for the knot ([`Problem::prefetch_knot_data`]: its lines asked
    /// for at once, not one miss at a time as the derivatives reach them),
    /// what the linearisation writes after the problem's derivatives (its
    /// rows' values and multipliers, its stored `F`) and the cost terms it
    /// swaps out for the next knot's linearisation to overwrite.
    pub(crate) fn prefetch_linearize<P: Problem<KnotData = D>>(&self, problem: &P, knot: usize) {
        if !self.prefetch {
            return;
        }
        problem.prefetch_knot_data(knot, &self.data);
        self.prefetch_cost_terms();
        if self.fixed_pattern {
            self.fx_sparse.prefetch();
            self.fu_sparse.prefetch();
        }
        dense::prefetch(self.linearized_g.as_slice());
        dense::prefetch(self.multipliers.as_slice());
        dense::prefetch(&self.late_rows);
    }
}

impl<D> Workspace<D> {
    /// Prefetches the fields of knot `j`, if there is one
    /// ([`KnotWork::prefetch_fields`]).
    fn prefetch_knot_fields(&self, j: Option<usize>) {
        if let Some(kw) = j.and_then(|j| self.knots.get(j)) {
            kw.prefetch_fields();
        }
    }

    /// Prefetches what the backward pass reads and writes at the knot it
    /// reaches [`PREFETCH_AHEAD`] after knot `k` (it walks down).
    pub(crate) fn prefetch_backward(&self, k: usize) {
        let Some(j) = self.knot_ahead_down(k) else {
            return;
        };
        self.knots[j].prefetch_derivatives();
        // Written at knot j: V_xx's buffer at j + 1 is swapped in as the
        // scratch Q_xx when knot j + 1 ends.
        for block in [&self.vxx[j + 1], &self.feedback[j], &self.factors[j]] {
            dense::prefetch(block.as_slice());
        }
        self.prefetch_value_vectors(j);
    }

    /// The knot a pass walking down reaches [`PREFETCH_AHEAD`] after knot
    /// `k`, with the fields of the one after it asked for; `None` when the
    /// hints are off or there is none.
    fn knot_ahead_down(&self, k: usize) -> Option<usize> {
        if !self.prefetch {
            return None;
        }
        let j = k.checked_sub(PREFETCH_AHEAD)?;
        self.prefetch_knot_fields(j.checked_sub(1));
        Some(j)
    }

    /// The interval a pass walking up reaches [`PREFETCH_AHEAD`] after
    /// knot `k`, with the fields of the knot after it asked for; `None`
    /// when the hints are off or there is none.
    fn knot_ahead_up(&self, k: usize) -> Option<usize> {
        if !self.prefetch {
            return None;
        }
        let j = k + PREFETCH_AHEAD;
        if j >= self.horizon {
            return None;
        }
        self.prefetch_knot_fields(Some(j + 1));
        Some(j)
    }

    /// Prefetches knot `j`'s feedforward, value gradients and gap, which
    /// the backward pass and the chord model both read or write.
    fn prefetch_value_vectors(&self, j: usize) {
        for v in [
            &self.feedforward[j],
            &self.vx[j],
            &self.value_gradient[j],
            &self.gaps[j],
        ] {
            dense::prefetch(v.as_slice());
        }
    }

    /// Prefetches what the chord model reads and writes at the knot it
    /// reaches [`PREFETCH_AHEAD`] after knot `k` (it walks down): the
    /// gradients, `F` as stored, the last backward pass's `L`, `K` and
    /// `V_xx`, and the vectors.
    pub(crate) fn prefetch_chord(&self, k: usize) {
        let Some(j) = self.knot_ahead_down(k) else {
            return;
        };
        let kw = &self.knots[j];
        dense::prefetch_start(&kw.derivs);
        dense::prefetch(kw.derivs.cost_x.as_slice());
        dense::prefetch(kw.derivs.cost_u.as_slice());
        kw.prefetch_dynamics();
        for block in [&self.factors[j], &self.feedback[j], &self.vxx[j]] {
            dense::prefetch(block.as_slice());
        }
        self.prefetch_value_vectors(j);
    }

    /// Prefetches what the second-order correction's recursion reads and
    /// writes at the knot it reaches [`PREFETCH_AHEAD`] after knot `k` (it
    /// walks down): `F` as stored, `L`, `K`, `V_xx` and the residual.
    pub(crate) fn prefetch_soc_backward(&self, k: usize) {
        let Some(j) = self.knot_ahead_down(k) else {
            return;
        };
        self.knots[j].prefetch_dynamics();
        for block in [&self.factors[j], &self.feedback[j], &self.vxx[j]] {
            dense::prefetch(block.as_slice());
        }
        for v in [&self.soc_feedforward[j], &self.soc_residual[j]] {
            dense::prefetch(v.as_slice());
        }
    }

    /// Prefetches what the second-order correction's step reads and
    /// writes at the knot it reaches [`PREFETCH_AHEAD`] after knot `k` (it
    /// walks up): `F` as stored, `K` and the vectors.
    pub(crate) fn prefetch_soc_step(&self, k: usize) {
        let Some(j) = self.knot_ahead_up(k) else {
            return;
        };
        self.knots[j].prefetch_dynamics();
        dense::prefetch(self.feedback[j].as_slice());
        for v in [
            &self.soc_feedforward[j],
            &self.soc_du[j],
            &self.soc_residual[j + 1],
            &self.soc_dx[j + 1],
        ] {
            dense::prefetch(v.as_slice());
        }
    }

    /// Prefetches what the model along the step reads and writes at the
    /// knot it reaches [`PREFETCH_AHEAD`] after knot `k` (it walks up).
    pub(crate) fn prefetch_model(&self, k: usize) {
        let Some(j) = self.knot_ahead_up(k) else {
            return;
        };
        self.knots[j].prefetch_derivatives();
        dense::prefetch(self.feedback[j].as_slice());
        for v in [
            &self.feedforward[j],
            &self.gaps[j + 1],
            &self.step_dx[j],
            &self.step_du[j],
        ] {
            dense::prefetch(v.as_slice());
        }
    }

    /// Prefetches what a trial point reads and writes at knot `k + 1`
    /// while knot `k` is evaluated (it walks up): the iterate and its step
    /// (`corrected`: the correction's step too), the trial's own vectors,
    /// and the knot's rows and next state.
    pub(crate) fn prefetch_trial<P: Problem<KnotData = D>>(
        &self,
        problem: &P,
        k: usize,
        corrected: bool,
    ) {
        if !self.prefetch {
            return;
        }
        let j = k + PREFETCH_AHEAD;
        if j > self.horizon {
            return;
        }
        self.prefetch_knot_fields(Some(j + 1));
        let kw = &self.knots[j];
        dense::prefetch_start(kw);
        problem.prefetch_knot_data(j, &kw.data);
        for v in [
            &self.states[j],
            &self.step_dx[j],
            &self.trial_states[j],
            &self.trial_gaps[j],
            &kw.x_next,
            &kw.g,
        ] {
            dense::prefetch(v.as_slice());
        }
        if j < self.horizon {
            for v in [&self.inputs[j], &self.step_du[j], &self.trial_inputs[j]] {
                dense::prefetch(v.as_slice());
            }
        }
        if corrected {
            dense::prefetch(self.soc_dx[j].as_slice());
            if j < self.horizon {
                dense::prefetch(self.soc_du[j].as_slice());
            }
        }
        dense::prefetch(&kw.late_rows);
    }
}
