//! What the solver does at one knot: evaluate it (transition, cost, barrier)
//! and linearise it (the problem's derivatives plus the barrier terms).

use nalgebra::{DMatrix, DVector};
use wide::f64x8;

use crate::barrier::{RowsValue, StageBarrier, StepLengths};
use crate::dense::{self, SparseColumns};
use crate::problem::{CompactJacobian, KnotDerivatives, MirroredRows, Problem};
use crate::workspace::{KnotEval, KnotWork, LinearizeScratch, RowPanel};

/// The backward pass takes a knot's Jacobians as sparse when at most one
/// entry in this many is non-zero (both `F_x` and `F_u`): then the axpys
/// over the non-zeros beat the register-blocked dense products.
const SPARSE_SHARE: usize = 4;

/// Knots with at least this many rows take their barrier curvature as one
/// product over a packed panel ([`add_panel_curvature`]): on the walk with
/// the rows inside the intervals (296 rows a knot) it takes about a fifth
/// of the time of the dot products over the Jacobians' columns
/// ([`add_barrier_curvature`]; CPU samples of `sbcd bench`). Knots with
/// fewer rows keep those: the SBCD rows at interval starts alone
/// (`2 + (15 + E) n_e`, 32 for a biped) stay bitwise on the sums their
/// frozen figures were measured with, although the panel would be about
/// 20 % faster there too. The same knots take their barrier value eight
/// rows at a time ([`StageBarrier::rows_value_lanes`]), the others row by
/// row in row order, bitwise as before.
const PANEL_ROWS: usize = 128;

/// How the linearisation curves the barrier terms and keeps multipliers.
#[derive(Clone, Copy, Debug)]
pub(crate) enum BarrierCurvature {
    /// `w B″(g)` (the fixed mode).
    GaussNewton,
    /// `max(z / s(g), w B″(g))` (`s = max(g, δ) − min(g, 0)`) with per-row multipliers `z`, which
    /// are first set from the barrier (`step: None`) and afterwards updated
    /// for the step that led to the point (see [`crate::barrier`]).
    PrimalDual {
        /// The step since the last linearisation: its barrier, its length
        /// and the length of its dual step.
        step: Option<(StageBarrier, StepLengths)>,
    },
}

/// How much of a knot a linearisation computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Order {
    /// Gradients, Hessian blocks and transitions: everything a backward pass reads.
    Second,
    /// Gradients, transitions and rows only, for the chord stopping test
    /// ([`crate::Settings::chord_stopping_test`]): the knot's Hessian blocks
    /// stay those of the last full linearisation.
    First,
}

pub(crate) fn all_finite(v: &[f64]) -> bool {
    dense::all_finite(v)
}

/// Whether what a linearisation to `order` computed is finite, `F_x` and
/// `F_u` left out with the problem's fixed pattern (`fixed_pattern`):
/// only the pattern's entries can be non-zero there, and [`keep_dynamics`]
/// checks those once gathered. The constraint Jacobians need no scan of
/// their own: the barrier gradient has added every entry of their non-zero
/// columns, times a slope that is finite and non-zero for finite rows, to
/// `cost_x` and `cost_u`, so a NaN or an infinity there makes those
/// non-finite.
fn derivatives_finite(
    d: &KnotDerivatives,
    terminal: bool,
    order: Order,
    fixed_pattern: bool,
) -> bool {
    let second = order == Order::Second;
    let common = all_finite(d.cost_x.as_slice())
        && all_finite(d.constraint.as_slice())
        && (!second || all_finite(d.cost_xx.as_slice()));
    if terminal {
        common
    } else {
        common
            && (fixed_pattern || all_finite(d.fx.as_slice()) && all_finite(d.fu.as_slice()))
            && all_finite(d.cost_u.as_slice())
            && (!second || all_finite(d.cost_uu.as_slice()) && all_finite(d.cost_ux.as_slice()))
    }
}

/// Step (for `knot < N`), cost and barrier of one knot at `(x, u)`.
pub(crate) fn evaluate_knot<P: Problem>(
    problem: &P,
    knot: usize,
    terminal: bool,
    x: &DVector<f64>,
    u: &DVector<f64>,
    kw: &mut KnotWork<P::KnotData>,
    barrier: &StageBarrier,
) -> KnotEval {
    let mut finite = true;
    if !terminal {
        problem.step(knot, x, u, &mut kw.data, &mut kw.x_next);
        finite = all_finite(kw.x_next.as_slice());
    }
    let problem_cost = problem.cost(knot, x, u, &mut kw.data);
    let mut rows = RowsValue::NONE;
    if kw.nc > 0 {
        problem.constraints(knot, x, u, &mut kw.data, &mut kw.g);
        let (g, late) = (kw.g.as_slice(), kw.late_rows.as_slice());
        rows = if kw.nc >= PANEL_ROWS {
            barrier.rows_value_lanes(g, late)
        } else {
            barrier.rows_value(g, late)
        };
    }
    finite &= rows.finite && problem_cost.is_finite() && rows.cost.is_finite();
    KnotEval {
        problem_cost,
        barrier_cost: rows.cost,
        min_constraint: rows.smallest,
        finite,
    }
}

/// Per-row barrier slope `w B′(g)` and curvature into the scratch, the
/// multipliers and row values kept in the knot; the slope buffer ends up
/// holding the multipliers `−z` (primal-dual) or `w B′` for the problem's
/// constraint curvature. A late row not yet in gets none of them (`z` = 0);
/// entering, it starts from its primal multiplier. The primal-dual update
/// after a step runs eight rows at a time where they are all late or all
/// not, and in (bitwise row by row: [`crate::barrier::BarrierLanes`]).
fn barrier_rows(
    d: &KnotDerivatives,
    kw: &mut KnotWork<impl Sized>,
    slope: &mut [f64],
    curvature: &mut [f64],
    stage: &StageBarrier,
    mode: BarrierCurvature,
) {
    const LANES: usize = 8;
    let nc = kw.nc;
    let mut lanes_from = 0;
    if let BarrierCurvature::PrimalDual {
        step: Some((step_barrier, lengths)),
    } = mode
    {
        // The barriers now and at the step, of the rows and of the late rows.
        let lanes = |late: bool| {
            let now = stage.of_row(late)?.lanes();
            Some((now, step_barrier.of_row(late)?.lanes()))
        };
        let (rows_lanes, late_lanes) = (lanes(false), lanes(true));
        for first in (0..nc / LANES).map(|c| c * LANES) {
            let rows = first..first + LANES;
            let late = kw.late_rows[first];
            let same_kind = kw.late_rows[rows.clone()].iter().all(|&l| l == late);
            let chunk_lanes = if late { late_lanes } else { rows_lanes };
            let Some((now, before)) = chunk_lanes.filter(|_| same_kind) else {
                for i in rows {
                    barrier_row(d, kw, (slope, curvature), stage, mode, i);
                }
                continue;
            };
            let lane = |v: &[f64]| f64x8::new(v[rows.clone()].try_into().expect("eight rows"));
            let g = lane(d.constraint.as_slice());
            let previous = (
                lane(kw.linearized_g.as_slice()),
                lane(kw.multipliers.as_slice()),
            );
            let row_slope = now.first_derivative(g);
            let z = before.updated_multiplier(previous, lengths, g, -row_slope);
            let row_curvature = now.primal_dual_curvature(g, z);
            slope[rows.clone()].copy_from_slice(&row_slope.to_array());
            curvature[rows.clone()].copy_from_slice(&row_curvature.to_array());
            kw.multipliers.as_mut_slice()[rows.clone()].copy_from_slice(&z.to_array());
            kw.linearized_g.as_mut_slice()[rows].copy_from_slice(&g.to_array());
        }
        lanes_from = nc / LANES * LANES;
    }
    for i in lanes_from..nc {
        barrier_row(d, kw, (slope, curvature), stage, mode, i);
    }
}

