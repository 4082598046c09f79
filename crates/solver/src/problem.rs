//! The optimal control problem as the solver sees it.
//!
//! A problem is a horizon of `N` intervals over states on a manifold:
//! points `x_0 … x_N` (size `nx`), tangent vectors of size `ndx`, inputs
//! `u_0 … u_{N−1}` (size `nu`). Every derivative is taken in tangent
//! coordinates with left (world-frame) perturbations `x ⊕ δx`, and every
//! method writes into buffers the caller owns, so evaluating a problem never
//! allocates.
//!
//! Knot `k < N` carries the transition `x_{k+1} = f_k(x_k, u_k)`, a running
//! cost `ℓ_k(x_k, u_k)` and constraints `g_k(x_k, u_k) ≥ 0`; knot `N` carries
//! the terminal cost `ℓ_N(x_N)` and constraints `g_N(x_N) ≥ 0`. The solver
//! turns constraints into relaxed log-barrier terms itself (see
//! [`crate::barrier`]), so a problem only reports `g` and its Jacobians.
//!
//! Per-knot scratch lives in [`Problem::KnotData`], created once per knot by
//! [`Problem::create_knot_data`] when the solver's workspace is built
//! (Crocoddyl's model/data split): the problem itself stays immutable and can
//! be shared across threads, while `linearize` may reuse what `step` cached.

use nalgebra::{DMatrix, DVector};

use crate::dense;

/// Derivatives of one knot, in tangent coordinates, written by
/// [`Problem::linearize`].
///
/// Sizes are fixed when the workspace is built: `ndx × ndx` for `fx` and
/// `cost_xx`, `ndx × nu` for `fu`, `nu × ndx` for `cost_ux`, `nc × ndx` and
/// `nc × nu` for the constraint Jacobians, where `nc` is
/// [`Problem::num_constraints`] of the knot. At the terminal knot `fu`,
/// `cost_u`, `cost_uu`, `cost_ux` and `constraint_u` have `nu` columns/rows
/// but are ignored (the problem may leave them untouched). The buffers
/// come holding another knot's values: `linearize` writes every entry of
/// the blocks it fills, zeros included. Only `fx` and `fu` come holding
/// nothing but what earlier `linearize` calls of the same problem wrote
/// into them, or zeros (the solver creates them zero and writes nothing
/// into them): a problem whose Jacobians are zero outside one
/// [`Problem::dynamics_pattern`] at every knot may write that pattern's
/// entries alone. When `compact` is active (the
/// solver's own buffers, [`Problem::compact_rows`]), the compact rows'
/// Jacobians go there instead, and the solver reads nothing of their
/// rows of `constraint_x`, `constraint_u` (the problem may leave them as
/// they are).
#[derive(Debug, Clone)]
pub struct KnotDerivatives {
    /// ∂x_{k+1}/∂x_k (left perturbations on both sides).
    pub fx: DMatrix<f64>,
    /// ∂x_{k+1}/∂u_k.
    pub fu: DMatrix<f64>,
    /// Gradient of the cost with respect to the state's tangent.
    pub cost_x: DVector<f64>,
    /// Gradient of the cost with respect to the input.
    pub cost_u: DVector<f64>,
    /// Gauss-Newton Hessian block ∂²ℓ/∂x² (symmetric positive semidefinite).
    pub cost_xx: DMatrix<f64>,
    /// Gauss-Newton Hessian block ∂²ℓ/∂u².
    pub cost_uu: DMatrix<f64>,
    /// Gauss-Newton Hessian block ∂²ℓ/∂u∂x (`nu × ndx`).
    pub cost_ux: DMatrix<f64>,
    /// Constraint values `g ≥ 0` (filled by `linearize` as well as `constraints`).
    pub constraint: DVector<f64>,
    /// ∂g/∂x (`nc × ndx`).
    pub constraint_x: DMatrix<f64>,
    /// ∂g/∂u (`nc × nu`).
    pub constraint_u: DMatrix<f64>,
    /// The Jacobians of the compact rows, when active (inactive from
    /// [`KnotDerivatives::zeros`]: every row is in `constraint_x`, `constraint_u`).
    pub compact: CompactJacobian,
}

