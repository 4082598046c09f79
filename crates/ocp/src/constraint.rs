//! The inequality constraints `g(x_k, u_k) ≥ 0` of one interval (docs/problem.md,
//! section 5) and their Jacobians.
//!
//! Rows, in order ([`RowLayout`], the one table of them): the duration
//! range (2), then per end the kinematic box in the base frame (6), the
//! stiffness range (2), the friction cone (1) and the sole's moment bounds
//! (6); then, when a surface has an extent, per end `E` extent rows (`E`
//! the most edges of any surface). These hold at the interval's start.
//! Inside the interval, per end: the friction and moment rows at the
//! [`HULL_PIECES`]` × 2` points of [`sbcd_model::hull`], whose convex hull
//! holds the CoM's whole path (the rows are convex in the force, so they
//! then hold everywhere in the interval, its end included); the box at
//! [`BOX_SAMPLES`] of the transition's rotation sub-step boundaries (the
//! end included; [`box_sample_boundary`]), with the CoM, the base and the
//! end where the plan has them then, on its lifted swing path
//! (`p_l + s v_l + h e_z`, [`sbcd_model::swing`]); the extent rows at
//! the end (`p_l + τ v_l`; they are linear in `s`, so start and end cover
//! the interval); and, for an end in the air, the clearance rows: at
//! [`CLEARANCE_SAMPLES`] fractions `r_j` of the interval, the signed
//! distance of the lifted path from every surface's solid
//! ([`Surface::solid_distance`]: step edges, walls, rails). All but the
//! box and the clearance concern an end in contact; for an end in the air
//! they are inactive (`g = 1`, zero Jacobian), and so are the extent rows
//! beyond its surface's edges and the clearance rows of an end in contact.
//!
//! An extent row keeps the end inside edge `i` of its surface's polygon:
//! with `q = (x̂ᵀ(p_l − o), ŷᵀ(p_l − o))` the end in the surface frame, `n_i`
//! the edge's inward normal and `a_i` its first vertex,
//! `g = n_iᵀ (q − a_i) − margin ≥ 0`.
//!
//! Wrench rows use the world-frame wrench of end `l` at a CoM `p_j` (the
//! interval's start, or a hull point `p + α v + β a₀`),
//! `f = m λ² (p_j − p_l − r)`, `η = m λ² η̂`, expressed in the contact
//! surface's frame `S` (columns: tangent x, tangent y, normal), and at a
//! hull point divided by the weight `m g` (so `f` and `ς` in fractions of
//! it, `η` in metres; [`ConstraintContext::wrench_unit`]):
//!
//! ```text
//! friction:  μ f_z − sqrt(f_x² + f_y² + ς²)                   ≥ 0
//! moments:   η_x − c_y,min f_z,  c_y,max f_z − η_x,
//!            η_y + c_x,max f_z, −c_x,min f_z − η_y,
//!            η_z + μ_z f_z,      μ_z f_z − η_z                 ≥ 0
//! ```
//!
//! where `η = c × f` for a centre of pressure `c` on the sole gives
//! `η_x = c_y f_z` and `η_y = −c_x f_z`.

use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};
use sbcd_solver::{CompactJacobian, CompactRows, KnotDerivatives, MirroredRows};

use crate::contact::{ContactSequence, Surface};
use crate::definition::{EndLimits, Limits};
use sbcd_model::hull::{ComPoint, com_hull, com_hull_values};
use sbcd_model::layout::{InputView, Layout, StateView, input, tangent};
use sbcd_model::so3;
use sbcd_model::wrench::{Aggregates, Wrench, WrenchJacobians, end_wrench, end_wrench_jacobians};
use sbcd_model::{Boundary, BoundaryJacobian};

/// Rows for the duration range.
pub const DURATION_ROWS: usize = 2;
/// Rows per end: box 6, stiffness 2, friction 1, moments 6.
pub const ROWS_PER_END: usize = 15;
/// First box row within an end's block.
pub const BOX: usize = 0;
/// First stiffness row within an end's block.
pub const STIFFNESS: usize = 6;
/// The friction row within an end's block.
pub const FRICTION: usize = 8;
/// First moment row within an end's block.
pub const MOMENT: usize = 9;
/// Rows of the kinematic box.
pub const BOX_ROWS: usize = 6;
/// Rows of the wrench at one point: friction 1, then moments 6.
pub const WRENCH_ROWS: usize = 7;
/// Pieces `K` of each interval whose hull points carry wrench rows (two
/// points per piece; docs/problem.md, section 5 gives the measurement).
pub const HULL_PIECES: usize = 2;
/// Hull points per interval.
pub const HULL_POINTS: usize = 2 * HULL_PIECES;
/// Box samples per interval, at the rotation sub-step boundaries
/// [`box_sample_boundary`] (the end included; docs/problem.md, section 5
/// gives the measurement).
pub const BOX_SAMPLES: usize = 16;

/// The sub-step boundary of box sample `j < M` in an interval of `n_div`
/// rotation sub-steps: the first at or after `(j + 1) τ / M`, so that with
/// the default `n_div = M` the samples are every boundary `1 … n_div`, at
/// a multiple of `M` a subset of them at `s_j = (j + 1) τ / M`, and with
/// fewer sub-steps some boundaries carry two samples. The samples are the
/// plan's own rotation (its sub-steps), never a transition of their own.
pub const fn box_sample_boundary(j: usize, n_div: usize) -> usize {
    ((j + 1) * n_div).div_ceil(BOX_SAMPLES)
}

/// Clearance samples per interval, at the fractions `r_j = (j + ½)/M_c`
/// of the interval, `j = 0 … M_c − 1` (never at a lift-off or touchdown,
/// where the path touches its surface; docs/problem.md, section 5 gives
/// the measurement).
pub const CLEARANCE_SAMPLES: usize = 8;

/// The fraction `r_j = s_j/τ` of the interval at clearance sample `j`.
pub fn clearance_fraction(j: usize) -> f64 {
    (j as f64 + 0.5) / CLEARANCE_SAMPLES as f64
}

/// What a run of rows constrains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// `τ` in its range (always active).
    Duration,
    /// The kinematic box (always active).
    Box,
    /// `λ_l` in its range (in contact).
    Stiffness,
    /// The friction cone (in contact).
    Friction,
    /// The centre-of-pressure and torsion bounds (in contact).
    Moment,
    /// The surface's extent, one row per edge (in contact, edges of its surface).
    Extent,
    /// An end's clearance from every surface's solid on its lifted swing
    /// path, one row per surface (in the air).
    Clearance,
}

/// A named run of rows: where in an interval's rows, what and whose.
#[derive(Debug, Clone, PartialEq)]
pub struct RowBlock {
    /// The name, as the derivative check and the log print it
    /// (`ends[0].friction`, `ends[1].hull[0].moment`, `ends[0].box_at[3]`, …).
    pub name: String,
    /// First row.
    pub first: usize,
    /// Number of rows.
    pub count: usize,
    /// What they constrain.
    pub kind: RowKind,
    /// The end (`None` for the duration).
    pub end: Option<usize>,
}

/// The one table of an interval's rows: every offset and every block.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowLayout {
    /// Number of ends.
    pub n_ends: usize,
    /// Extent rows per end (the most edges of any surface).
    pub extent_rows: usize,
    /// Whether the rows inside the interval exist (after the start's).
    pub interior: bool,
    /// Surfaces: clearance rows per clearance sample (inside the interval).
    pub surfaces: usize,
}