/// [`barrier_rows`] for row `i` alone.
fn barrier_row(
    d: &KnotDerivatives,
    kw: &mut KnotWork<impl Sized>,
    (slope, curvature): (&mut [f64], &mut [f64]),
    stage: &StageBarrier,
    mode: BarrierCurvature,
    i: usize,
) {
    let g = d.constraint[i];
    let late = kw.late_rows[i];
    let Some(barrier) = stage.of_row(late) else {
        kw.linearized_g[i] = g;
        slope[i] = 0.0;
        curvature[i] = 0.0;
        kw.multipliers[i] = 0.0;
        return;
    };
    slope[i] = barrier.first_derivative(g);
    curvature[i] = match mode {
        BarrierCurvature::GaussNewton => barrier.second_derivative(g),
        BarrierCurvature::PrimalDual { step } => {
            let step = step.and_then(|(b, lengths)| Some((*b.of_row(late)?, lengths)));
            let z = match step {
                None => barrier.primal_multiplier(g),
                Some((step_barrier, lengths)) => step_barrier.updated_multiplier(
                    kw.linearized_g[i],
                    kw.multipliers[i],
                    lengths,
                    g,
                    barrier,
                ),
            };
            kw.multipliers[i] = z;
            barrier.primal_dual_curvature(g, z)
        }
    };
    kw.linearized_g[i] = g;
}

/// Marks the rows of a knot whose input Jacobian is zero: at knot 0, where
/// the state is fixed, nothing the solver does can move them.
fn mark_fixed_rows(gu: &DMatrix<f64>, fixed: &mut [bool]) {
    let nc = gu.nrows();
    for (i, f) in fixed.iter_mut().enumerate() {
        *f = (0..gu.ncols()).all(|j| gu[(i, j)] == 0.0);
    }
    debug_assert_eq!(fixed.len(), nc);
}

/// Derivatives of one knot plus the barrier terms, computed in the
/// thread's `scratch`; the knot keeps what later phases read. Returns
/// whether every derivative is finite.
#[allow(
    clippy::too_many_arguments,
    reason = "the knot's point, its buffers, the thread's scratch and the barrier"
)]
pub(crate) fn linearize_knot<P: Problem>(
    problem: &P,
    knot: usize,
    terminal: bool,
    x: &DVector<f64>,
    u: &DVector<f64>,
    kw: &mut KnotWork<P::KnotData>,
    scratch: &mut LinearizeScratch,
    barrier: &StageBarrier,
    mode: BarrierCurvature,
    order: Order,
) -> bool {
    kw.prefetch_linearize(problem, knot);
    let nc = kw.nc;
    if nc == 0 {
        // Without constraint rows the knot's own buffers have the problem's
        // shape: no scratch and no copy.
        problem.linearize(knot, x, u, &mut kw.data, &mut kw.derivs);
        if !derivatives_finite(&kw.derivs, terminal, Order::Second, kw.fixed_pattern) {
            return false;
        }
        kw.sparse_dynamics = !terminal
            && compress_if_sparse(
                &kw.derivs.fx,
                &kw.derivs.fu,
                kw.fixed_pattern,
                &mut kw.fx_sparse,
                &mut kw.fu_sparse,
            );
        return terminal || gathered_finite(kw);
    }
    let LinearizeScratch {
        by_rows,
        barrier_slope,
        barrier_curvature,
        gx_columns,
        gu_columns,
        panel,
        compact_slope,
        compact_sigma,
        g_rows,
        left_out,
        column_groups,
    } = scratch;
    let rows = by_rows
        .iter_mut()
        .find(|r| r.nc == nc)
        .expect("a scratch for every row count of the horizon");
    let d = &mut rows.derivs;
    d.compact.set_shape(problem.compact_rows(knot));
    problem.linearize(knot, x, u, &mut kw.data, d);
    let mirrored = problem.mirrored_rows(knot);
    let ndx = d.cost_x.len();
    if knot == 0 && !terminal {
        mark_fixed_rows(&d.constraint_u, &mut kw.fixed_rows);
        mark_fixed_compact_rows(&d.compact, mirrored, ndx, &mut kw.fixed_rows);
    }
    let nu = d.cost_u.len();
    let slope = &mut barrier_slope[..nc];
    let curvature = &mut barrier_curvature[..nc];
    barrier_rows(d, kw, slope, curvature, barrier, mode);
    // Barrier terms `∇gᵀ w B′` and `∇gᵀ diag(σ) ∇g` over the Jacobians'
    // non-zero columns only: a constraint row usually involves a few of the
    // variables, and a row of an inactive constraint none.
    // The rows of `G` to read: all but the compact rows and their upper rows.
    let compact = d.compact.is_active();
    rows_outside_compact(&d.compact, mirrored, &mut left_out[..nc], g_rows);
    let gx = d.constraint_x.as_slice();
    // Every row read and few enough for a `u64` of row groups: the
    // gradient's dot products run on the columns' groups with a non-zero,
    // which the curvature's then reuse.
    let grouped = !compact && nc < PANEL_ROWS;
    let (gx_groups, gu_groups) = column_groups[..ndx + nu].split_at_mut(ndx);
    // The rows the panel curvature keeps, marked while the gradient reads them.
    let mut kept = (nc >= PANEL_ROWS && order == Order::Second).then(|| {
        let kept = &mut panel.kept[..nc];
        kept.fill(0);
        kept
    });
    if grouped {
        add_grouped_barrier_gradient(gx, slope, gx_columns, gx_groups, d.cost_x.as_mut_slice());
    } else {
        let gradient = d.cost_x.as_mut_slice();
        add_barrier_gradient(
            gx,
            slope,
            g_rows,
            (gx_columns, kept.as_deref_mut()),
            gradient,
        );
    }
    if !terminal {
        let gu = d.constraint_u.as_slice();
        if grouped {
            add_grouped_barrier_gradient(gu, slope, gu_columns, gu_groups, d.cost_u.as_mut_slice());
        } else {
            let gradient = d.cost_u.as_mut_slice();
            add_barrier_gradient(gu, slope, g_rows, (gu_columns, kept), gradient);
        }
    }
    let nk = d.compact.rows().len();
    let (compact_slope, compact_sigma) = (&mut compact_slope[..nk], &mut compact_sigma[..nk]);
    if compact {
        compact_row_terms(
            d.compact.rows(),
            mirrored,
            (slope, curvature),
            (compact_slope, compact_sigma),
        );
        add_compact_gradient(d, compact_slope, terminal);
    }
    if order == Order::First {
        if !derivatives_finite(d, terminal, Order::First, kw.fixed_pattern) {
            return false;
        }
        keep_first_order(d, kw, terminal);
        return terminal || gathered_finite(kw);
    }
    let gx = d.constraint_x.as_slice();
    // Whether a curvature was added to the lower triangles of `cost_xx`
    // and `cost_uu`, which are mirrored once after the last.
    let mut lower_added = true;
    if nc >= PANEL_ROWS {
        let columns = (gx_columns.as_slice(), gu_columns.as_slice());
        lower_added = add_panel_curvature(d, curvature, mirrored, columns, terminal, panel);
    } else {
        if !grouped {
            fill_row_groups(gx, nc, gx_columns, gx_groups);
            fill_row_groups(d.constraint_u.as_slice(), nc, gu_columns, gu_groups);
        }
        add_barrier_curvature(
            gx,
            curvature,
            gx_columns,
            (rows.scaled_gx.as_mut_slice(), gx_groups),
            d.cost_xx.as_mut_slice(),
        );
        if !terminal {
            let gu = d.constraint_u.as_slice();
            add_barrier_curvature(
                gu,
                curvature,
                gu_columns,
                (rows.scaled_gu.as_mut_slice(), gu_groups),
                d.cost_uu.as_mut_slice(),
            );
            let a = GroupedColumns {
                values: gu,
                columns: gu_columns,
                groups: gu_groups,
            };
            let b = GroupedColumns {
                values: rows.scaled_gx.as_slice(),
                columns: gx_columns,
                groups: gx_groups,
            };
            add_grouped_gram(d.cost_ux.as_mut_slice(), nu, nc, a, b, false);
        }
    }
    if compact {
        add_compact_curvature(d, compact_sigma, panel);
        lower_added = true;
    }
    if lower_added {
        mirror_hessians(d, terminal);
    }
    // The rows' own curvature, weighted by their multipliers.
    if let BarrierCurvature::PrimalDual { .. } = mode {
        for (s, z) in slope.iter_mut().zip(kw.multipliers.iter()) {
            *s = -z;
        }
    }
    problem.add_constraint_curvature(knot, x, u, &mut kw.data, slope, d);
    if !derivatives_finite(d, terminal, Order::Second, kw.fixed_pattern) {
        return false;
    }
    keep_derivatives(d, kw, terminal);
    terminal || gathered_finite(kw)
}

