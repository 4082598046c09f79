//! Matrices stored without their zeros, column by column, and their products.

use super::{Isa, Part, dispatched, store};

/// A column-major matrix with its zero entries dropped (compressed sparse
/// columns), rebuilt in place without allocating once it has capacity for
/// every entry. Dynamics Jacobians often are mostly zero: the rows of states
/// that only integrate their inputs are identity or zero (the SBCD model's
/// pattern keeps 130 of the 625 entries of a biped's `F_x` and 139 of the
/// 675 of its `F_u`; the LQR benchmark's `A = I`). The stored entries are
/// either the non-zeros found ([`SparseColumns::compress`]) or a pattern
/// the problem states ([`SparseColumns::set_pattern`]).
#[derive(Debug, Clone)]
pub(crate) struct SparseColumns {
    rows: usize,
    /// Column `j`'s entries are `start[j]..start[j + 1]`.
    start: Vec<usize>,
    /// Row of each entry (u32: a third less to read than `usize` with the value).
    row_index: Vec<u32>,
    value: Vec<f64>,
}

/// One-hot lane selectors of [`SparseColumns::gemv_tn`]: lanes 0–3 of the
/// quads, and (all zero) the tail.
const LANE_SELECTORS: [[f64; 4]; 5] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [0.0, 0.0, 0.0, 0.0],
];

impl SparseColumns {
    /// Room for a `rows × cols` matrix without a zero entry.
    pub(crate) fn with_capacity(rows: usize, cols: usize) -> Self {
        assert!(u32::try_from(rows).is_ok(), "rows fit in u32");
        Self {
            rows,
            start: Vec::with_capacity(cols + 1),
            row_index: vec![0; rows * cols],
            value: vec![0.0; rows * cols],
        }
    }

    /// Takes the non-zero entries of column-major `f` (`rows × cols`, the
    /// shape given at construction), rows increasing within each column.
    /// Four entries at a time are skipped when all are zero (most of a
    /// dynamics Jacobian is); the others go without a branch per entry:
    /// each is written at the current count, which moves on only past a
    /// non-zero one (a pattern the branch predictor cannot learn then
    /// costs nothing), so only the non-zeros stay in the stored arrays.
    pub(crate) fn compress(&mut self, f: &[f64]) {
        debug_assert_eq!(f.len(), self.value.len());
        self.start.clear();
        self.start.push(0);
        let mut count = 0;
        if self.rows > 0 {
            for column in f.chunks_exact(self.rows) {
                let mut row = 0;
                for quad in column.chunks(4) {
                    if quad.iter().any(|v| *v != 0.0) {
                        for (i, &v) in quad.iter().enumerate() {
                            self.row_index[count] = (row + i) as u32;
                            self.value[count] = v;
                            count += usize::from(v != 0.0);
                        }
                    }
                    row += quad.len();
                }
                self.start.push(count);
            }
        }
    }

    /// Fixes the stored entries to those `keep(i, j)` selects (rows
    /// increasing within each column), for [`SparseColumns::gather`].
    pub(crate) fn set_pattern(&mut self, cols: usize, keep: impl Fn(usize, usize) -> bool) {
        debug_assert_eq!(cols * self.rows, self.value.len());
        self.start.clear();
        self.start.push(0);
        let mut count = 0;
        for j in 0..cols {
            for i in 0..self.rows {
                if keep(i, j) {
                    self.row_index[count] = i as u32;
                    count += 1;
                }
            }
            self.start.push(count);
        }
    }