impl RowLayout {
    /// Rows of one interval.
    pub const fn rows(&self) -> usize {
        let start = DURATION_ROWS + (ROWS_PER_END + self.extent_rows) * self.n_ends;
        if self.interior {
            start
                + (self.extent_rows
                    + HULL_POINTS * WRENCH_ROWS
                    + BOX_SAMPLES * BOX_ROWS
                    + CLEARANCE_SAMPLES * self.surfaces)
                    * self.n_ends
        } else {
            start
        }
    }
    /// Whether `row` is a row inside the interval (past the start's rows).
    pub const fn is_interior_row(&self, row: usize) -> bool {
        self.interior && row >= DURATION_ROWS + (ROWS_PER_END + self.extent_rows) * self.n_ends
    }
    /// First row of end `l`'s block at the interval's start.
    pub const fn end_row(&self, l: usize) -> usize {
        DURATION_ROWS + ROWS_PER_END * l
    }
    /// First extent row of end `l` at the interval's start.
    pub const fn extent_row(&self, l: usize) -> usize {
        DURATION_ROWS + ROWS_PER_END * self.n_ends + self.extent_rows * l
    }
    /// Whether `row` is a wrench row (friction or moment) at the interval's start.
    pub const fn is_start_wrench_row(&self, row: usize) -> bool {
        let first = DURATION_ROWS;
        if row < first || row >= first + ROWS_PER_END * self.n_ends {
            return false;
        }
        (row - first) % ROWS_PER_END >= FRICTION
    }
    /// First row (friction, then moments) of end `l` at hull point `j`.
    pub const fn hull_row(&self, l: usize, j: usize) -> usize {
        DURATION_ROWS
            + (ROWS_PER_END + self.extent_rows) * self.n_ends
            + (HULL_POINTS * l + j) * WRENCH_ROWS
    }
    /// First box row of end `l` at box sample `j` ([`box_sample_boundary`]).
    pub const fn box_row(&self, l: usize, j: usize) -> usize {
        DURATION_ROWS
            + (ROWS_PER_END + self.extent_rows + HULL_POINTS * WRENCH_ROWS) * self.n_ends
            + (BOX_SAMPLES * l + j) * BOX_ROWS
    }
    /// First extent row of end `l` at the interval's end.
    pub const fn end_extent_row(&self, l: usize) -> usize {
        DURATION_ROWS
            + (ROWS_PER_END + self.extent_rows + HULL_POINTS * WRENCH_ROWS + BOX_SAMPLES * BOX_ROWS)
                * self.n_ends
            + self.extent_rows * l
    }
    /// First clearance row (one per surface) of end `l` at clearance sample `j`.
    pub const fn clearance_row(&self, l: usize, j: usize) -> usize {
        DURATION_ROWS
            + (ROWS_PER_END
                + 2 * self.extent_rows
                + HULL_POINTS * WRENCH_ROWS
                + BOX_SAMPLES * BOX_ROWS)
                * self.n_ends
            + (CLEARANCE_SAMPLES * l + j) * self.surfaces
    }

    /// Every block, in row order.
    pub fn blocks(&self) -> Vec<RowBlock> {
        let block = |name: String, first, count, kind, end| RowBlock {
            name,
            first,
            count,
            kind,
            end,
        };
        let mut out = vec![block(
            "duration".into(),
            0,
            DURATION_ROWS,
            RowKind::Duration,
            None,
        )];
        for l in 0..self.n_ends {
            let at = self.end_row(l);
            out.push(block(
                format!("ends[{l}].box"),
                at + BOX,
                BOX_ROWS,
                RowKind::Box,
                Some(l),
            ));
            out.push(block(
                format!("ends[{l}].stiffness"),
                at + STIFFNESS,
                FRICTION - STIFFNESS,
                RowKind::Stiffness,
                Some(l),
            ));
            out.push(block(
                format!("ends[{l}].friction"),
                at + FRICTION,
                1,
                RowKind::Friction,
                Some(l),
            ));
            out.push(block(
                format!("ends[{l}].moment"),
                at + MOMENT,
                ROWS_PER_END - MOMENT,
                RowKind::Moment,
                Some(l),
            ));
        }
        let extents = |out: &mut Vec<RowBlock>, suffix: &str, first: &dyn Fn(usize) -> usize| {
            if self.extent_rows > 0 {
                for l in 0..self.n_ends {
                    out.push(block(
                        format!("ends[{l}].extent{suffix}"),
                        first(l),
                        self.extent_rows,
                        RowKind::Extent,
                        Some(l),
                    ));
                }
            }
        };
        extents(&mut out, "", &|l| self.extent_row(l));
        if !self.interior {
            return out;
        }
        for l in 0..self.n_ends {
            for j in 0..HULL_POINTS {
                let at = self.hull_row(l, j);
                out.push(block(
                    format!("ends[{l}].hull[{j}].friction"),
                    at,
                    1,
                    RowKind::Friction,
                    Some(l),
                ));
                out.push(block(
                    format!("ends[{l}].hull[{j}].moment"),
                    at + 1,
                    WRENCH_ROWS - 1,
                    RowKind::Moment,
                    Some(l),
                ));
            }
        }
        for l in 0..self.n_ends {
            for j in 0..BOX_SAMPLES {
                out.push(block(
                    format!("ends[{l}].box_at[{j}]"),
                    self.box_row(l, j),
                    BOX_ROWS,
                    RowKind::Box,
                    Some(l),
                ));
            }
        }
        extents(&mut out, "_at_end", &|l| self.end_extent_row(l));
        for l in (0..self.n_ends).filter(|_| self.surfaces > 0) {
            for j in 0..CLEARANCE_SAMPLES {
                out.push(block(
                    format!("ends[{l}].clearance[{j}]"),
                    self.clearance_row(l, j),
                    self.surfaces,
                    RowKind::Clearance,
                    Some(l),
                ));
            }
        }
        out
    }

    /// The two-sided bounds among the rows, as the solver's mirrored row
    /// pairs (the upper rows' Jacobians are the lower rows' negated, at
    /// every point): the duration range, every box (the start's and the
    /// samples': lower x, y, z, then upper) and every stiffness range. The
    /// moment rows bound `η` between multiples of `f_z` that differ, so
    /// they are no such pairs.
    pub fn mirrored_rows(&self) -> Vec<MirroredRows> {
        let mut out = Vec::new();
        self.fill_mirrored_rows(&mut out);
        out
    }

    /// [`RowLayout::mirrored_rows`] into `out`, which keeps its capacity
    /// (turning the rows inside the intervals off and on again allocates
    /// nothing).
    pub fn fill_mirrored_rows(&self, out: &mut Vec<MirroredRows>) {
        let pair = |first, count| MirroredRows { first, count };
        out.clear();
        out.push(pair(0, 1));
        for l in 0..self.n_ends {
            out.push(pair(self.end_row(l) + BOX, BOX_ROWS / 2));
            out.push(pair(self.end_row(l) + STIFFNESS, 1));
        }
        for l in (0..self.n_ends).filter(|_| self.interior) {
            for j in 0..BOX_SAMPLES {
                out.push(pair(self.box_row(l, j), BOX_ROWS / 2));
            }
        }
    }

    /// The box samples' lower rows as the solver's compact rows
    /// ([`CompactRows`]; none with the rows inside the intervals off): per
    /// end `l` and sample `j`, rows `box_row(l, j) …` + 3, on the columns
    /// a box sample can touch: the CoM, base, velocity and momentum
    /// tangent, every end's position, the duration, and every end's
    /// velocity, stiffness, CMP offset and moment. Compact row
    /// `3 (M l + j) + i` is row `box_row(l, j) + i`; their upper rows are
    /// the mirrored pairs'. `position` gets each column of `G` its place
    /// among the compact columns (`usize::MAX` where none). Keeps the
    /// capacity of both.
    pub fn fill_compact_rows(&self, out: &mut CompactRows, position: &mut Vec<usize>) {
        let layout = Layout::new(self.n_ends);
        let ndx = layout.ndx();
        out.rows.clear();
        out.columns.clear();
        for l in (0..self.n_ends).filter(|_| self.interior) {
            for j in 0..BOX_SAMPLES {
                out.rows
                    .extend(self.box_row(l, j)..self.box_row(l, j) + BOX_ROWS / 2);
            }
        }
        if self.interior {
            out.columns.extend(tangent::COM..tangent::TIME);
            for e in 0..self.n_ends {
                let first = layout.tangent_end(e) + tangent::END_POSITION;
                out.columns.extend(first..first + 3);
            }
            out.columns.push(ndx + input::DURATION);
            for e in 0..self.n_ends {
                let first = ndx + layout.input_end(e);
                out.columns
                    .extend(first + input::VELOCITY..first + input::VELOCITY + 3);
                out.columns
                    .extend(first + input::STIFFNESS..first + input::PER_END);
            }
        }
        position.clear();
        position.resize(ndx + layout.nu(), usize::MAX);
        for (k, &c) in out.columns.iter().enumerate() {
            position[c] = k;
        }
    }