/// Whether the knot's gathered `F_x` and `F_u` are finite, with the
/// problem's fixed pattern: the check [`derivatives_finite`] leaves to
/// the entries stored (the others are zero), after [`keep_dynamics`].
fn gathered_finite<D>(kw: &KnotWork<D>) -> bool {
    !kw.fixed_pattern
        || all_finite(kw.fx_sparse.stored_values()) && all_finite(kw.fu_sparse.stored_values())
}

/// The mirrored pair's upper row of each compact row (`rows`, increasing),
/// or `None`, by one merge of the two increasing lists.
fn compact_partners<'a>(
    rows: &'a [usize],
    mirrored: &'a [MirroredRows],
) -> impl Iterator<Item = (usize, Option<usize>)> + 'a {
    let mut pairs = mirrored.iter().peekable();
    rows.iter().map(move |&r| {
        while pairs.next_if(|p| p.first + p.count <= r).is_some() {}
        let upper = pairs.peek().filter(|p| p.first <= r).map(|p| r + p.count);
        (r, upper)
    })
}

/// Each compact row's barrier slope and curvature, its upper row's folded
/// in (the upper row's Jacobian is the lower's negated: slope `s_lo − s_hi`,
/// curvature `σ_lo + σ_hi`).
fn compact_row_terms(
    rows: &[usize],
    mirrored: &[MirroredRows],
    (slope, curvature): (&[f64], &[f64]),
    (compact_slope, compact_sigma): (&mut [f64], &mut [f64]),
) {
    let terms = compact_slope.iter_mut().zip(compact_sigma.iter_mut());
    for ((r, upper), (s, c)) in compact_partners(rows, mirrored).zip(terms) {
        (*s, *c) = match upper {
            Some(h) => (slope[r] - slope[h], curvature[r] + curvature[h]),
            None => (slope[r], curvature[r]),
        };
    }
}

/// [`mark_fixed_rows`] for the compact rows (and their mirrored upper rows),
/// whose rows of `∂g/∂u` are zeros: fixed when their compact entries on
/// the input's columns are.
fn mark_fixed_compact_rows(
    compact: &CompactJacobian,
    mirrored: &[MirroredRows],
    ndx: usize,
    fixed: &mut [bool],
) {
    for (i, (r, upper)) in compact_partners(compact.rows(), mirrored).enumerate() {
        let is_fixed = compact
            .columns()
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c >= ndx)
            .all(|(j, _)| compact.get(i, j) == 0.0);
        fixed[r] = is_fixed;
        if let Some(h) = upper {
            fixed[h] = is_fixed;
        }
    }
}

/// Adds the compact rows' barrier gradient `Kᵀ slope` (`K` their compact
/// Jacobian) to `cost_x` and `cost_u`, a panel of columns at a time.
fn add_compact_gradient(d: &mut KnotDerivatives, slope: &[f64], terminal: bool) {
    const B: usize = dense::SYRK_BLOCK;
    let ndx = d.cost_x.len();
    let (values, columns) = (d.compact.values(), d.compact.columns());
    for (q, panel) in values.chunks_exact(B * slope.len()).enumerate() {
        let mut sum = [0.0; B];
        for (row, &s) in panel.as_chunks::<B>().0.iter().zip(slope) {
            for (sum, v) in sum.iter_mut().zip(row) {
                *sum += s * v;
            }
        }
        for (&c, v) in columns[q * B..].iter().zip(sum) {
            if c < ndx {
                d.cost_x[c] += v;
            } else if !terminal {
                d.cost_u[c - ndx] += v;
            }
        }
    }
}

/// Adds the compact rows' barrier curvature `Kᵀ diag(σ) K` (`σ` with the
/// mirrored upper rows folded in) to the Hessian blocks of `d` (the lower
/// triangles of `cost_xx` and `cost_uu`: [`mirror_hessians`]): the
/// compact block is stored in panels already, so only `K diag(σ)` is
/// written before the product.
fn add_compact_curvature(d: &mut KnotDerivatives, sigma: &[f64], panel: &mut RowPanel) {
    let nk = sigma.len();
    let KnotDerivatives {
        cost_xx,
        cost_uu,
        cost_ux,
        compact,
        ..
    } = d;
    let (values, columns) = (compact.values(), compact.columns());
    let mp = columns.len().next_multiple_of(dense::SYRK_BLOCK);
    let scaled = &mut panel.scaled[..mp * nk];
    // Row `r`'s entries of a panel sit at its chunk `r`.
    for (panel_scaled, panel_values) in scaled
        .chunks_exact_mut(dense::SYRK_BLOCK * nk)
        .zip(values.chunks_exact(dense::SYRK_BLOCK * nk))
    {
        let rows = panel_scaled
            .as_chunks_mut::<{ dense::SYRK_BLOCK }>()
            .0
            .iter_mut()
            .zip(panel_values.as_chunks::<{ dense::SYRK_BLOCK }>().0);
        for ((s, v), &sigma) in rows.zip(sigma) {
            // One row's eight entries as one vector (not a scatter across rows).
            *s = (f64x8::new(*v) * f64x8::splat(sigma)).to_array();
        }
    }
    dense::syrk_lower_panels(&mut panel.product, mp, nk, values, scaled);
    let hessian = (
        cost_xx.as_mut_slice(),
        cost_uu.as_mut_slice(),
        cost_ux.as_mut_slice(),
    );
    add_lower_product(hessian, columns, &panel.product, mp);
}