    /// Takes the entries of the pattern set by [`SparseColumns::set_pattern`]
    /// from column-major `f`, whose other entries must be zero (checked in
    /// debug builds): a gather of the kept entries, no search. The products
    /// then add the pattern's zero entries too, which changes no value
    /// (only, possibly, the sign of a zero).
    pub(crate) fn gather(&mut self, f: &[f64]) {
        debug_assert_eq!(f.len(), self.value.len());
        let rows = self.rows;
        for (j, range) in self.start.windows(2).enumerate() {
            let column = &f[j * rows..(j + 1) * rows];
            for (v, &i) in self.value[range[0]..range[1]]
                .iter_mut()
                .zip(&self.row_index[range[0]..range[1]])
            {
                *v = column[i as usize];
            }
            #[cfg(debug_assertions)]
            {
                let kept = &self.row_index[range[0]..range[1]];
                for (i, &x) in column.iter().enumerate() {
                    assert!(
                        x == 0.0 || kept.contains(&(i as u32)),
                        "entry ({i}, {j}) = {x} outside the problem's dynamics pattern"
                    );
                }
            }
        }
    }

    /// Prefetches what the products read: the column starts and the
    /// stored entries' rows and values (one hint per cache line).
    pub(crate) fn prefetch(&self) {
        let stored = self.start.last().copied().unwrap_or(0);
        super::prefetch(&self.start);
        super::prefetch(&self.row_index[..stored]);
        super::prefetch(&self.value[..stored]);
    }

    /// The stored entries' values (the pattern's, after [`SparseColumns::gather`]).
    pub(crate) fn stored_values(&self) -> &[f64] {
        &self.value[..self.start.last().copied().unwrap_or(0)]
    }

    /// Stored (non-zero) entries.
    #[cfg(test)]
    pub(crate) fn nonzeros(&self) -> usize {
        self.start.last().copied().unwrap_or(0)
    }

    /// `y += alpha·F x`, bitwise as [`gemv_acc`] on the dense matrix (up to
    /// the sign of zeros): each `y_i` receives its products in the same
    /// order of columns, less the zero ones, which add nothing.
    pub(crate) fn gemv_acc(&self, y: &mut [f64], alpha: f64, x: &[f64]) {
        debug_assert_eq!(y.len(), self.rows);
        debug_assert_eq!(x.len(), self.start.len() - 1);
        for (&xp, range) in x.iter().zip(self.start.windows(2)) {
            let s = alpha * xp;
            let entries = range[0]..range[1];
            for (&i, &v) in self.row_index[entries.clone()]
                .iter()
                .zip(&self.value[entries])
            {
                y[i as usize] += v * s;
            }
        }
    }

    /// `y = beta·y + alpha·Fᵀ x`, bitwise as [`gemv_tn`] on the dense matrix
    /// (up to the sign of zeros): see [`sparse_gemv_tn_on`].
    ///
    /// [`gemv_tn`]: super::gemv_tn
    pub(crate) fn gemv_tn(&self, y: &mut [f64], alpha: f64, x: &[f64], beta: f64) {
        sparse_gemv_tn(self, y, alpha, x, beta);
    }
}

dispatched! {
    /// [`SparseColumns::gemv_tn`].
    fn sparse_gemv_tn<'a>(f: &'a SparseColumns, y: &'a mut [f64], alpha: f64, x: &'a [f64], beta: f64)
        => sparse_gemv_tn_on;
    /// `C = start + A F` over the stored entries of `F`, `C` of leading
    /// dimension `ldc` (see [`gemm_sparse_right_on`]).
    #[allow(
        clippy::too_many_arguments,
        reason = "a BLAS-style kernel: sizes, scalars and operands"
    )]
    pub(crate) fn gemm_sparse_right<'a>(
        c: &'a mut [f64],
        ldc: usize,
        m: usize,
        start: Start<'a>,
        a: &'a [f64],
        f: &'a SparseColumns,
        part: Part,
    ) => gemm_sparse_right_on;
}