    /// What row `row` constrains, whose it is, and its index within its
    /// block (an extent row's edge); `None` past the last row. Arithmetic
    /// on the table, no allocation.
    pub const fn row_kind(&self, row: usize) -> Option<(RowKind, Option<usize>, usize)> {
        let (n, e) = (self.n_ends, self.extent_rows);
        if row >= self.rows() {
            return None;
        }
        if row < DURATION_ROWS {
            return Some((RowKind::Duration, None, row));
        }
        let mut r = row - DURATION_ROWS;
        if r < ROWS_PER_END * n {
            let within = r % ROWS_PER_END;
            let kind = if within < STIFFNESS {
                RowKind::Box
            } else if within < FRICTION {
                RowKind::Stiffness
            } else if within == FRICTION {
                RowKind::Friction
            } else {
                RowKind::Moment
            };
            return Some((kind, Some(r / ROWS_PER_END), within));
        }
        r -= ROWS_PER_END * n;
        if r < e * n {
            return Some((RowKind::Extent, Some(r / e), r % e));
        }
        r -= e * n;
        if r < HULL_POINTS * WRENCH_ROWS * n {
            let within = r % WRENCH_ROWS;
            let kind = if within == 0 {
                RowKind::Friction
            } else {
                RowKind::Moment
            };
            return Some((kind, Some(r / (HULL_POINTS * WRENCH_ROWS)), within));
        }
        r -= HULL_POINTS * WRENCH_ROWS * n;
        if r < BOX_SAMPLES * BOX_ROWS * n {
            return Some((
                RowKind::Box,
                Some(r / (BOX_SAMPLES * BOX_ROWS)),
                r % BOX_ROWS,
            ));
        }
        r -= BOX_SAMPLES * BOX_ROWS * n;
        if r < e * n {
            return Some((RowKind::Extent, Some(r / e), r % e));
        }
        r -= e * n;
        let per_end = CLEARANCE_SAMPLES * self.surfaces;
        if r < per_end * n {
            return Some((RowKind::Clearance, Some(r / per_end), r % self.surfaces));
        }
        None
    }
}

/// Number of rows of an interval with `n_ends` ends, `extent_rows`
/// extent rows per end, and the rows inside the interval when `interior`
/// (with clearance rows against `surfaces` surfaces).
pub const fn rows(n_ends: usize, extent_rows: usize, interior: bool, surfaces: usize) -> usize {
    RowLayout {
        n_ends,
        extent_rows,
        interior,
        surfaces,
    }
    .rows()
}

/// First extent row of end `l` (after every end's block).
pub const fn extent_row(n_ends: usize, extent_rows: usize, l: usize) -> usize {
    DURATION_ROWS + ROWS_PER_END * n_ends + extent_rows * l
}

/// First row of end `l`'s block.
pub const fn end_row(l: usize) -> usize {
    DURATION_ROWS + ROWS_PER_END * l
}

/// The fixed data the rows need.
pub struct ConstraintContext<'a> {
    /// Layout of the state and input.
    pub layout: Layout,
    /// Robot mass (kg).
    pub mass: f64,
    /// Gravity `g_z` (m/s²).
    pub gravity: f64,
    /// The model's regulariser `ε` (1/s).
    pub epsilon: f64,
    /// Per-end kinematic and sole limits.
    pub ends: &'a [EndLimits],
    /// Duration, stiffness and contact limits.
    pub limits: &'a Limits,
    /// Contact sequence.
    pub contacts: &'a ContactSequence,
    /// Each surface's frame (columns: tangent x, tangent y, normal).
    pub surface_frames: &'a [Matrix3<f64>],
    /// The surfaces (their extents).
    pub surfaces: &'a [Surface],
    /// Extent rows per end: the most edges of any surface.
    pub extent_rows: usize,
    /// Seconds of interval 0 that ran before its knot (the phase clock,
    /// [`crate::SbcdProblem::set_first_interval_elapsed`]).
    pub first_interval_elapsed: f64,
    /// Whether interval 0 is a running phase committed to its input
    /// ([`crate::SbcdProblem::set_running_input_anchor`]).
    pub first_input_committed: bool,
    /// Whether the rows inside the interval are on (off: inactive, `g = 1`).
    pub interior: bool,
    /// Peak lift `H` of the swing paths (m, [`sbcd_model::swing`]).
    pub swing_height: f64,
}

impl ConstraintContext<'_> {
    /// Seconds of interval `interval`'s phase run before its knot: the
    /// phase clock for interval 0, 0 for the others.
    pub fn elapsed(&self, interval: usize) -> f64 {
        if interval == 0 {
            self.first_interval_elapsed
        } else {
            0.0
        }
    }

    /// Whether interval `interval`'s wrench rows at its start are left out
    /// (inactive, `g = 1`): in a running phase committed to its input,
    /// `x_0` is a point inside the interval, and the rows held for that
    /// input where it began. Without the rows inside the intervals the
    /// problem constrains the forces at interval starts only, so a sample at
    /// the replan's instant would be a row the phase-start problem did not
    /// have, and one the committed input cannot meet if the forces leave
    /// the cone inside the interval (docs/problem.md, section 5, "Phase
    /// clock"). A running phase free to change its input keeps them: they
    /// are the start rows of the input it now chooses.
    pub fn start_wrench_rows_past(&self, interval: usize) -> bool {
        interval == 0 && self.first_input_committed && !self.interior
    }

    /// The factor the wrench rows are multiplied by: 1 at the interval's
    /// start (`inside` false: N, N m), `1/(m g)` at the hull points (fractions of
    /// the weight, and metres for the moments), where the force moves with
    /// the state up to `cosh(λ̄τ)` times more; in newtons, their relaxed
    /// barrier's curvature `w/δ²` there defeats the factorisation
    /// (docs/problem.md, section 5 gives the measurement).
    pub fn wrench_unit(&self, inside: bool) -> f64 {
        if !inside {
            1.0
        } else {
            1.0 / (self.mass * self.gravity.abs())
        }
    }

    /// The table of rows.
    pub fn row_layout(&self) -> RowLayout {
        RowLayout {
            n_ends: self.layout.n_ends,
            extent_rows: self.extent_rows,
            interior: self.interior,
            surfaces: self.surfaces.len(),
        }
    }
    /// Rows of one interval.
    pub fn rows(&self) -> usize {
        self.row_layout().rows()
    }
}

/// Box sample `j` ([`box_sample_boundary`]): the CoM and the base at its
/// sub-step boundary, from the interval's one transition evaluation
/// ([`sbcd_model::Sbcd::boundary`]), and with Jacobians their rows
/// ([`sbcd_model::Sbcd::boundary_jacobian`]).
pub struct BoxSample<'a> {
    /// `s/τ`, the CoM `p(s)` and the base `q(s)`.
    pub at: Boundary,
    /// `∂(p(s), θ(s))/∂(x_k, u_k)`.
    pub jacobian: Option<&'a BoundaryJacobian>,
}

/// Where the box samples' Jacobians go when the solver takes them compact
/// ([`RowLayout::fill_compact_rows`]): the compact block and each column
/// of `G`'s place in it.
pub struct CompactBoxRows<'a> {
    /// The compact rows' Jacobians (active, in the layout's shape).
    pub jacobian: &'a mut CompactJacobian,
    /// Each column of `G = [∂g/∂x ∂g/∂u]`'s compact column.
    pub position: &'a [usize],
}