/// The row ranges of a knot's `G` outside its compact rows and their
/// mirrored upper rows (all of them, `0 … nc`, without compact rows), as
/// maximal runs; `left_out` is scratch, one entry per row.
fn rows_outside_compact(
    compact: &CompactJacobian,
    mirrored: &[MirroredRows],
    left_out: &mut [bool],
    ranges: &mut Vec<(usize, usize)>,
) {
    let nc = left_out.len();
    ranges.clear();
    if !compact.is_active() {
        ranges.push((0, nc));
        return;
    }
    left_out.fill(false);
    for (r, upper) in compact_partners(compact.rows(), mirrored) {
        left_out[r] = true;
        if let Some(h) = upper {
            left_out[h] = true;
        }
    }
    let mut start = None;
    for (r, &out) in left_out.iter().enumerate() {
        match (start, out) {
            (None, false) => start = Some(r),
            (Some(a), true) => {
                ranges.push((a, r));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        ranges.push((a, nc));
    }
}

/// Adds the barrier gradient `gᵀ slope` of one constraint Jacobian `g`
/// (`nc × n`, `nc = slope.len()`) on its rows `ranges` to `gradient`,
/// over `g`'s non-zero columns there, which it writes to `columns`. With
/// `kept` (one entry per row) it ORs into each row there its entries' bits
/// without the sign, which are non-zero where the row has a non-zero entry
/// (NaN included; [`add_panel_curvature`]), as it reads each column.
#[inline]
fn add_barrier_gradient(
    g: &[f64],
    slope: &[f64],
    ranges: &[(usize, usize)],
    (columns, mut kept): (&mut Vec<usize>, Option<&mut [u64]>),
    gradient: &mut [f64],
) {
    // `v != 0.0` as bits, so that the marking runs on vectors.
    const MAGNITUDE: u64 = !(1 << 63);
    let mut mark = |column: &[f64], a: usize, b: usize| {
        if let Some(kept) = kept.as_deref_mut() {
            for (k, v) in kept[a..b].iter_mut().zip(&column[a..b]) {
                *k |= v.to_bits() & MAGNITUDE;
            }
        }
    };
    let nc = slope.len();
    if let [(0, end)] = ranges
        && *end == nc
    {
        // Every row: the whole column at once.
        dense::nonzero_columns(g, nc, columns);
        for &i in columns.iter() {
            let column = &g[i * nc..(i + 1) * nc];
            gradient[i] += dense::dot(column, slope);
            mark(column, 0, nc);
        }
        return;
    }
    columns.clear();
    if nc == 0 {
        return;
    }
    for (i, column) in g.chunks_exact(nc).enumerate() {
        // Eight entries at a time without an exit per entry (vectorises).
        let nonzero = ranges.iter().any(|&(a, b)| {
            column[a..b]
                .chunks(8)
                .any(|c| c.iter().fold(false, |any, v| any | (*v != 0.0)))
        });
        if nonzero {
            columns.push(i);
            gradient[i] += ranges
                .iter()
                .map(|&(a, b)| dense::dot(&column[a..b], &slope[a..b]))
                .sum::<f64>();
            for &(a, b) in ranges {
                mark(column, a, b);
            }
        }
    }
}

/// Rows per lane group of [`dense::dot`]: it sums lane `l` over the rows
/// `r ≡ l mod 4` of the whole groups of four, then the rows past them in
/// one chain.
const DOT_LANES: usize = 4;

// A knot below [`PANEL_ROWS`] has at most 31 whole groups and a tail: one
// bit each in a `u64` ([`row_groups`]).
const _: () = assert!(PANEL_ROWS / DOT_LANES < 64);

/// The groups of [`DOT_LANES`] rows of a Jacobian column `column` (`nc <
/// PANEL_ROWS` rows) that hold a non-zero entry (NaN included): bit `q`
/// for rows `4q … 4q + 3`, bit `nc / 4` for the rows past the last whole group.
#[inline]
fn row_groups(column: &[f64]) -> u64 {
    let (groups, tail) = column.as_chunks::<DOT_LANES>();
    let mut bits = 0;
    for (q, group) in groups.iter().enumerate() {
        let nonzero = group.iter().fold(false, |any, v| any | (*v != 0.0));
        bits |= u64::from(nonzero) << q;
    }
    let nonzero = tail.iter().fold(false, |any, v| any | (*v != 0.0));
    bits | u64::from(nonzero) << groups.len()
}

/// Each of the `columns` of `g` (`nc` rows) its [`row_groups`] in `groups`.
fn fill_row_groups(g: &[f64], nc: usize, columns: &[usize], groups: &mut [u64]) {
    for &j in columns {
        groups[j] = row_groups(&g[j * nc..(j + 1) * nc]);
    }
}

/// [`add_barrier_gradient`] on every row of `g` (`nc × n`, `nc =
/// slope.len() <` [`PANEL_ROWS`]), each column's dot product on its
/// [`row_groups`] alone, four columns at a time ([`gram_block`]: bitwise
/// [`dense::dot`]'s), which it writes to `groups` (indexed by column).
fn add_grouped_barrier_gradient(
    g: &[f64],
    slope: &[f64],
    columns: &mut Vec<usize>,
    groups: &mut [u64],
    gradient: &mut [f64],
) {
    struct Gradient<'a> {
        g: &'a [f64],
        slope: &'a [f64],
        columns: &'a mut Vec<usize>,
        groups: &'a mut [u64],
        gradient: &'a mut [f64],
    }
    impl dense::Kernel for Gradient<'_> {
        type Output = ();
        #[inline(always)]
        fn run<I: dense::Isa>(self, isa: I) {
            let Gradient {
                g,
                slope,
                columns,
                groups,
                gradient,
            } = self;
            let nc = slope.len();
            columns.clear();
            if nc == 0 {
                return;
            }
            for (i, (column, groups)) in g.chunks_exact(nc).zip(groups.iter_mut()).enumerate() {
                *groups = row_groups(column);
                if *groups != 0 {
                    columns.push(i);
                }
            }
            // Every group of the slope (and its tail), against four columns at a time.
            let every = u64::MAX >> (63 - nc / DOT_LANES);
            let a = GroupedColumns {
                values: g,
                columns: &columns[..],
                groups: &*groups,
            };
            for block in columns.chunks(DOT_LANES) {
                let mut indices = [0; DOT_LANES];
                indices[..block.len()].copy_from_slice(block);
                let target = (&mut *gradient, 0, 0);
                gram_block(isa, target, (a, indices, block.len()), (slope, every));
            }
        }
    }
    debug_assert!(slope.len() < PANEL_ROWS);
    let kernel = Gradient {
        g,
        slope,
        columns,
        groups,
        gradient,
    };
    dense::run_on(dense::KernelPath::detected(), kernel);
}

/// Adds the barrier curvature `gᵀ diag(curvature) g` of one constraint
/// Jacobian `g` to the `n × n` `hessian`, over the non-zero `columns` that
/// [`add_barrier_gradient`] found, with their [`row_groups`] `groups`, on
/// and below the diagonal ([`mirror_hessians`]); `diag(curvature) g` stays
/// in `scaled` (on those columns).
#[inline]
fn add_barrier_curvature(
    g: &[f64],
    curvature: &[f64],
    columns: &[usize],
    (scaled, groups): (&mut [f64], &[u64]),
    hessian: &mut [f64],
) {
    let (nc, n) = (curvature.len(), hessian.len().isqrt());
    for &j in columns {
        let (column, out) = (&g[j * nc..(j + 1) * nc], &mut scaled[j * nc..(j + 1) * nc]);
        for ((o, v), c) in out.iter_mut().zip(column).zip(curvature) {
            *o = c * v;
        }
    }
    let a = GroupedColumns {
        values: g,
        columns,
        groups,
    };
    let b = GroupedColumns {
        values: scaled,
        columns,
        groups,
    };
    add_grouped_gram(hessian, n, nc, a, b, true);
}

/// Mirrors the lower triangles of `cost_xx` and (off the terminal knot)
/// `cost_uu`, to which the barrier curvature was added, onto their upper ones.
fn mirror_hessians(d: &mut KnotDerivatives, terminal: bool) {
    dense::mirror_lower(d.cost_xx.as_mut_slice(), d.cost_x.len());
    if !terminal {
        dense::mirror_lower(d.cost_uu.as_mut_slice(), d.cost_u.len());
    }
}