/// [`SparseColumns::gemv_tn`] on `isa`. [`dots`] sums row `p`'s term in
/// lane `p mod 4` (in the tail past the last whole quad), `p` increasing,
/// by [`Isa::mul_add`]: here every entry is one four-lane multiply-add whose
/// multiplier is zero in all lanes but its own (adding an exact zero to the
/// others), plus one into the tail, so that no lane is chosen by an index
/// or a branch.
///
/// [`dots`]: super::vector::dots
#[inline(always)]
fn sparse_gemv_tn_on<I: Isa>(
    isa: I,
    f: &SparseColumns,
    y: &mut [f64],
    alpha: f64,
    x: &[f64],
    beta: f64,
) {
    debug_assert_eq!(x.len(), f.rows);
    debug_assert_eq!(y.len(), f.start.len() - 1);
    let tail_start = 4 * (f.rows / 4);
    for (yj, range) in y.iter_mut().zip(f.start.windows(2)) {
        let (mut lanes, mut tail) = (isa.splat4(0.0), 0.0);
        let entries = range[0]..range[1];
        for (&i, &v) in f.row_index[entries.clone()].iter().zip(&f.value[entries]) {
            let i = i as usize;
            let in_tail = usize::from(i >= tail_start);
            let lane = (i & 3) * (1 - in_tail) + 4 * in_tail;
            let selector = isa.load4(LANE_SELECTORS[lane]);
            let xi = x[i];
            lanes = isa.mul_add4(isa.mul4(selector, isa.splat4(v)), isa.splat4(xi), lanes);
            tail = isa.mul_add(v * in_tail as f64, xi, tail);
        }
        let l = isa.array4(lanes);
        let dot = (l[0] + l[1]) + (l[2] + l[3]) + tail;
        store(yj, alpha, beta, dot);
    }
}

/// Whether `a` has at most `limit` non-zero entries: counted without a
/// branch per entry, in chunks, stopping at the first chunk past the limit
/// (a dense matrix is recognised after a few of them).
pub(crate) fn at_most_nonzeros(a: &[f64], limit: usize) -> bool {
    let mut count = 0;
    for chunk in a.chunks(64) {
        count += chunk.iter().map(|v| usize::from(*v != 0.0)).sum::<usize>();
        if count > limit {
            return false;
        }
    }
    true
}

/// What the product of [`gemm_sparse_right`] is added to.
#[derive(Clone, Copy)]
pub(crate) enum Start<'a> {
    /// Zero: `C = A F`.
    Zero,
    /// Another matrix of `C`'s shape: `C = C₀ + A F` (a copy saved).
    From(&'a [f64]),
}

impl<'a> Start<'a> {
    /// The start of column `j` (`m` rows); `None` for zero.
    #[inline(always)]
    fn column(self, j: usize, m: usize) -> Option<&'a [f64]> {
        match self {
            Start::Zero => None,
            Start::From(c0) => Some(&c0[j * m..(j + 1) * m]),
        }
    }
}

/// [`gemm_sparse_right`] on `isa`: `C = start + A F` for column-major `A` (`m × k`, `k` the rows of `F`)
/// and `C` (`m × n`, `n` the columns of `F`) over the stored entries of
/// `F`: column `j` of `C` gains `F_ij` times column `i` of `A`, contiguous
/// axpys, so the cost is `m · nnz(F)` instead of `m · k · n`. Each column
/// of `C` is summed in registers, a block of rows at a time (see
/// [`axpys_in_registers`]), from its start's values: bitwise what copying
/// the start into `C` and adding the axpys one after another would give.
/// With [`Part::Lower`] (`C` square, a symmetric result) only the entries
/// on and below the diagonal are computed, by the same axpys shortened, and
/// the others are left as they were. `C` has leading dimension `ldc`
/// (a block of a taller panel); `start` is `m × n` of its own.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn gemm_sparse_right_on<I: Isa>(
    isa: I,
    c: &mut [f64],
    ldc: usize,
    m: usize,
    start: Start,
    a: &[f64],
    f: &SparseColumns,
    part: Part,
) {
    debug_assert_eq!(a.len(), m * f.rows);
    let n = f.start.len() - 1;
    debug_assert!(ldc >= m && (n == 0 || c.len() >= (n - 1) * ldc + m));
    debug_assert!(part == Part::Full || n == m);
    if let Start::From(c0) = start {
        debug_assert_eq!(c0.len(), m * n);
    }
    if m == 0 {
        return;
    }
    for (j, range) in f.start.windows(2).enumerate() {
        let c_col = &mut c[j * ldc..j * ldc + m];
        let first = if part == Part::Lower { j } else { 0 };
        let (rows, values) = (
            &f.row_index[range[0]..range[1]],
            &f.value[range[0]..range[1]],
        );
        if m - first < 4 {
            for r in first..m {
                let mut acc = start.column(j, m).map_or(0.0, |init| init[r]);
                for (&i, &fij) in rows.iter().zip(values) {
                    acc += fij * a[i as usize * m + r];
                }
                c_col[r] = acc;
            }
            continue;
        }
        // Blocks of the widest height that fits (16, 8 or 4 rows) from the
        // first row, and one more ending at row m, overlapping the one
        // before (both compute the same values there): no narrower blocks
        // and no scalar rows. The 16- and 8-row blocks are eight-lane
        // registers (one AVX-512 register each, two AVX ones): the same
        // products and sums per entry on every path, in half the
        // instructions on AVX-512.
        let init = start.column(j, m);
        let len = m - first;
        if len >= 16 {
            column_blocks::<I, Eight, 2>(isa, c_col, init, a, m, first, rows, values);
        } else if len >= 8 {
            column_blocks::<I, Eight, 1>(isa, c_col, init, a, m, first, rows, values);
        } else {
            column_blocks::<I, Four, 1>(isa, c_col, init, a, m, first, rows, values);
        }
    }
}