/// Writes the rows of interval `interval` into `g` and, when given, their
/// Jacobians into `jacobians` (`∂g/∂x` is `rows × ndx`, `∂g/∂u` is
/// `rows × nu`; both are overwritten). `samples` are the [`BOX_SAMPLES`]
/// boundaries inside the interval (with their Jacobians when `jacobians`
/// is given; read only when the rows inside the interval are on). With
/// `compact`, the box samples' Jacobians go there instead, their rows of
/// `jacobians` neither written nor zeroed (the solver reads them nowhere:
/// [`KnotDerivatives::zeros`] leaves them zero).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    x: &[f64],
    u: &[f64],
    samples: &[BoxSample<'_>],
    g: &mut DVector<f64>,
    mut jacobians: Option<(&mut DMatrix<f64>, &mut DMatrix<f64>)>,
    mut compact: Option<CompactBoxRows<'_>>,
) {
    assert_eq!(samples.len(), BOX_SAMPLES, "one boundary per box sample");
    let layout = ctx.layout;
    let rows = ctx.row_layout();
    let state = StateView::new(x);
    let inputs = InputView::new(u);
    if let Some((gx, gu)) = jacobians.as_mut() {
        // Every row but the compact box samples', a column at a time.
        let nc = gx.nrows();
        let (first, last) = if compact.is_some() {
            (rows.box_row(0, 0), rows.box_row(layout.n_ends, 0))
        } else {
            (nc, nc)
        };
        for column in gx
            .as_mut_slice()
            .chunks_exact_mut(nc)
            .chain(gu.as_mut_slice().chunks_exact_mut(nc))
        {
            column[..first].fill(0.0);
            column[last..].fill(0.0);
        }
    }

    let tau = inputs.duration();
    let elapsed = ctx.elapsed(interval);
    let [tau_min, tau_max] = crate::problem::duration_range(ctx.limits.duration, elapsed);
    g[0] = tau - tau_min;
    g[1] = tau_max - tau;
    if let Some((_, gu)) = jacobians.as_mut() {
        gu[(0, input::DURATION)] = 1.0;
        gu[(1, input::DURATION)] = -1.0;
    }

    let aggregates = Aggregates::new(x, u, ctx.epsilon, ctx.gravity);
    // The hull points carry rows only inside the intervals; their partials
    // only where the Jacobians are asked for.
    let mut hull = [ComPoint::default(); HULL_POINTS];
    if ctx.interior {
        let points = if jacobians.is_some() {
            com_hull
        } else {
            com_hull_values
        };
        points(
            aggregates.stiffness_sq,
            tau,
            elapsed,
            HULL_PIECES,
            &mut hull,
        );
    }
    let interior = Interior {
        state: &state,
        inputs: &inputs,
        aggregates: &aggregates,
    };

    // The base's rotation at the start, shared by the ends' box rows.
    let start_rotation = rotation_of(&state.base());
    if ctx.interior {
        box_sample_rows(
            ctx,
            interval,
            &state,
            &inputs,
            samples,
            g,
            &mut jacobians,
            &mut compact,
        );
    }
    for l in 0..layout.n_ends {
        let row = rows.end_row(l);
        let end_position = state.end_position(l);

        // Kinematic box at the start (the samples' are above).
        box_rows(
            ctx,
            l,
            (&state, &start_rotation),
            row + BOX,
            g,
            jacobians.as_mut().map(|(gx, _)| &mut **gx),
        );
        let swing = ctx.contacts.swing_interval(interval, l);
        if ctx.interior {
            clearance_rows(
                ctx,
                l,
                x,
                u,
                (ctx.contacts.in_contact(interval, l), swing),
                rows.clearance_row(l, 0),
                g,
                jacobians.as_mut(),
            );
        }

        // Extent at the start and at the end (`p_l + τ v_l`).
        let at_end = end_position + inputs.end_velocity(l) * tau;
        let (first, last) = (rows.extent_row(l), rows.end_extent_row(l));
        match jacobians.as_mut() {
            Some((gx, gu)) => {
                let moved = (&mut **gu, tau, inputs.end_velocity(l));
                extent_rows(
                    ctx,
                    interval,
                    l,
                    &end_position,
                    first,
                    g,
                    Some((&mut **gx, None)),
                );
                if ctx.interior {
                    extent_rows(
                        ctx,
                        interval,
                        l,
                        &at_end,
                        last,
                        g,
                        Some((&mut **gx, Some(moved))),
                    );
                }
            }
            None => {
                extent_rows(ctx, interval, l, &end_position, first, g, None);
                if ctx.interior {
                    extent_rows(ctx, interval, l, &at_end, last, g, None);
                }
            }
        }

        let Some(surface) = ctx.contacts.surface(interval, l) else {
            for i in STIFFNESS..ROWS_PER_END {
                g[row + i] = 1.0;
            }
            for j in (0..HULL_POINTS).filter(|_| ctx.interior) {
                let first = rows.hull_row(l, j);
                for i in 0..WRENCH_ROWS {
                    g[first + i] = 1.0;
                }
            }
            continue;
        };
        let frame = &ctx.surface_frames[surface];

        // Stiffness range.
        let stiffness = inputs.stiffness(l);
        let i_stiffness = layout.input_end(l) + input::STIFFNESS;
        g[row + STIFFNESS] = stiffness;
        g[row + STIFFNESS + 1] = ctx.limits.stiffness_max - stiffness;
        if let Some((_, gu)) = jacobians.as_mut() {
            gu[(row + STIFFNESS, i_stiffness)] = 1.0;
            gu[(row + STIFFNESS + 1, i_stiffness)] = -1.0;
        }

        // The wrench rows at the start, then at the hull points.
        if ctx.start_wrench_rows_past(interval) {
            g.as_mut_slice()[row + FRICTION..row + FRICTION + WRENCH_ROWS].fill(1.0);
        } else {
            wrench_rows(
                ctx,
                &interior,
                l,
                frame,
                None,
                row + FRICTION,
                g,
                jacobians.as_mut(),
            );
        }
        for (j, point) in hull.iter().enumerate().filter(|_| ctx.interior) {
            let first = rows.hull_row(l, j);
            wrench_rows(
                ctx,
                &interior,
                l,
                frame,
                Some(point),
                first,
                g,
                jacobians.as_mut(),
            );
        }
    }
}

/// What the wrench rows at a point inside the interval read.
struct Interior<'a> {
    state: &'a StateView<'a>,
    inputs: &'a InputView<'a>,
    aggregates: &'a Aggregates,
}

/// The friction row and the six moment rows of end `l` at the CoM
/// `point` (`p + α v + β a₀`; `None`: the start, `p`), into rows `first …`
/// (friction, then moments). A hull point at the start (a piece a remainder
/// has run) is still a hull point: its rows are in units of `m g`.
#[allow(clippy::too_many_arguments)]
fn wrench_rows(
    ctx: &ConstraintContext<'_>,
    at: &Interior<'_>,
    l: usize,
    frame: &Matrix3<f64>,
    point: Option<&ComPoint>,
    first: usize,
    g: &mut DVector<f64>,
    jacobians: Option<&mut (&mut DMatrix<f64>, &mut DMatrix<f64>)>,
) {
    let interior = point.is_some();
    let point = point.copied().unwrap_or_default();
    let point = &point;
    let (state, inputs, agg) = (at.state, at.inputs, at.aggregates);
    let (p, v, a0) = (state.com(), state.com_velocity(), agg.com_acceleration);
    let com = point.com(&p, &v, &a0);
    // The partials only where the Jacobians are asked for (not in a trial point).
    let end = EndTerms::of(state, inputs, l);
    let wrench = end.wrench(ctx.mass, &com);
    let unit = ctx.wrench_unit(interior);
    let force = frame.transpose() * wrench.force * unit;
    let moment = frame.transpose() * wrench.moment * unit;

    // Friction cone, smoothed at its apex by ς.
    let mu = ctx.limits.friction;
    let smoothing = ctx.limits.friction_smoothing * unit;
    let radius = (force.x * force.x + force.y * force.y + smoothing * smoothing).sqrt();
    g[first] = mu * force.z - radius;
    let dg_dforce_local = Vector3::new(-force.x / radius, -force.y / radius, mu);

    // Moments: each row is a·η_local + b·f_z.
    let limits = &ctx.ends[l];
    let [cx_min, cx_max] = limits.cop_x;
    let [cy_min, cy_max] = limits.cop_y;
    let mu_z = ctx.limits.torsion;
    let moment_rows: [(Vector3<f64>, f64); 6] = [
        (Vector3::x(), -cy_min),
        (-Vector3::x(), cy_max),
        (Vector3::y(), cx_max),
        (-Vector3::y(), -cx_min),
        (Vector3::z(), mu_z),
        (-Vector3::z(), mu_z),
    ];
    for (i, (a, b)) in moment_rows.iter().enumerate() {
        g[first + 1 + i] = a.dot(&moment) + b * force.z;
    }

    let Some((gx, gu)) = jacobians else {
        return;
    };
    let d = end.partials(ctx.mass, &com);
    let layout = ctx.layout;
    let mut put = |r: usize, dg_dforce: Vector3<f64>, dg_dmoment: Vector3<f64>| {
        // ∂f/∂p_j = −∂f/∂p_l = −∂f/∂r_l = m λ² I and ∂η/∂η̂ = m λ² I.
        let (dg_dforce, dg_dmoment) = (dg_dforce * unit, dg_dmoment * unit);
        let w = dg_dforce * d.force_position_gain;
        let iu = layout.input_end(l);
        let tg_end = layout.tangent_end(l) + tangent::END_POSITION;
        for j in 0..3 {
            gx[(r, tangent::COM + j)] = w[j];
            gx[(r, tg_end + j)] = -w[j];
            gu[(r, iu + input::CMP_OFFSET + j)] = -w[j];
            gu[(r, iu + input::MOMENT + j)] = d.moment_gain * dg_dmoment[j];
        }
        gu[(r, iu + input::STIFFNESS)] =
            dg_dforce.dot(&d.force_stiffness) + dg_dmoment.dot(&d.moment_stiffness);
        if !interior {
            return;
        }
        // Through p_j = p + α v + β a₀: ∂a₀/∂p = λ̄² I, ∂a₀/∂p_k = ∂a₀/∂r_k
        // = −λ_k² I, ∂a₀/∂λ_k = 2λ_k (p − p_k − r_k), ∂λ̄²/∂λ_k = 2λ_k.
        let (ls, beta) = (agg.stiffness_sq, point.beta);
        let along_v = w.dot(&v);
        let along_a0 = w.dot(&a0);
        for j in 0..3 {
            gx[(r, tangent::COM + j)] += w[j] * beta * ls;
            gx[(r, tangent::COM_VELOCITY + j)] = w[j] * point.alpha;
        }
        gu[(r, input::DURATION)] = point.alpha_tau * along_v + point.beta_tau * along_a0;
        for k in 0..layout.n_ends {
            let lambda = inputs.stiffness(k);
            let lsq = lambda * lambda;
            let ik = layout.input_end(k);
            let tk = layout.tangent_end(k) + tangent::END_POSITION;
            for j in 0..3 {
                gx[(r, tk + j)] -= w[j] * beta * lsq;
                gu[(r, ik + input::CMP_OFFSET + j)] -= w[j] * beta * lsq;
            }
            let offset = p - state.end_position(k) - inputs.cmp_offset(k);
            gu[(r, ik + input::STIFFNESS)] += 2.0
                * lambda
                * (beta * w.dot(&offset) + point.alpha_ls * along_v + point.beta_ls * along_a0);
        }
    };
    put(first, frame * dg_dforce_local, Vector3::zeros());
    let normal = frame.column(2).into_owned();
    for (i, (a, b)) in moment_rows.iter().enumerate() {
        put(first + 1 + i, normal * *b, frame * a);
    }
}