/// Columns of a column-major matrix with `nc` rows, with their
/// [`row_groups`] (indexed by column).
#[derive(Clone, Copy)]
struct GroupedColumns<'a> {
    values: &'a [f64],
    columns: &'a [usize],
    groups: &'a [u64],
}

/// `c[i + j m] += aᵢ · bⱼ` for `i` in `a`'s columns and `j` in `b`'s (on
/// and below the diagonal when `lower_only`), each dot product over the
/// row groups where its columns have a non-zero: bitwise what a dot
/// product per entry ([`dense::dot`]) sums, whose other groups add exact
/// zeros to the lanes (`fma(0, y, s) = s`), at a fraction of its work on a
/// knot's rows, most of which touch a few columns. Four entries of a
/// column of `c` at a time ([`gram_block`]), skipping the pairs without
/// a common group.
fn add_grouped_gram(
    c: &mut [f64],
    m: usize,
    nc: usize,
    a: GroupedColumns<'_>,
    b: GroupedColumns<'_>,
    lower_only: bool,
) {
    struct Gram<'a> {
        c: &'a mut [f64],
        m: usize,
        nc: usize,
        a: GroupedColumns<'a>,
        b: GroupedColumns<'a>,
        lower_only: bool,
    }
    impl dense::Kernel for Gram<'_> {
        type Output = ();
        #[inline(always)]
        fn run<I: dense::Isa>(self, isa: I) {
            let Gram {
                c,
                m,
                nc,
                a,
                b,
                lower_only,
            } = self;
            for &j in b.columns {
                let (bj, groups) = (&b.values[j * nc..(j + 1) * nc], b.groups[j]);
                let mut block = [0; DOT_LANES];
                let mut filled = 0;
                let pairs = a
                    .columns
                    .iter()
                    .filter(|&&i| !(lower_only && i < j) && a.groups[i] & groups != 0);
                for &i in pairs {
                    block[filled] = i;
                    filled += 1;
                    if filled == DOT_LANES {
                        gram_block(isa, (c, m, j), (a, block, filled), (bj, groups));
                        filled = 0;
                    }
                }
                if filled > 0 {
                    gram_block(isa, (c, m, j), (a, block, filled), (bj, groups));
                }
            }
        }
    }
    dense::run_on(
        dense::KernelPath::detected(),
        Gram {
            c,
            m,
            nc,
            a,
            b,
            lower_only,
        },
    );
}

/// `c[i + j m] += aᵢ · bⱼ` for the first `filled` columns `i` of `block`
/// (the others are padding, computed on `block[0]` and not stored), each
/// summed as [`dense::dot`] does: lane `l` over the rows `≡ l mod 4` of
/// the groups that `bⱼ` (`groups`) and any of the `aᵢ` have (a group of
/// zeros adds exact zeros), the four lanes of the four entries then added
/// after one transpose, `(l₀ + l₁) + (l₂ + l₃) + tail`.
#[inline(always)]
fn gram_block<I: dense::Isa>(
    isa: I,
    (c, m, j): (&mut [f64], usize, usize),
    (a, mut block, filled): (GroupedColumns<'_>, [usize; DOT_LANES], usize),
    (bj, groups): (&[f64], u64),
) {
    let nc = bj.len();
    for p in filled..DOT_LANES {
        block[p] = block[0];
    }
    let ai: [&[f64]; DOT_LANES] = std::array::from_fn(|p| &a.values[block[p] * nc..][..nc]);
    let union = block.iter().fold(0, |u, &i| u | a.groups[i]) & groups;
    let whole = nc / DOT_LANES;
    let group = |x: &[f64], q: usize| -> [f64; DOT_LANES] {
        x[q * DOT_LANES..(q + 1) * DOT_LANES]
            .try_into()
            .expect("a group")
    };
    let mut acc = [isa.splat4(0.0); DOT_LANES];
    let mut rest = union & !(1 << whole);
    while rest != 0 {
        let q = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        let y = isa.load4(group(bj, q));
        for (acc, x) in acc.iter_mut().zip(&ai) {
            *acc = isa.mul_add4(isa.load4(group(x, q)), y, *acc);
        }
    }
    let mut tail = isa.splat4(0.0);
    if union & (1 << whole) != 0 {
        for r in whole * DOT_LANES..nc {
            let x = isa.load4(std::array::from_fn(|p| ai[p][r]));
            tail = isa.mul_add4(x, isa.splat4(bj[r]), tail);
        }
    }
    let [l0, l1, l2, l3] = isa.transpose4(acc);
    let sums = isa.add4(isa.add4(isa.add4(l0, l1), isa.add4(l2, l3)), tail);
    for (&i, v) in block.iter().zip(isa.array4(sums)).take(filled) {
        c[i + j * m] += v;
    }
}

/// Adds the barrier curvature `Gᵀ diag(σ) G` of `G = [∂g/∂x ∂g/∂u]` to
/// the Hessian blocks of `d` (the lower triangles of `cost_xx` and
/// `cost_uu`: [`mirror_hessians`]) as one register-blocked product
/// ([`dense::syrk_lower_panels`]) over a dense panel `P`: the rows of `G` with a
/// non-zero entry, on its non-zero `columns` (of `∂g/∂x`, `∂g/∂u`, as
/// [`add_barrier_gradient`] found them on the rows it read), a mirrored pair's upper row
/// folded into its lower one with the curvature `σ_lo + σ_hi`. Rows of
/// ends in the air (zero Jacobians), rows without curvature (late rows
/// not yet in) and half of every two-sided bound then cost nothing, and
/// the product runs at the kernel's rate rather than one dot product per
/// entry. The rows with a non-zero entry are those that the gradient
/// marked in `panel.kept` ([`add_barrier_gradient`]). Returns whether it
/// added anything (a row and a column).
fn add_panel_curvature(
    d: &mut KnotDerivatives,
    curvature: &[f64],
    mirrored: &[MirroredRows],
    (gx_columns, gu_columns): (&[usize], &[usize]),
    terminal: bool,
    panel: &mut RowPanel,
) -> bool {
    let (nc, ndx) = (curvature.len(), d.cost_x.len());
    let (gx, gu) = (d.constraint_x.as_slice(), d.constraint_u.as_slice());
    let column = |c: usize| {
        if c < ndx {
            &gx[c * nc..(c + 1) * nc]
        } else {
            &gu[(c - ndx) * nc..(c - ndx + 1) * nc]
        }
    };
    let columns = &mut panel.columns;
    columns.clear();
    columns.extend_from_slice(gx_columns);
    if !terminal {
        columns.extend(gu_columns.iter().map(|&j| ndx + j));
    }
    let kept = &mut panel.kept[..nc];
    let sigma = &mut panel.sigma[..nc];
    sigma.copy_from_slice(curvature);
    for pair in mirrored {
        for lo in pair.first..pair.first + pair.count {
            let hi = lo + pair.count;
            // Exactly the negatives: the problem's promise, which the fold relies on.
            #[allow(clippy::float_cmp)]
            if cfg!(debug_assertions) {
                let mirrored = columns.iter().all(|&c| column(c)[hi] == -column(c)[lo]);
                assert!(mirrored, "rows {lo} and {hi} are declared mirrored");
            }
            sigma[lo] += sigma[hi];
            kept[hi] = 0;
        }
    }
    // A row without curvature (a late row not yet in) adds nothing. Each
    // row is written at the end and counted when kept (no branch per row).
    let rows = &mut panel.rows;
    rows.clear();
    rows.resize(nc, 0);
    let mut count = 0;
    for (r, (&k, &s)) in kept.iter().zip(sigma.iter()).enumerate() {
        rows[count] = r;
        count += usize::from((k != 0) & (s != 0.0));
    }
    rows.truncate(count);
    let hessian = (
        d.cost_xx.as_mut_slice(),
        d.cost_uu.as_mut_slice(),
        d.cost_ux.as_mut_slice(),
    );
    let buffers = (
        &mut *panel.transposed,
        &mut *panel.scaled,
        &mut *panel.product,
    );
    let zeros = &panel.zeros[..nc];
    let by_position = |k: usize| {
        if k < columns.len() {
            column(columns[k])
        } else {
            zeros
        }
    };
    add_rows_product(hessian, columns, by_position, rows, sigma, buffers)
}

/// Adds `Pᵀ diag(σ) P` to the lower triangles of the Hessian blocks `(xx,
/// uu, ux)`, `P` the rows `rows` of a Jacobian on its `columns` (of `G =
/// [∂g/∂x ∂g/∂u]`, increasing; `column(k)` the values of the `k`-th,
/// indexed by row, and zeros past the last), as one register-blocked
/// product ([`dense::syrk_lower_panels`]) over the rows packed in panels
/// (`transposed`, `scaled`), its lower triangle in `product`. Returns
/// whether there was a row and a column to add.
fn add_rows_product<'a>(
    hessian: (&mut [f64], &mut [f64], &mut [f64]),
    columns: &[usize],
    column: impl Fn(usize) -> &'a [f64],
    rows: &[usize],
    sigma: &[f64],
    (transposed, scaled, product): (&mut [f64], &mut [f64], &mut [f64]),
) -> bool {
    const B: usize = dense::SYRK_BLOCK;
    const _: () = assert!(B == 8, "a panel row is one eight-lane vector");
    let (nr, m) = (rows.len(), columns.len());
    if nr == 0 || m == 0 {
        return false;
    }
    // In panels of whole register blocks, padded with zero columns; each
    // panel's entries of one row are written side by side, as one vector.
    let mp = m.next_multiple_of(B);
    let (packed, scaled) = (&mut transposed[..mp * nr], &mut scaled[..mp * nr]);
    let panels = packed
        .chunks_exact_mut(B * nr)
        .zip(scaled.chunks_exact_mut(B * nr));
    for (q, (packed, scaled)) in panels.enumerate() {
        let values: [&[f64]; B] = std::array::from_fn(|i| column(q * B + i));
        let (packed, scaled) = (packed.as_chunks_mut::<B>().0, scaled.as_chunks_mut::<B>().0);
        for ((&r, p), s) in rows.iter().zip(packed).zip(scaled) {
            let v = f64x8::new(std::array::from_fn(|i| values[i][r]));
            *p = v.to_array();
            *s = (f64x8::splat(sigma[r]) * v).to_array();
        }
    }
    dense::syrk_lower_panels(product, mp, nr, packed, scaled);
    add_lower_product(hessian, columns, product, mp);
    true
}