/// Rows `first..m` (at least `W::LANES·Q`) of one column of
/// [`gemm_sparse_right`] in blocks of `W::LANES·Q` rows, the last one
/// ending at row `m`, two blocks per sweep over the entries: twice the
/// independent sums per entry read (one sum per register chains an add per
/// entry), half the sweeps.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn column_blocks<I: Isa, W: Width, const Q: usize>(
    isa: I,
    c_col: &mut [f64],
    init: Option<&[f64]>,
    a: &[f64],
    m: usize,
    first: usize,
    rows: &[u32],
    values: &[f64],
) {
    let height = W::LANES * Q;
    let sweep = |starts| axpys_in_registers::<I, W, Q, 2>(isa, init, a, m, starts, rows, values);
    let mut r0 = first;
    while r0 + 2 * height <= m {
        let starts = [r0, r0 + height];
        store_registers::<I, W, Q, 2>(isa, c_col, starts, sweep(starts));
        r0 += 2 * height;
    }
    if r0 + height < m {
        let starts = [r0, m - height];
        store_registers::<I, W, Q, 2>(isa, c_col, starts, sweep(starts));
    } else if r0 < m {
        let starts = [m - height];
        let sums = axpys_in_registers::<I, W, Q, 1>(isa, init, a, m, starts, rows, values);
        store_registers::<I, W, Q, 1>(isa, c_col, starts, sums);
    }
}

/// Rows `r0 .. r0 + W::LANES·Q` of one column of [`gemm_sparse_right`] for
/// each `r0` of `starts`, from `init` (zero if `None`), with every entry's
/// axpy added, in `Q` registers per block (a product, then a sum: the
/// arithmetic of one axpy after another in memory, whose stores and
/// reloads of `c` made each wait on the last).
#[inline(always)]
fn axpys_in_registers<I: Isa, W: Width, const Q: usize, const B: usize>(
    isa: I,
    init: Option<&[f64]>,
    a: &[f64],
    m: usize,
    starts: [usize; B],
    rows: &[u32],
    values: &[f64],
) -> [[W::Register<I>; Q]; B] {
    let height = W::LANES * Q;
    let mut acc = [[W::splat(isa, 0.0); Q]; B];
    if let Some(init) = init {
        for (acc_b, &r0) in acc.iter_mut().zip(&starts) {
            let init_block = &init[r0..r0 + height];
            for (acc_q, v) in acc_b.iter_mut().zip(init_block.chunks_exact(W::LANES)) {
                *acc_q = W::load(isa, v);
            }
        }
    }
    for (&i, &fij) in rows.iter().zip(values) {
        let a_col = &a[i as usize * m..][..m];
        let f = W::splat(isa, fij);
        for (acc_b, &r0) in acc.iter_mut().zip(&starts) {
            let a_block = &a_col[r0..r0 + height];
            for (acc_q, a_q) in acc_b.iter_mut().zip(a_block.chunks_exact(W::LANES)) {
                *acc_q = W::add(isa, *acc_q, W::mul(isa, f, W::load(isa, a_q)));
            }
        }
    }
    acc
}