impl KnotDerivatives {
    /// Zeroed buffers for a knot with tangent size `ndx`, input size `nu` and
    /// `nc` constraint rows.
    pub fn zeros(ndx: usize, nu: usize, nc: usize) -> Self {
        Self {
            fx: DMatrix::zeros(ndx, ndx),
            fu: DMatrix::zeros(ndx, nu),
            cost_x: DVector::zeros(ndx),
            cost_u: DVector::zeros(nu),
            cost_xx: DMatrix::zeros(ndx, ndx),
            cost_uu: DMatrix::zeros(nu, nu),
            cost_ux: DMatrix::zeros(nu, ndx),
            constraint: DVector::zeros(nc),
            constraint_x: DMatrix::zeros(nc, ndx),
            constraint_u: DMatrix::zeros(nc, nu),
            compact: CompactJacobian::default(),
        }
    }
}

/// Rows of a knot whose Jacobians touch only a few columns of
/// `G = [∂g/∂x ∂g/∂u]`, the same at every point: rows at the samples
/// inside an interval, say, which depend on `(x, u)` only through a
/// handful of intermediate quantities ([`Problem::compact_rows`]). The
/// problem writes their Jacobians on these columns alone
/// ([`CompactJacobian`]), and the solver takes their barrier terms there:
/// no zeros written, scanned, packed or multiplied.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CompactRows {
    /// The rows, increasing; none is the upper row of a mirrored pair
    /// ([`MirroredRows`]): a compact lower row's upper row is compact too,
    /// its Jacobian the lower row's negated.
    pub rows: Vec<usize>,
    /// The columns of `G` they can touch, increasing (`∂g/∂u`'s after
    /// `∂g/∂x`'s, shifted by `ndx`).
    pub columns: Vec<usize>,
}

/// The Jacobians of a knot's compact rows ([`CompactRows`]) on their
/// columns: entry `(i, j)` is `∂g_{rows[i]}/∂G-column columns[j]`, stored
/// where [`CompactJacobian::index`] says: in panels of eight columns, a
/// row's eight entries side by side (the layout of the solver's
/// products, so it multiplies them without packing), the last panel
/// padded with zeros. Inactive (no rows) unless the solver sets it up.
#[derive(Debug, Clone, Default)]
pub struct CompactJacobian {
    rows: Vec<usize>,
    columns: Vec<usize>,
    values: Vec<f64>,
}

impl CompactJacobian {
    /// Buffers for up to `rows × columns` entries, inactive.
    pub fn with_capacity(rows: usize, columns: usize) -> Self {
        Self {
            rows: Vec::with_capacity(rows),
            columns: Vec::with_capacity(columns),
            values: Vec::with_capacity(rows * columns.next_multiple_of(dense::SYRK_BLOCK)),
        }
    }
    /// Takes the shape `compact` (zeroed values), or turns inactive with
    /// `None`; allocates nothing within the capacity.
    pub fn set_shape(&mut self, compact: Option<&CompactRows>) {
        self.rows.clear();
        self.columns.clear();
        self.values.clear();
        if let Some(c) = compact {
            self.rows.extend_from_slice(&c.rows);
            self.columns.extend_from_slice(&c.columns);
            let padded = c.columns.len().next_multiple_of(dense::SYRK_BLOCK);
            self.values.resize(c.rows.len() * padded, 0.0);
        }
    }
    /// Whether the problem writes the compact rows here.
    pub fn is_active(&self) -> bool {
        !self.rows.is_empty()
    }
    /// The rows ([`CompactRows::rows`]).
    pub fn rows(&self) -> &[usize] {
        &self.rows
    }
    /// The columns of `G` ([`CompactRows::columns`]).
    pub fn columns(&self) -> &[usize] {
        &self.columns
    }
    /// Where entry `(i, j)` (compact row `i`, compact column `j`) is stored.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        dense::panel_index(j, i, self.rows.len())
    }
    /// Entry `(i, j)`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.values[self.index(i, j)]
    }
    /// Columns per panel: a row's entries of columns `q P … q P + P − 1`
    /// lie side by side from [`CompactJacobian::index`]`(i, q P)`.
    pub const PANEL_COLUMNS: usize = dense::SYRK_BLOCK;
    /// All entries, at [`CompactJacobian::index`].
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }
    /// All entries, at [`CompactJacobian::index`] (padded to whole panels).
    pub(crate) fn values(&self) -> &[f64] {
        &self.values
    }
}