/// Adds the lower triangle of `product` (`mp × mp`, on `columns` of `G`,
/// increasing) to the Hessian blocks `(xx, uu, ux)`: to the lower
/// triangles of `xx` and `uu` ([`mirror_hessians`]) and to all of `ux`.
fn add_lower_product(
    (xx, uu, ux): (&mut [f64], &mut [f64], &mut [f64]),
    columns: &[usize],
    product: &[f64],
    mp: usize,
) {
    let (ndx, nu, m) = (xx.len().isqrt(), uu.len().isqrt(), columns.len());
    // `columns` is increasing and the state's come first, so the lower
    // triangle holds `xx`'s and `uu`'s lower triangles and all of `ux`.
    let states = columns.partition_point(|&c| c < ndx);
    for (b, &cj) in columns.iter().enumerate() {
        let column = &product[b * mp..b * mp + m];
        if b < states {
            for (&ci, &v) in columns[b..states].iter().zip(&column[b..states]) {
                xx[ci + cj * ndx] += v;
            }
            for (&ci, &v) in columns[states..].iter().zip(&column[states..]) {
                ux[(ci - ndx) + cj * nu] += v;
            }
        } else {
            for (&ci, &v) in columns[b..].iter().zip(&column[b..]) {
                uu[(ci - ndx) + (cj - ndx) * nu] += v;
            }
        }
    }
}

/// Moves what the backward pass, the model along the step and the
/// corrections read into the knot by swapping buffers with the scratch
/// (the scratch gets the knot's stale ones, which the next linearisation
/// overwrites like any other knot's values).
fn keep_derivatives<D>(d: &mut KnotDerivatives, kw: &mut KnotWork<D>, terminal: bool) {
    let kept = &mut kw.derivs;
    std::mem::swap(&mut kept.cost_x, &mut d.cost_x);
    std::mem::swap(&mut kept.cost_xx, &mut d.cost_xx);
    kw.sparse_dynamics = false;
    if !terminal {
        std::mem::swap(&mut kept.cost_u, &mut d.cost_u);
        std::mem::swap(&mut kept.cost_uu, &mut d.cost_uu);
        std::mem::swap(&mut kept.cost_ux, &mut d.cost_ux);
        keep_dynamics(d, kw);
    }
}

/// [`keep_derivatives`] for a first-order linearisation: the gradients
/// and the transitions; the kept Hessian blocks are left as they were.
fn keep_first_order<D>(d: &mut KnotDerivatives, kw: &mut KnotWork<D>, terminal: bool) {
    let kept = &mut kw.derivs;
    std::mem::swap(&mut kept.cost_x, &mut d.cost_x);
    if !terminal {
        std::mem::swap(&mut kept.cost_u, &mut d.cost_u);
        keep_dynamics(d, kw);
    }
}

/// Moves `F_x` and `F_u` into the knot: compressed when mostly zero,
/// else by swapping buffers with the scratch.
fn keep_dynamics<D>(d: &mut KnotDerivatives, kw: &mut KnotWork<D>) {
    kw.sparse_dynamics = compress_if_sparse(
        &d.fx,
        &d.fu,
        kw.fixed_pattern,
        &mut kw.fx_sparse,
        &mut kw.fu_sparse,
    );
    if !kw.sparse_dynamics {
        std::mem::swap(&mut kw.derivs.fx, &mut d.fx);
        std::mem::swap(&mut kw.derivs.fu, &mut d.fu);
    }
}

/// Whether `F_x` (`ndx × ndx`) and `F_u` (`ndx × nu`) with these many
/// non-zeros run their products over the non-zeros.
pub(crate) fn sparse_enough(ndx: usize, nu: usize, fx_nonzeros: usize, fu_nonzeros: usize) -> bool {
    !dense::is_small(ndx, nu)
        && fx_nonzeros <= ndx * ndx / SPARSE_SHARE
        && fu_nonzeros <= ndx * nu / SPARSE_SHARE
}