/// The box rows of end `l` at the state `x` (`box_min ≤ Rᵀ (p_l − p) ≤
/// box_max`; at an interval start the swing path has no lift) into rows
/// `first … first + 5`, with `∂g/∂x` when given.
fn box_rows(
    ctx: &ConstraintContext<'_>,
    l: usize,
    (state, rotation): (&StateView<'_>, &Matrix3<f64>),
    first: usize,
    g: &mut DVector<f64>,
    gx: Option<&mut DMatrix<f64>>,
) {
    let (com, end) = (state.com(), state.end_position(l));
    let values = box_values(ctx, l, &com, rotation, &end);
    for i in 0..BOX_ROWS {
        g[first + i] = values[i];
    }
    let Some(gx) = gx else {
        return;
    };
    let local = box_partials(&com, rotation, &end);
    let tg_end = ctx.layout.tangent_end(l) + tangent::END_POSITION;
    for i in 0..BOX_ROWS {
        for (c, block) in [
            (tangent::COM, &local.com),
            (tangent::BASE, &local.base),
            (tg_end, &local.end),
        ] {
            for j in 0..3 {
                gx[(first + i, c + j)] = block[(i, j)];
            }
        }
    }
}

/// The box rows of every end at every box sample, with their Jacobians
/// when `jacobians` is given (into `compact` when given, else into
/// `jacobians`' rows). The end is on its lifted path
/// ([`sbcd_model::swing`]; straight outside a swing); the lift is a
/// constant at the sample's fixed fraction. A sample's boundary Jacobian
/// is laid out once on the rows' columns ([`BoxColumns`]) for every end.
#[allow(clippy::too_many_arguments)]
fn box_sample_rows(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    state: &StateView<'_>,
    inputs: &InputView<'_>,
    samples: &[BoxSample<'_>],
    g: &mut DVector<f64>,
    jacobians: &mut Option<(&mut DMatrix<f64>, &mut DMatrix<f64>)>,
    compact: &mut Option<CompactBoxRows<'_>>,
) {
    let layout = ctx.layout;
    let rows = ctx.row_layout();
    let columns = BoxColumns {
        n_ends: layout.n_ends,
    };
    let tau = inputs.duration();
    let swings: [Option<sbcd_model::SwingInterval>; crate::MAX_ENDS] = std::array::from_fn(|l| {
        (l < layout.n_ends)
            .then(|| ctx.contacts.swing_interval(interval, l))
            .flatten()
    });
    // Only where the Jacobians are asked for (not in a trial point).
    let mut scratch = if jacobians.is_some() {
        Some(BoxScratch {
            chained: [[0.0; MAX_BOX_COLUMNS]; 6],
            added: [[0.0; MAX_BOX_COLUMNS]; BOX_ROWS / 2],
        })
    } else {
        None
    };
    let (count, ndx) = (columns.count(), layout.ndx());
    for (j, sample) in samples.iter().enumerate() {
        let at = &sample.at;
        let rotation = rotation_of(&at.base);
        let jacobian = sample.jacobian.zip(scratch.as_mut());
        if let Some((jacobian, scratch)) = jacobian {
            columns.lay_out(jacobian, &mut scratch.chained);
        }
        for l in 0..layout.n_ends {
            let first = rows.box_row(l, j);
            let lift = swings[l].map_or(0.0, |w| w.lift(ctx.swing_height, at.fraction));
            let end = state.end_position(l)
                + inputs.end_velocity(l) * (at.fraction * tau)
                + Vector3::z() * lift;
            let values = box_values(ctx, l, &at.com, &rotation, &end);
            g.as_mut_slice()[first..first + BOX_ROWS].copy_from_slice(&values);
            let (Some((gx, gu)), Some(scratch)) = (jacobians.as_mut(), scratch.as_mut()) else {
                continue;
            };
            if sample.jacobian.is_none() {
                continue;
            }
            let local = box_partials(&at.com, &rotation, &end);
            let end_motion = (at.fraction, tau, inputs.end_velocity(l));
            match compact.as_mut() {
                Some(c) => {
                    debug_assert_eq!(c.jacobian.columns().len(), count, "a box sample's columns");
                    let row = (BOX_SAMPLES * l + j) * (BOX_ROWS / 2);
                    let put = |i: usize, q: usize, entries: &[f64; PANEL]| {
                        let at = c.jacobian.index(row + i, q * PANEL);
                        c.jacobian.values_mut()[at..at + PANEL].copy_from_slice(entries);
                    };
                    sampled_box_jacobian(columns, l, &local, scratch, end_motion, put);
                }
                None => {
                    // The other ends' velocities are no column of these rows.
                    let put = |i: usize, q: usize, entries: &[f64; PANEL]| {
                        let span = q * PANEL..((q + 1) * PANEL).min(count);
                        for k in span.filter(|&k| !columns.other_velocity(k, l)) {
                            let (m, column) = match columns.column(k, &layout) {
                                c if c < ndx => (&mut **gx, c),
                                c => (&mut **gu, c - ndx),
                            };
                            m[(first + i, column)] = entries[k % PANEL];
                            m[(first + BOX_ROWS / 2 + i, column)] = -entries[k % PANEL];
                        }
                    };
                    sampled_box_jacobian(columns, l, &local, scratch, end_motion, put);
                }
            }
        }
    }
}

/// Most columns a box sample's rows touch ([`BoxColumns::count`] with the
/// most ends).
const MAX_BOX_COLUMNS: usize =
    (tangent::TIME + 1 + BOX_END_INPUTS * crate::MAX_ENDS + 3 * crate::MAX_ENDS)
        .next_multiple_of(PANEL);

/// Columns per panel of the compact rows ([`CompactJacobian::PANEL_COLUMNS`]).
const PANEL: usize = CompactJacobian::PANEL_COLUMNS;

/// A box sample's columns of an end's input: its velocity (3), then
/// [`BoundaryJacobian::end_input`]'s stiffness, CMP offset and moment (7).
const BOX_END_INPUTS: usize = 3 + (input::PER_END - input::STIFFNESS);

/// The columns of `G = [∂g/∂x ∂g/∂u]` a box sample's rows can touch, in
/// increasing order (the compact rows' columns,
/// [`RowLayout::fill_compact_rows`]): the state tangent's first 12 (`p, θ,
/// v, L`), every end's position (3), the duration, then per end its
/// velocity, stiffness, CMP offset and moment ([`BOX_END_INPUTS`]).
#[derive(Debug, Clone, Copy)]
struct BoxColumns {
    n_ends: usize,
}

impl BoxColumns {
    /// Number of columns.
    const fn count(self) -> usize {
        self.duration() + 1 + BOX_END_INPUTS * self.n_ends
    }
    /// First of end `e`'s position columns.
    const fn end_position(self, e: usize) -> usize {
        tangent::TIME + 3 * e
    }
    /// The duration's column.
    const fn duration(self) -> usize {
        self.end_position(self.n_ends)
    }
    /// First of end `e`'s input columns (its velocity's).
    const fn end_input(self, e: usize) -> usize {
        self.duration() + 1 + BOX_END_INPUTS * e
    }
    /// Whether column `k` is another end's velocity than end `l`'s (no
    /// column of end `l`'s rows).
    const fn other_velocity(self, k: usize, l: usize) -> bool {
        if k <= self.duration() {
            return false;
        }
        let (e, within) = (
            (k - self.end_input(0)) / BOX_END_INPUTS,
            (k - self.end_input(0)) % BOX_END_INPUTS,
        );
        e != l && within < 3
    }
    /// The column of `G` of column `k`.
    fn column(self, k: usize, layout: &Layout) -> usize {
        if k < tangent::TIME {
            k
        } else if k < self.duration() {
            let e = (k - tangent::TIME) / 3;
            layout.tangent_end(e) + tangent::END_POSITION + (k - tangent::TIME) % 3
        } else if k == self.duration() {
            layout.ndx() + input::DURATION
        } else {
            let (e, within) = (
                (k - self.end_input(0)) / BOX_END_INPUTS,
                (k - self.end_input(0)) % BOX_END_INPUTS,
            );
            let offset = if within < 3 {
                input::VELOCITY + within
            } else {
                input::STIFFNESS + within - 3
            };
            layout.ndx() + layout.input_end(e) + offset
        }
    }
    /// `jacobian`'s six rows on these columns, each row's entries side by
    /// side (the velocities' columns zero: the boundary does not move with
    /// them); the entries past the last column are left as they are (zero
    /// in a [`BoxScratch`]: the last panel's padding).
    fn lay_out(self, jacobian: &BoundaryJacobian, out: &mut [[f64; MAX_BOX_COLUMNS]; 6]) {
        for (r, row) in out.iter_mut().enumerate() {
            let row = &mut row[..self.count()];
            for c in 0..tangent::TIME {
                row[c] = jacobian.centre[(r, c)];
            }
            for e in 0..self.n_ends {
                let at = self.end_position(e);
                for c in 0..3 {
                    row[at + c] = jacobian.end_position[e][(r, c)];
                }
            }
            row[self.duration()] = jacobian.duration[r];
            for e in 0..self.n_ends {
                let at = self.end_input(e);
                row[at..at + 3].fill(0.0);
                for c in 0..BOX_END_INPUTS - 3 {
                    row[at + 3 + c] = jacobian.end_input[e][(r, c)];
                }
            }
        }
    }
}

/// A sample's boundary Jacobian laid out on the box rows' columns
/// ([`BoxColumns::lay_out`]), and the terms the end's own motion adds to
/// its three lower rows (zero but on its own columns).
struct BoxScratch {
    chained: [[f64; MAX_BOX_COLUMNS]; 6],
    added: [[f64; MAX_BOX_COLUMNS]; BOX_ROWS / 2],
}

/// The three lower box rows' Jacobian of end `l` at a box sample on its
/// [`BoxColumns`] (`local`, the rows' partials there; `scratch.chained`,
/// the boundary's Jacobian laid out on the columns), by the chain rule
/// through the boundary and the end's motion `p_l(s) = p_l + σ τ v_l`
/// (`end_motion = (σ, τ, v_l)`), into `put` a panel of
/// [`CompactJacobian::PANEL_COLUMNS`] columns of a row at a time (`put(i,
/// q, entries)`: row `i`, columns from `q P`; the last panel padded). The
/// upper rows' partials are their negatives. Each entry of `k b` (`k` the
/// rows' partials by the boundary's centre and base) is summed in the
/// order of nalgebra's product (`b`'s rows in turn, no fused
/// multiply-add), then the end's own term added (its position's `∂g/∂p_l`,
/// its velocity's `σ τ ∂g/∂p_l`, the duration's `∂g/∂p_l σ v_l`): the
/// bits of each entry, but for the sign of a zero.
fn sampled_box_jacobian(
    columns: BoxColumns,
    l: usize,
    local: &BoxJacobian,
    scratch: &mut BoxScratch,
    (sigma, tau, end_velocity): (f64, f64, Vector3<f64>),
    mut put: impl FnMut(usize, usize, &[f64; PANEL]),
) {
    let moved = end_velocity * sigma;
    let (position, velocity) = (columns.end_position(l), columns.end_input(l));
    for (i, added) in scratch.added.iter_mut().enumerate() {
        let end = |c: usize| local.end[(i, c)];
        added[columns.duration()] = end(0) * moved[0] + end(1) * moved[1] + end(2) * moved[2];
        for c in 0..3 {
            added[position + c] = end(c);
            added[velocity + c] = end(c) * (sigma * tau);
        }
    }
    let panels = columns.count().div_ceil(PANEL);
    for (i, added) in scratch.added.iter().enumerate() {
        let k: [f64; 6] = std::array::from_fn(|r| {
            if r < 3 {
                local.com[(i, r)]
            } else {
                local.base[(i, r - 3)]
            }
        });
        for q in 0..panels {
            let span = q * PANEL..(q + 1) * PANEL;
            let panel = |r: usize| -> &[f64] { &scratch.chained[r][span.clone()] };
            let mut entries = [0.0; PANEL];
            for (e, b) in entries.iter_mut().zip(panel(0)) {
                *e = k[0] * b;
            }
            for (r, &k) in k.iter().enumerate().skip(1) {
                for (e, b) in entries.iter_mut().zip(panel(r)) {
                    *e += k * b;
                }
            }
            for (e, a) in entries.iter_mut().zip(&added[span.clone()]) {
                *e += a;
            }
            put(i, q, &entries);
        }
    }
    for added in scratch.added.iter_mut() {
        added[columns.duration()] = 0.0;
        added[position..position + 3].fill(0.0);
        added[velocity..velocity + 3].fill(0.0);
    }
}

/// `∂g/∂(p, θ, p_l)` of the six box rows (6 × 3 each).
struct BoxJacobian {
    com: nalgebra::SMatrix<f64, 6, 3>,
    base: nalgebra::SMatrix<f64, 6, 3>,
    end: nalgebra::SMatrix<f64, 6, 3>,
}

/// The base's rotation matrix `R` at a box sample or at the start, once
/// for every end's box rows there.
fn rotation_of(base: &UnitQuaternion<f64>) -> Matrix3<f64> {
    base.to_rotation_matrix().into_inner()
}

/// The six box rows of end `l` with the CoM at `com`, the base's rotation
/// `rotation` ([`rotation_of`]) and the end at `end`.
fn box_values(
    ctx: &ConstraintContext<'_>,
    l: usize,
    com: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    end: &Vector3<f64>,
) -> [f64; BOX_ROWS] {
    let limits = &ctx.ends[l];
    let local = rotation.transpose() * (end - com);
    let mut values = [0.0; BOX_ROWS];
    for i in 0..3 {
        values[i] = local[i] - limits.box_min[i];
        values[3 + i] = limits.box_max[i] - local[i];
    }
    values
}

/// The partials of [`box_values`] at the same point.
fn box_partials(com: &Vector3<f64>, rotation: &Matrix3<f64>, end: &Vector3<f64>) -> BoxJacobian {
    let offset = end - com;
    // Left perturbation of the base: ∂(Rᵀ d)/∂θ = Rᵀ [d×].
    let d_local_d_theta = rotation.transpose() * so3::skew(&offset);
    let mut jac = BoxJacobian {
        com: nalgebra::SMatrix::zeros(),
        base: nalgebra::SMatrix::zeros(),
        end: nalgebra::SMatrix::zeros(),
    };
    for i in 0..3 {
        for j in 0..3 {
            let rt = rotation[(j, i)];
            jac.com[(i, j)] = -rt;
            jac.end[(i, j)] = rt;
            jac.base[(i, j)] = d_local_d_theta[(i, j)];
            jac.com[(3 + i, j)] = rt;
            jac.end[(3 + i, j)] = -rt;
            jac.base[(3 + i, j)] = -d_local_d_theta[(i, j)];
        }
    }
    jac
}

/// The extent rows of end `l` at `end_position`, into rows `first …`
/// (inactive in the air, or beyond its surface's edges). With a Jacobian,
/// `∂g/∂p_l`, and for the interval's end (`p_l + τ v_l`, given as
/// `(∂g/∂u, τ, v_l)`) also `∂g/∂v_l = τ ∂g/∂p_l` and `∂g/∂τ`.
#[allow(clippy::type_complexity)]
fn extent_rows(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    l: usize,
    end_position: &Vector3<f64>,
    first: usize,
    g: &mut DVector<f64>,
    jacobians: Option<(
        &mut DMatrix<f64>,
        Option<(&mut DMatrix<f64>, f64, Vector3<f64>)>,
    )>,
) {
    if ctx.extent_rows == 0 {
        return;
    }
    for i in 0..ctx.extent_rows {
        g[first + i] = 1.0;
    }
    let Some(s) = ctx.contacts.surface(interval, l) else {
        return;
    };
    let Some(extent) = &ctx.surfaces[s].extent else {
        return;
    };
    let frame = &ctx.surface_frames[s];
    let (x_axis, y_axis) = (frame.column(0), frame.column(1));
    let relative = end_position - ctx.surfaces[s].origin;
    let local = nalgebra::Vector2::new(x_axis.dot(&relative), y_axis.dot(&relative));
    let tg_end = ctx.layout.tangent_end(l) + tangent::END_POSITION;
    let iu = ctx.layout.input_end(l) + input::VELOCITY;
    let mut jacobians = jacobians;
    for i in 0..extent.vertices.len() {
        let (normal, point) = extent.edge(i);
        g[first + i] = normal.dot(&(local - point)) - extent.margin;
        if let Some((gx, moved)) = jacobians.as_mut() {
            let gradient = x_axis * normal.x + y_axis * normal.y;
            for j in 0..3 {
                gx[(first + i, tg_end + j)] = gradient[j];
            }
            if let Some((gu, tau, velocity)) = moved.as_mut() {
                for j in 0..3 {
                    gu[(first + i, iu + j)] = gradient[j] * *tau;
                }
                gu[(first + i, input::DURATION)] = gradient.dot(velocity);
            }
        }
    }
}

/// The clearance rows of end `l` into rows `first …`: at each clearance
/// sample `r_j`, the signed distance of the lifted path
/// `p̃ = p_l + r_j τ v_l + h(r_j) e_z` from every surface's solid
/// ([`Surface::solid_distance`]), one row per surface, in metres, for an
/// end in the air (inactive, `g = 1`, in contact). Outside a swing the
/// contact rows see (`swing` is `None`: a hand that never grasps, a swing
/// cut by the horizon) the path is straight, `h = 0`.
/// The lift is a constant at a fixed `r_j`, so `∂g/∂p_l = ∇d`,
/// `∂g/∂v_l = r_j τ ∇d` and `∂g/∂τ = r_j ∇d · v_l`.
#[allow(clippy::too_many_arguments)]
fn clearance_rows(
    ctx: &ConstraintContext<'_>,
    l: usize,
    x: &[f64],
    u: &[f64],
    (in_contact, swing): (bool, Option<sbcd_model::SwingInterval>),
    first: usize,
    g: &mut DVector<f64>,
    mut jacobians: Option<&mut (&mut DMatrix<f64>, &mut DMatrix<f64>)>,
) {
    let n_surfaces = ctx.surfaces.len();
    if in_contact {
        g.as_mut_slice()[first..first + CLEARANCE_SAMPLES * n_surfaces].fill(1.0);
        return;
    }
    let lift = |r: f64| swing.map_or(0.0, |w| w.lift(ctx.swing_height, r));
    let (state, inputs) = (StateView::new(x), InputView::new(u));
    let (tau, velocity) = (inputs.duration(), inputs.end_velocity(l));
    let tg_end = ctx.layout.tangent_end(l) + tangent::END_POSITION;
    let iu = ctx.layout.input_end(l) + input::VELOCITY;
    for j in 0..CLEARANCE_SAMPLES {
        let r = clearance_fraction(j);
        let lifted = state.end_position(l) + velocity * (r * tau) + Vector3::z() * lift(r);
        for (i, surface) in ctx.surfaces.iter().enumerate() {
            let row = first + j * n_surfaces + i;
            let (distance, gradient) = surface.solid_distance(&ctx.surface_frames[i], &lifted);
            g[row] = distance;
            if let Some((gx, gu)) = jacobians.as_mut() {
                for c in 0..3 {
                    gx[(row, tg_end + c)] = gradient[c];
                    gu[(row, iu + c)] = gradient[c] * (r * tau);
                }
                gu[(row, input::DURATION)] = r * gradient.dot(&velocity);
            }
        }
    }
}

/// End `l`'s position, stiffness, CMP offset and moment: what its wrench
/// at a CoM point reads.
struct EndTerms {
    position: Vector3<f64>,
    stiffness: f64,
    cmp_offset: Vector3<f64>,
    moment: Vector3<f64>,
}

impl EndTerms {
    #[inline]
    fn of(state: &StateView<'_>, inputs: &InputView<'_>, l: usize) -> Self {
        Self {
            position: state.end_position(l),
            stiffness: inputs.stiffness(l),
            cmp_offset: inputs.cmp_offset(l),
            moment: inputs.moment(l),
        }
    }

    /// The end's world-frame wrench with the CoM at `com`.
    #[inline]
    fn wrench(&self, mass: f64, com: &Vector3<f64>) -> Wrench {
        end_wrench(
            mass,
            com,
            &self.position,
            self.stiffness,
            &self.cmp_offset,
            &self.moment,
        )
    }

    /// The partials of [`EndTerms::wrench`].
    #[inline]
    fn partials(&self, mass: f64, com: &Vector3<f64>) -> WrenchJacobians {
        let (p, k) = (&self.position, self.stiffness);
        end_wrench_jacobians(mass, com, p, k, &self.cmp_offset, &self.moment)
    }
}

/// Columns of `∂f/∂x` and `∂f/∂u` of one end's force at a CoM point, as
/// `(index, ∂f/∂entry)` pairs (an index may repeat: the entries add up).
struct ForceColumns {
    x: [(usize, Vector3<f64>); 6 + 3 * crate::MAX_ENDS],
    x_len: usize,
    u: [(usize, Vector3<f64>); 1 + 4 * crate::MAX_ENDS],
    u_len: usize,
}

impl ForceColumns {
    fn new() -> Self {
        Self {
            x: [(0, Vector3::zeros()); 6 + 3 * crate::MAX_ENDS],
            x_len: 0,
            u: [(0, Vector3::zeros()); 1 + 4 * crate::MAX_ENDS],
            u_len: 0,
        }
    }
    fn push_x(&mut self, i: usize, d: Vector3<f64>) {
        self.x[self.x_len] = (i, d);
        self.x_len += 1;
    }
    fn push_u(&mut self, i: usize, d: Vector3<f64>) {
        self.u[self.u_len] = (i, d);
        self.u_len += 1;
    }
}

/// `∂f/∂(x, u)` of end `l`'s force `f = m λ_l² (p_j − p_l − r_l)` at the
/// CoM `p_j = p + α v + β a₀` (the rows' Jacobian, for the curvature).
/// Scalar columns (a component of `p`, `v`, `p_k`, `r_k`) are `∂f/∂entry`
/// along that axis, so they are written as one column per axis.
fn force_columns(
    ctx: &ConstraintContext<'_>,
    at: &Interior<'_>,
    l: usize,
    point: &ComPoint,
    c: &mut ForceColumns,
) {
    let layout = ctx.layout;
    let (state, inputs, agg) = (at.state, at.inputs, at.aggregates);
    let (p, v, a0) = (state.com(), state.com_velocity(), agg.com_acceleration);
    let lambda_l = inputs.stiffness(l);
    let gain = ctx.mass * lambda_l * lambda_l;
    let com = point.com(&p, &v, &a0);
    (c.x_len, c.u_len) = (0, 0);
    let axis = |j: usize| Vector3::ith(j, 1.0);
    let beta = point.beta;
    for j in 0..3 {
        c.push_x(
            tangent::COM + j,
            axis(j) * (gain * (1.0 + beta * agg.stiffness_sq)),
        );
        c.push_x(tangent::COM_VELOCITY + j, axis(j) * (gain * point.alpha));
    }
    c.push_u(
        input::DURATION,
        (v * point.alpha_tau + a0 * point.beta_tau) * gain,
    );
    for k in 0..layout.n_ends {
        let lambda = inputs.stiffness(k);
        let lsq = lambda * lambda;
        let own = if k == l { gain } else { 0.0 };
        let tk = layout.tangent_end(k) + tangent::END_POSITION;
        let ik = layout.input_end(k);
        for j in 0..3 {
            let along = axis(j) * (-(gain * beta * lsq) - own);
            c.push_x(tk + j, along);
            c.push_u(ik + input::CMP_OFFSET + j, along);
        }
        let offset = p - state.end_position(k) - inputs.cmp_offset(k);
        let mut d_lambda =
            (offset * beta + v * point.alpha_ls + a0 * point.beta_ls) * (2.0 * lambda * gain);
        if k == l {
            d_lambda +=
                (com - state.end_position(l) - inputs.cmp_offset(l)) * (2.0 * ctx.mass * lambda_l);
        }
        c.push_u(ik + input::STIFFNESS, d_lambda);
    }
}

/// Adds the friction rows' concave curvature, `Σ μ ∇²(−ρ)` with
/// `ρ = sqrt(f_x² + f_y² + ς²)` in the surface frame, to the cost Hessian
/// blocks, for the friction rows at the start and at the hull points
/// (`μ ≤ 0` are the barrier multipliers of the friction rows, so the added
/// term is positive semidefinite).
///
/// `∂²ρ/∂f_t² = (I − f_t f_tᵀ/ρ²)/ρ` on the tangential components; it is
/// ~`1/ς` at the apex, where the optimum of a standing robot sits (forces
/// nearly normal), and where a foot that lifts off at an interval's end
/// unloads; a Gauss-Newton model without it overshoots there. The force's
/// own curvature (`f` is quadratic in `λ`) is left out: it is small and of
/// either sign.
pub fn add_friction_curvature(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    x: &[f64],
    u: &[f64],
    multipliers: &[f64],
    out: &mut KnotDerivatives,
) {
    let layout = ctx.layout;
    let rows = ctx.row_layout();
    let state = StateView::new(x);
    let inputs = InputView::new(u);
    let aggregates = Aggregates::new(x, u, ctx.epsilon, ctx.gravity);
    let mut hull = [ComPoint::default(); HULL_POINTS];
    if ctx.interior {
        com_hull(
            aggregates.stiffness_sq,
            inputs.duration(),
            ctx.elapsed(interval),
            HULL_PIECES,
            &mut hull,
        );
    }
    let at = Interior {
        state: &state,
        inputs: &inputs,
        aggregates: &aggregates,
    };
    let start = ComPoint::default();
    let mut columns = ForceColumns::new();
    for l in 0..layout.n_ends {
        let Some(surface) = ctx.contacts.surface(interval, l) else {
            continue;
        };
        let frame = &ctx.surface_frames[surface];
        let points = std::iter::once((rows.end_row(l) + FRICTION, &start, false)).chain(
            hull.iter()
                .enumerate()
                .filter(|_| ctx.interior)
                .map(|(j, point)| (rows.hull_row(l, j), point, true)),
        );
        for (row, point, inside) in points {
            let weight = -multipliers[row] * ctx.wrench_unit(inside);
            if weight > 0.0 {
                add_point_curvature(ctx, (&at, &mut columns), l, frame, point, weight, out);
            }
        }
    }
}

/// One friction row's curvature term (see [`add_friction_curvature`]);
/// `columns` is scratch for the force's columns.
fn add_point_curvature(
    ctx: &ConstraintContext<'_>,
    (at, columns): (&Interior<'_>, &mut ForceColumns),
    l: usize,
    frame: &Matrix3<f64>,
    point: &ComPoint,
    weight: f64,
    out: &mut KnotDerivatives,
) {
    let (cost_xx, cost_uu, cost_ux) = (&mut out.cost_xx, &mut out.cost_uu, &mut out.cost_ux);
    let (p, v, a0) = (
        at.state.com(),
        at.state.com_velocity(),
        at.aggregates.com_acceleration,
    );
    let wrench = EndTerms::of(at.state, at.inputs, l).wrench(ctx.mass, &point.com(&p, &v, &a0));
    let tangential = [frame.column(0).into_owned(), frame.column(1).into_owned()];
    let ft = [
        tangential[0].dot(&wrench.force),
        tangential[1].dot(&wrench.force),
    ];
    let smoothing = ctx.limits.friction_smoothing;
    let rho = (ft[0] * ft[0] + ft[1] * ft[1] + smoothing * smoothing).sqrt();
    let rho3 = rho * rho * rho;
    // weight · ∂²ρ/∂f_t², 2 × 2.
    let h = [
        [
            weight * (1.0 / rho - ft[0] * ft[0] / rho3),
            -weight * ft[0] * ft[1] / rho3,
        ],
        [
            -weight * ft[0] * ft[1] / rho3,
            weight * (1.0 / rho - ft[1] * ft[1] / rho3),
        ],
    ];
    // Columns of ∂f_t/∂(x, u), f_t = S₂ᵀ f, each projected once, and
    // `H b` of each (the same operations, in the same order, as
    // `aᵀ (H b)` entry by entry).
    force_columns(ctx, at, l, point, columns);
    // A column whose projection `b` is zero adds `±0` to every entry it
    // meets: left out (most of them at the interval's start, where the
    // force moves with the end's own entries alone).
    let project = |(i, d): &(usize, Vector3<f64>)| {
        let b = [tangential[0].dot(d), tangential[1].dot(d)];
        let hb = [
            h[0][0] * b[0] + h[0][1] * b[1],
            h[1][0] * b[0] + h[1][1] * b[1],
        ];
        (b != [0.0, 0.0]).then_some((*i, b, hb))
    };
    let mut x_columns = [(0, [0.0; 2], [0.0; 2]); 6 + 3 * crate::MAX_ENDS];
    let mut u_columns = [(0, [0.0; 2], [0.0; 2]); 1 + 4 * crate::MAX_ENDS];
    let gather = |from: &[(usize, Vector3<f64>)], to: &mut [(usize, [f64; 2], [f64; 2])]| {
        let mut n = 0;
        for projected in from.iter().filter_map(project) {
            to[n] = projected;
            n += 1;
        }
        n
    };
    let x_len = gather(&columns.x[..columns.x_len], &mut x_columns);
    let u_len = gather(&columns.u[..columns.u_len], &mut u_columns);
    let (x_columns, u_columns) = (&x_columns[..x_len], &u_columns[..u_len]);
    let quadratic = |a: &[f64; 2], hb: &[f64; 2]| a[0] * hb[0] + a[1] * hb[1];
    // Column by column of the (column-major) blocks: entry `(i, j)` of
    // column `j` at `i + j · rows`, the same sums as by `(i, j)`.
    let (ndx, nu) = (cost_xx.nrows(), cost_uu.nrows());
    let (xx, uu, ux) = (
        cost_xx.as_mut_slice(),
        cost_uu.as_mut_slice(),
        cost_ux.as_mut_slice(),
    );
    for (j, _, hb) in x_columns {
        let column = &mut xx[j * ndx..(j + 1) * ndx];
        for (i, a, _) in x_columns {
            column[*i] += quadratic(a, hb);
        }
        let column = &mut ux[j * nu..(j + 1) * nu];
        for (i, a, _) in u_columns {
            column[*i] += quadratic(a, hb);
        }
    }
    for (j, _, hb) in u_columns {
        let column = &mut uu[j * nu..(j + 1) * nu];
        for (i, a, _) in u_columns {
            column[*i] += quadratic(a, hb);
        }
    }
}