/// Which entries of a matrix can be non-zero (column-major, like the
/// matrices): a structure the problem knows from its maths, the same at
/// every point, which entries that happen to be zero at a point do not
/// change.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SparsityPattern {
    rows: usize,
    cols: usize,
    nonzero: Vec<bool>,
}

impl SparsityPattern {
    /// A `rows × cols` pattern with entry `(i, j)` kept where `keep(i, j)`.
    pub fn from_fn(rows: usize, cols: usize, mut keep: impl FnMut(usize, usize) -> bool) -> Self {
        let nonzero = (0..cols)
            .flat_map(|j| (0..rows).map(move |i| (i, j)))
            .map(|(i, j)| keep(i, j))
            .collect();
        Self {
            rows,
            cols,
            nonzero,
        }
    }
    /// Rows.
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Whether entry `(i, j)` can be non-zero.
    pub fn keeps(&self, i: usize, j: usize) -> bool {
        self.nonzero[j * self.rows + i]
    }
    /// Entries that can be non-zero.
    pub fn nonzeros(&self) -> usize {
        self.nonzero.iter().filter(|&&b| b).count()
    }
    /// Columns with an entry that can be non-zero.
    pub fn nonzero_columns(&self) -> usize {
        (0..self.cols)
            .filter(|&j| (0..self.rows).any(|i| self.keeps(i, j)))
            .count()
    }
}

/// The patterns of a knot's `F_x` (`ndx × ndx`) and `F_u` (`ndx × nu`),
/// from [`Problem::dynamics_pattern`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DynamicsPattern {
    /// Where `F_x` can be non-zero.
    pub fx: SparsityPattern,
    /// Where `F_u` can be non-zero.
    pub fu: SparsityPattern,
}

/// Rows `first … first + count − 1` of a knot and the `count` rows after
/// them bound the same quantities from below and from above
/// (`g_lo = a(x, u) − lo`, `g_hi = hi − a(x, u)`), so that row
/// `first + count + i`'s Jacobian is exactly the negative of row
/// `first + i`'s at every point. The barrier curvature of such a pair is
/// `(σ_lo + σ_hi) ∇g_lo ∇g_loᵀ`, one row's work instead of two
/// ([`Problem::mirrored_rows`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MirroredRows {
    /// The first lower row.
    pub first: usize,
    /// Lower rows (as many upper rows follow them).
    pub count: usize,
}

/// An optimal control problem over a horizon, on a state manifold.
///
/// Implementations must be deterministic: the same inputs give bitwise the
/// same outputs, whichever thread evaluates them (the solver relies on it for
/// thread-count-independent results).
pub trait Problem: Sync {
    /// Per-knot scratch (caches shared between `step`, `cost` and `linearize`).
    type KnotData: Send;

    /// Number of intervals `N` (there are `N + 1` states).
    fn horizon(&self) -> usize;
    /// Size of a state point (e.g. 28 for SBCD with two ends: quaternions are 4 numbers).
    fn state_size(&self) -> usize;
    /// Size of a state tangent vector (e.g. 25 for SBCD with two ends).
    fn tangent_size(&self) -> usize;
    /// Size of an input.
    fn input_size(&self) -> usize;
    /// Number of constraint rows at knot `knot` (`0 ..= N`; the terminal knot is `N`).
    fn num_constraints(&self, knot: usize) -> usize;
    /// Scratch for knot `knot`, created once when a workspace is built.
    fn create_knot_data(&self, knot: usize) -> Self::KnotData;