/// Stores `F_x` and `F_u` without their zeros when both are mostly zero
/// (identity and zero rows of states that only integrate their inputs), for
/// every product with F until the next linearisation; returns whether it
/// did. With the problem's pattern (`fixed_pattern`, sparse enough when the
/// workspace was built) it gathers the pattern's entries instead of
/// looking for the non-zeros.
fn compress_if_sparse(
    fx: &DMatrix<f64>,
    fu: &DMatrix<f64>,
    fixed_pattern: bool,
    fx_sparse: &mut SparseColumns,
    fu_sparse: &mut SparseColumns,
) -> bool {
    if fixed_pattern {
        fx_sparse.gather(fx.as_slice());
        fu_sparse.gather(fu.as_slice());
        return true;
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::CompactRows;

    /// The barrier gradient and curvature on row groups are bit for bit
    /// the sums of one [`dense::dot`] per entry over every row, for a
    /// Jacobian whose rows touch a few columns each, with a zero column,
    /// groups of zeros and rows past the last whole group.
    #[test]
    fn the_grouped_barrier_terms_are_the_dense_dot_products() {
        let (ndx, nu, nc) = (9, 7, 34);
        let value = |i: usize, j: usize| ((i * 7 + j * 13) as f64 * 0.37).sin();
        // Row r touches x columns r % 4 and 4 + r / 10 (column 8 never), and
        // u column r / 5 (rows 10..15 none).
        let gx = DMatrix::from_fn(nc, ndx, |r, j| {
            let on = j == r % 4 || j == 4 + r / 10;
            if on { value(r, j) } else { 0.0 }
        });
        let gu = DMatrix::from_fn(nc, nu, |r, j| {
            let on = j == r / 5 && r / 5 != 2;
            if on { value(r, 20 + j) } else { 0.0 }
        });
        let slope: Vec<f64> = (0..nc).map(|r| value(r, 40)).collect();
        let sigma: Vec<f64> = (0..nc).map(|r| 0.1 + value(r, 50).abs()).collect();
        let column = |g: &DMatrix<f64>, j: usize| g.column(j).iter().copied().collect::<Vec<_>>();
        let scaled = |g: &DMatrix<f64>, j: usize| -> Vec<f64> {
            column(g, j)
                .iter()
                .zip(&sigma)
                .map(|(v, s)| s * v)
                .collect()
        };
        let start = |n: usize, m: usize, seed: usize| {
            DMatrix::from_fn(n, m, |i, j| 1.0 + value(i + seed, j))
        };
        let (mut gradient_x, mut gradient_u) = (start(ndx, 1, 0), start(nu, 1, 3));
        let (mut xx, mut uu, mut ux) = (start(ndx, ndx, 5), start(nu, nu, 7), start(nu, ndx, 9));
        let (mut want_gx, mut want_gu) = (gradient_x.clone(), gradient_u.clone());
        let (mut want_xx, mut want_uu, mut want_ux) = (xx.clone(), uu.clone(), ux.clone());
        let nonzero = |g: &DMatrix<f64>, j: usize| g.column(j).iter().any(|v| *v != 0.0);
        for i in (0..ndx).filter(|&i| nonzero(&gx, i)) {
            want_gx[i] += dense::dot(&column(&gx, i), &slope);
            for j in (0..=i).filter(|&j| nonzero(&gx, j)) {
                want_xx[(i, j)] += dense::dot(&column(&gx, i), &scaled(&gx, j));
            }
        }
        for i in (0..nu).filter(|&i| nonzero(&gu, i)) {
            want_gu[i] += dense::dot(&column(&gu, i), &slope);
            for j in (0..=i).filter(|&j| nonzero(&gu, j)) {
                want_uu[(i, j)] += dense::dot(&column(&gu, i), &scaled(&gu, j));
            }
            for j in (0..ndx).filter(|&j| nonzero(&gx, j)) {
                want_ux[(i, j)] += dense::dot(&column(&gu, i), &scaled(&gx, j));
            }
        }
        // Both Hessian blocks end symmetric: their lower triangles mirrored.
        let mirror = |m: &mut DMatrix<f64>| m.fill_upper_triangle_with_lower_triangle();
        mirror(&mut want_xx);
        mirror(&mut want_uu);
        let (mut x_columns, mut u_columns) = (Vec::new(), Vec::new());
        let (mut x_groups, mut u_groups) = (vec![0; ndx], vec![0; nu]);
        let (gx_s, gu_s) = (gx.as_slice(), gu.as_slice());
        add_grouped_barrier_gradient(
            gx_s,
            &slope,
            &mut x_columns,
            &mut x_groups,
            gradient_x.as_mut_slice(),
        );
        add_grouped_barrier_gradient(
            gu_s,
            &slope,
            &mut u_columns,
            &mut u_groups,
            gradient_u.as_mut_slice(),
        );
        assert_eq!(x_columns, (0..8).collect::<Vec<_>>(), "column 8 is zero");
        assert_eq!(u_groups[2], 0, "u column 2 is zero");
        let (mut scaled_x, mut scaled_u) = (vec![0.0; nc * ndx], vec![0.0; nc * nu]);
        add_barrier_curvature(
            gx_s,
            &sigma,
            &x_columns,
            (&mut scaled_x, &x_groups),
            xx.as_mut_slice(),
        );
        add_barrier_curvature(
            gu_s,
            &sigma,
            &u_columns,
            (&mut scaled_u, &u_groups),
            uu.as_mut_slice(),
        );
        let a = GroupedColumns {
            values: gu_s,
            columns: &u_columns,
            groups: &u_groups,
        };
        let b = GroupedColumns {
            values: &scaled_x,
            columns: &x_columns,
            groups: &x_groups,
        };
        add_grouped_gram(ux.as_mut_slice(), nu, nc, a, b, false);
        dense::mirror_lower(xx.as_mut_slice(), ndx);
        dense::mirror_lower(uu.as_mut_slice(), nu);
        let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&gradient_x), bits(&want_gx), "∂g/∂xᵀ slope");
        assert_eq!(bits(&gradient_u), bits(&want_gu), "∂g/∂uᵀ slope");
        assert_eq!(bits(&xx), bits(&want_xx), "xx");
        assert_eq!(bits(&uu), bits(&want_uu), "uu");
        assert_eq!(bits(&ux), bits(&want_ux), "ux");
    }

    /// The panel's `Gᵀ diag(σ) G` equals the dense product, blocks `xx`,
    /// `uu` and `ux`, for a Jacobian with zero rows, zero columns, rows
    /// without curvature and mirrored pairs (whose upper rows the panel
    /// never reads), over a whole block of columns and a padded one.
    #[test]
    fn the_panel_curvature_is_the_dense_barrier_curvature() {
        let (ndx, nu, nc) = (7, 6, 150);
        let mut d = KnotDerivatives::zeros(ndx, nu, nc);
        let value = |i: usize, j: usize| ((i * 7 + j * 13) as f64 * 0.37).sin();
        let mirrored = [
            MirroredRows { first: 0, count: 1 },
            MirroredRows {
                first: 10,
                count: 3,
            },
            MirroredRows {
                first: 100,
                count: 20,
            },
        ];
        let upper = |i: usize| {
            mirrored
                .iter()
                .find(|m| (m.first + m.count..m.first + 2 * m.count).contains(&i))
                .map(|m| i - m.count)
        };
        for i in 0..nc {
            // Every fifth row zero (an end in the air, with its upper row),
            // x column 2 and u column 4 zero.
            let lower = upper(i);
            let zero = lower.unwrap_or(i) % 5 == 3;
            for j in (0..ndx).filter(|&j| j != 2 && !zero) {
                d.constraint_x[(i, j)] = lower.map_or(value(i, j), |r| -value(r, j));
            }
            for j in (0..nu).filter(|&j| j != 4 && !zero) {
                d.constraint_u[(i, j)] = lower.map_or(value(i, 20 + j), |r| -value(r, 20 + j));
            }
        }
        // Every seventh row (with its upper row) without curvature: a late row not yet in.
        let inactive = |i: usize| upper(i).unwrap_or(i) % 7 == 5;
        let sigma: Vec<f64> = (0..nc)
            .map(|i| {
                if inactive(i) {
                    0.0
                } else {
                    0.1 + value(i, 99).abs()
                }
            })
            .collect();
        let g = DMatrix::from_fn(nc, ndx + nu, |i, j| {
            if j < ndx {
                d.constraint_x[(i, j)]
            } else {
                d.constraint_u[(i, j - ndx)]
            }
        });
        let expected =
            g.transpose() * DMatrix::from_diagonal(&DVector::from_vec(sigma.clone())) * &g;
        let mut panel = RowPanel::new(ndx, nu, nc);
        let (mut gx_columns, mut gu_columns) = (Vec::new(), Vec::new());
        // The gradient (of a zero slope) finds the columns and marks the rows.
        let (all, slope) = ([(0, nc)], vec![0.0; nc]);
        for (g, columns, gradient) in [
            (&d.constraint_x, &mut gx_columns, &mut d.cost_x),
            (&d.constraint_u, &mut gu_columns, &mut d.cost_u),
        ] {
            let marked = (columns, Some(&mut panel.kept[..]));
            add_barrier_gradient(g.as_slice(), &slope, &all, marked, gradient.as_mut_slice());
        }
        let columns = (gx_columns.as_slice(), gu_columns.as_slice());
        let added = add_panel_curvature(&mut d, &sigma, &mirrored, columns, false, &mut panel);
        assert!(added, "rows and columns to add");
        mirror_hessians(&mut d, false);
        let kept = (0..nc).filter(|&i| upper(i).is_none() && i % 5 != 3 && !inactive(i));
        assert_eq!(
            panel.rows,
            kept.collect::<Vec<_>>(),
            "zero rows, rows without curvature and upper rows left out"
        );
        let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * (1.0 + want.abs());
        for i in 0..ndx + nu {
            for j in 0..ndx + nu {
                let got = match (i < ndx, j < ndx) {
                    (true, true) => d.cost_xx[(i, j)],
                    (false, false) => d.cost_uu[(i - ndx, j - ndx)],
                    (false, true) => d.cost_ux[(i - ndx, j)],
                    (true, false) => d.cost_ux[(j - ndx, i)],
                };
                assert!(
                    close(got, expected[(i, j)]),
                    "({i}, {j}): {got} vs {}",
                    expected[(i, j)]
                );
            }
        }
    }

    /// The compact rows' barrier gradient and curvature (their upper rows
    /// folded in as the lower rows' negatives) plus the panel's and the
    /// gradient over the other rows (those alone read in `G`) equal the dense `Gᵀ slope` and `Gᵀ diag(σ) G` of the
    /// whole Jacobian to 1e-12, rows without curvature and unpaired
    /// compact rows included.
    #[test]
    fn the_compact_rows_give_the_dense_barrier_terms() {
        let (ndx, nu, nc) = (7, 6, 140);
        let value = |i: usize, j: usize| ((i * 11 + j * 5) as f64 * 0.29).cos();
        let mirrored = [
            MirroredRows { first: 0, count: 2 },
            MirroredRows {
                first: 40,
                count: 3,
            },
            MirroredRows {
                first: 60,
                count: 3,
            },
        ];
        // Compact: rows 40..43 (paired, their uppers 43..46), 61 (paired
        // with 64), 80..90 (unpaired), on a few columns of G.
        let compact = CompactRows {
            rows: (40..43).chain([61]).chain(80..90).collect(),
            columns: vec![0, 3, 4, ndx + 1, ndx + 5],
        };
        let lower_of = |i: usize| {
            mirrored
                .iter()
                .find(|m| (m.first + m.count..m.first + 2 * m.count).contains(&i))
                .map(|m| i - m.count)
        };
        let in_compact = |i: usize| compact.rows.contains(&lower_of(i).unwrap_or(i));
        let full = DMatrix::from_fn(nc, ndx + nu, |i, j| {
            let r = lower_of(i).unwrap_or(i);
            let sign = if lower_of(i).is_some() { -1.0 } else { 1.0 };
            if in_compact(i) && !compact.columns.contains(&j) {
                0.0
            } else {
                sign * value(r, j)
            }
        });
        let slope: Vec<f64> = (0..nc).map(|i| value(i, 77) - 0.5).collect();
        let sigma: Vec<f64> = (0..nc)
            .map(|i| {
                if i % 9 == 4 {
                    0.0
                } else {
                    0.1 + value(i, 99).abs()
                }
            })
            .collect();
        let expected_h =
            full.transpose() * DMatrix::from_diagonal(&DVector::from_vec(sigma.clone())) * &full;
        let expected_g = full.transpose() * DVector::from_vec(slope.clone());

        // G without the compact rows (and their upper rows), and the compact block.
        let mut d = KnotDerivatives {
            compact: CompactJacobian::with_capacity(nc, ndx + nu),
            ..KnotDerivatives::zeros(ndx, nu, nc)
        };
        d.compact.set_shape(Some(&compact));
        for i in (0..nc).filter(|&i| !in_compact(i)) {
            for j in 0..ndx {
                d.constraint_x[(i, j)] = full[(i, j)];
            }
            for j in 0..nu {
                d.constraint_u[(i, j)] = full[(i, ndx + j)];
            }
        }
        let nk = compact.rows.len();
        for (j, &c) in compact.columns.iter().enumerate() {
            for (i, &r) in compact.rows.iter().enumerate() {
                let at = d.compact.index(i, j);
                d.compact.values_mut()[at] = full[(r, c)];
            }
        }
        // The rows of G read: all but 40..46, 61, 64 and 80..90.
        let (mut left_out, mut g_rows) = (vec![false; nc], Vec::new());
        rows_outside_compact(&d.compact, &mirrored, &mut left_out, &mut g_rows);
        assert_eq!(g_rows, [(0, 40), (46, 61), (62, 64), (65, 80), (90, nc)]);
        let mut panel = RowPanel::new(ndx, nu, nc);
        let (mut gx_columns, mut gu_columns) = (Vec::new(), Vec::new());
        add_barrier_gradient(
            d.constraint_x.as_slice(),
            &slope,
            &g_rows,
            (&mut gx_columns, Some(&mut panel.kept[..])),
            d.cost_x.as_mut_slice(),
        );
        add_barrier_gradient(
            d.constraint_u.as_slice(),
            &slope,
            &g_rows,
            (&mut gu_columns, Some(&mut panel.kept[..])),
            d.cost_u.as_mut_slice(),
        );
        let (mut compact_slope, mut compact_sigma) = (vec![0.0; nk], vec![0.0; nk]);
        compact_row_terms(
            &compact.rows,
            &mirrored,
            (&slope, &sigma),
            (&mut compact_slope, &mut compact_sigma),
        );
        add_compact_gradient(&mut d, &compact_slope, false);
        let columns = (gx_columns.as_slice(), gu_columns.as_slice());
        add_panel_curvature(&mut d, &sigma, &mirrored, columns, false, &mut panel);
        add_compact_curvature(&mut d, &compact_sigma, &mut panel);
        mirror_hessians(&mut d, false);

        let close = |got: f64, want: f64| (got - want).abs() <= 1e-12 * (1.0 + want.abs());
        for i in 0..ndx + nu {
            let got = if i < ndx {
                d.cost_x[i]
            } else {
                d.cost_u[i - ndx]
            };
            assert!(
                close(got, expected_g[i]),
                "gradient {i}: {got} vs {}",
                expected_g[i]
            );
            for j in 0..ndx + nu {
                let got = match (i < ndx, j < ndx) {
                    (true, true) => d.cost_xx[(i, j)],
                    (false, false) => d.cost_uu[(i - ndx, j - ndx)],
                    (false, true) => d.cost_ux[(i - ndx, j)],
                    (true, false) => d.cost_ux[(j - ndx, i)],
                };
                let want = expected_h[(i, j)];
                assert!(close(got, want), "({i}, {j}): {got} vs {want}");
            }
        }
    }
}