/// Stores the blocks of [`axpys_in_registers`] at `col[r0..]` for each
/// `r0` of `starts`.
#[inline(always)]
fn store_registers<I: Isa, W: Width, const Q: usize, const B: usize>(
    isa: I,
    col: &mut [f64],
    starts: [usize; B],
    acc: [[W::Register<I>; Q]; B],
) {
    for (&r0, acc_b) in starts.iter().zip(acc) {
        let block = &mut col[r0..r0 + W::LANES * Q];
        for (out, acc_q) in block.chunks_exact_mut(W::LANES).zip(acc_b) {
            W::store(isa, acc_q, out);
        }
    }
}

/// The width of the registers a kernel sums in: [`Four`] or [`Eight`]
/// lanes, each lane's arithmetic the same on either.
trait Width {
    /// Lanes per register.
    const LANES: usize;
    /// The register on `I`.
    type Register<I: Isa>: Copy;
    /// Every lane `x`.
    fn splat<I: Isa>(isa: I, x: f64) -> Self::Register<I>;
    /// A register from `LANES` entries.
    fn load<I: Isa>(isa: I, x: &[f64]) -> Self::Register<I>;
    /// `a·b` per lane.
    fn mul<I: Isa>(isa: I, a: Self::Register<I>, b: Self::Register<I>) -> Self::Register<I>;
    /// `a + b` per lane.
    fn add<I: Isa>(isa: I, a: Self::Register<I>, b: Self::Register<I>) -> Self::Register<I>;
    /// Writes the lanes into `LANES` entries.
    fn store<I: Isa>(isa: I, v: Self::Register<I>, out: &mut [f64]);
}

/// Four-lane registers ([`Isa::F4`]).
struct Four;

/// Eight-lane registers ([`Isa::F8`]: one AVX-512 register, two AVX ones).
struct Eight;

impl Width for Four {
    const LANES: usize = 4;
    type Register<I: Isa> = I::F4;
    #[inline(always)]
    fn splat<I: Isa>(isa: I, x: f64) -> I::F4 {
        isa.splat4(x)
    }
    #[inline(always)]
    fn load<I: Isa>(isa: I, x: &[f64]) -> I::F4 {
        isa.load4(x.as_chunks::<4>().0[0])
    }
    #[inline(always)]
    fn mul<I: Isa>(isa: I, a: I::F4, b: I::F4) -> I::F4 {
        isa.mul4(a, b)
    }
    #[inline(always)]
    fn add<I: Isa>(isa: I, a: I::F4, b: I::F4) -> I::F4 {
        isa.add4(a, b)
    }
    #[inline(always)]
    fn store<I: Isa>(isa: I, v: I::F4, out: &mut [f64]) {
        out.as_chunks_mut::<4>().0[0] = isa.array4(v);
    }
}

impl Width for Eight {
    const LANES: usize = 8;
    type Register<I: Isa> = I::F8;
    #[inline(always)]
    fn splat<I: Isa>(isa: I, x: f64) -> I::F8 {
        isa.splat8(x)
    }
    #[inline(always)]
    fn load<I: Isa>(isa: I, x: &[f64]) -> I::F8 {
        isa.load8(x.as_chunks::<8>().0[0])
    }
    #[inline(always)]
    fn mul<I: Isa>(isa: I, a: I::F8, b: I::F8) -> I::F8 {
        isa.mul8(a, b)
    }
    #[inline(always)]
    fn add<I: Isa>(isa: I, a: I::F8, b: I::F8) -> I::F8 {
        isa.add8(a, b)
    }
    #[inline(always)]
    fn store<I: Isa>(isa: I, v: I::F8, out: &mut [f64]) {
        out.as_chunks_mut::<8>().0[0] = isa.array8(v);
    }
}