    /// `out = x ⊕ dx`.
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>);
    /// `out = x1 ⊖ x0`, the tangent vector at `x0` with `x0 ⊕ out = x1`.
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>);

    /// The transition `x_next = f_k(x, u)` for `knot < N`. May fill `data`
    /// with values that [`Problem::linearize`] reuses at the same `(x, u)`.
    fn step(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut Self::KnotData,
        x_next: &mut DVector<f64>,
    );

    /// The running cost `ℓ_k(x, u)` for `knot < N`, or the terminal cost
    /// `ℓ_N(x)` for `knot == N` (then `u` is the last input and is ignored).
    /// Excludes the barrier terms, which the solver adds.
    fn cost(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut Self::KnotData,
    ) -> f64;

    /// Constraint values `g_k(x, u) ≥ 0` into `g` (length [`Problem::num_constraints`]).
    fn constraints(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut Self::KnotData,
        g: &mut DVector<f64>,
    );

    /// All derivatives of knot `knot` at `(x, u)`: transition Jacobians
    /// (`knot < N` only), cost gradient and Gauss-Newton Hessian, constraint
    /// values and Jacobians. Called after `step` at the same point when
    /// `knot < N`. With `out.compact` active, the rows of
    /// [`Problem::compact_rows`] go there ([`KnotDerivatives::compact`]).
    fn linearize(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut Self::KnotData,
        out: &mut KnotDerivatives,
    );

    /// Where `F_x` and `F_u` of knot `knot < N` can be non-zero, if the
    /// problem knows (default: `None`, and the solver looks for the zeros
    /// at every linearisation). With a pattern mostly zero, the solver
    /// stores `F` on it once per linearisation, without searching, and
    /// runs every product with `F` over its entries; [`Problem::linearize`]
    /// must then leave every other entry zero (debug builds check).
    fn dynamics_pattern(&self, knot: usize) -> Option<DynamicsPattern> {
        let _ = knot;
        None
    }

    /// Hints that the passes use `data`, knot `knot`'s scratch, next: a
    /// problem prefetches the buffers its [`Problem::step`] and cost read
    /// and write ([`crate::prefetch`]). The solver calls it a knot ahead in
    /// a trial and at the start of the knot's linearisation, only for
    /// horizons whose per-knot blocks outgrow the cache (default: nothing).
    /// A hint changes no value.
    fn prefetch_knot_data(&self, knot: usize, data: &Self::KnotData) {
        let _ = (knot, data);
    }

    /// Whether row `row` of knot `knot` is late: an inactive placeholder
    /// until the barrier stage [`crate::BarrierSettings::late_rows_stage`]
    /// (default: no row is). A continuation: rows that a cold start
    /// violates far enter once the other rows' problem is nearly solved.
    fn late_constraint_row(&self, knot: usize, row: usize) -> bool {
        let _ = (knot, row);
        false
    }

    /// The mirrored row pairs of knot `knot` ([`MirroredRows`]), in
    /// increasing order of rows and without overlaps (default: none). The
    /// solver checks the order and the ranges when it is built and when it
    /// solves, and in debug builds that the Jacobians are mirrored.
    fn mirrored_rows(&self, knot: usize) -> &[MirroredRows] {
        let _ = knot;
        &[]
    }

    /// The rows of knot `knot` whose Jacobians `linearize` writes on a few
    /// columns ([`CompactRows`]) when the solver asks for it by an active
    /// [`KnotDerivatives::compact`] (default: none). The solver checks the
    /// declaration when it is built and when it solves.
    fn compact_rows(&self, knot: usize) -> Option<&CompactRows> {
        let _ = knot;
        None
    }

    /// Adds curvature of the constraints to the cost Hessian blocks of
    /// `out`: `Σ_i μ_i ∇²g_i` for the parts of `∇²g_i` the problem chooses
    /// to report (default: none, which is plain Gauss-Newton).
    ///
    /// The solver calls this after [`Problem::linearize`] and after adding
    /// its own Gauss-Newton barrier terms, with the barrier multipliers
    /// `μ_i = w_b B′(g_i)`, which are negative (the barrier decreases). A
    /// row's concave part (`∇²g_i ⪯ 0`, e.g. the `−sqrt(f_x² + f_y² + ς²)`
    /// of a friction cone, whose curvature grows like `1/ς` at the apex)
    /// therefore adds a positive semidefinite term and the Hessian stays
    /// convex; leaving it out makes the quadratic model blind to exactly
    /// the curvature that limits the step near a smoothed kink.
    fn add_constraint_curvature(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        data: &mut Self::KnotData,
        multipliers: &[f64],
        out: &mut KnotDerivatives,
    ) {
        let _ = (knot, x, u, data, multipliers, out);
    }
}
