//! Small dense kernels on column-major slices that never allocate.
//!
//! nalgebra's `gemm` hands dynamic matrices larger than 5 × 5 to
//! `matrixmultiply`, which allocates a packing buffer on every call, and its
//! `gemm_tr` runs one unblocked dot product per entry. The backward pass
//! needs allocation-free products of 10…60-sized matrices, so these kernels
//! are written here.
//!
//! - [`gemm_nn`], the backward pass's kernel: `C = A B` as register-blocked
//!   outer products (blocks of 4 × 4 entries of `C`, 8 × 4 when the build
//!   enables AVX; per step `p`, one column slice of `A` times four entries
//!   of `B`, packed broadcast so that no shuffle is needed). `Aᵀ B` runs on
//!   an explicit transpose of `A` (an n² copy against an n³ product).
//! - [`gemm_tn`]: `C = Aᵀ B` as dot products with independent accumulators,
//!   blocked 2 × 2; for the barrier terms and tiny backward passes.
//!
//! Vectors come from `wide` (no `unsafe` here), which picks SSE2 on
//! baseline x86-64 and AVX/FMA when the build enables them (the workspace's
//! `.cargo/config.toml` builds for the host CPU): safe scalar code leaves
//! the lane assignment to the compiler's vectoriser, which scrambled the
//! outer-product blocks into shuffles. Every kernel computes in an order
//! fixed by the sizes alone, so results are bitwise reproducible within a
//! build. [`gemm_nn`] sums each entry from zero with `p` increasing, by
//! fused multiply-adds where the build has FMA, on every block path, so its
//! results do not depend on the path taken; [`gemm_tn`]'s 2 × 2 blocks and
//! its leftover rows sum their lanes in different orders.

use wide::{f64x2, f64x4};

/// Dot product of two equally long slices, four lanes at a time (see
/// [`dots`]).
#[inline(always)]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    dots::<1>([x], y)[0]
}

/// Lanes per accumulator: one vector register of doubles (two on baseline
/// x86-64 SSE2, four when the build enables AVX), so the compiler maps each
/// accumulator to one register without shuffles.
#[cfg(not(target_feature = "avx"))]
const LANES: usize = 2;
#[cfg(target_feature = "avx")]
const LANES: usize = 4;

/// The four dot products `[x0·y0, x1·y0, x0·y1, x1·y1]` sharing loads.
#[inline(always)]
fn dot2x2(x0: &[f64], x1: &[f64], y0: &[f64], y1: &[f64]) -> [f64; 4] {
    let n = x0.len();
    debug_assert!(x1.len() == n && y0.len() == n && y1.len() == n);
    let (x0c, x0t) = x0.as_chunks::<LANES>();
    let (x1c, x1t) = x1.as_chunks::<LANES>();
    let (y0c, y0t) = y0.as_chunks::<LANES>();
    let (y1c, y1t) = y1.as_chunks::<LANES>();
    let mut a00 = [0.0f64; LANES];
    let mut a10 = [0.0f64; LANES];
    let mut a01 = [0.0f64; LANES];
    let mut a11 = [0.0f64; LANES];
    for (((p0, p1), q0), q1) in x0c.iter().zip(x1c).zip(y0c).zip(y1c) {
        for l in 0..LANES {
            a00[l] += p0[l] * q0[l];
        }
        for l in 0..LANES {
            a10[l] += p1[l] * q0[l];
        }
        for l in 0..LANES {
            a01[l] += p0[l] * q1[l];
        }
        for l in 0..LANES {
            a11[l] += p1[l] * q1[l];
        }
    }
    let mut t = [0.0f64; 4];
    for (((p0, p1), q0), q1) in x0t.iter().zip(x1t).zip(y0t).zip(y1t) {
        t[0] += p0 * q0;
        t[1] += p1 * q0;
        t[2] += p0 * q1;
        t[3] += p1 * q1;
    }
    let s = |a: [f64; LANES], t: f64| a.iter().sum::<f64>() + t;
    [s(a00, t[0]), s(a10, t[1]), s(a01, t[2]), s(a11, t[3])]
}

/// Which part of `C = Aᵀ B` to compute.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Part {
    /// Every entry.
    Full,
    /// Entries on and below the diagonal only (for symmetric results).
    Lower,
}

/// `C = beta·C + alpha·Aᵀ B` for column-major `A` (`k × m`), `B` (`k × n`),
/// `C` (`m × n`); with `beta == 0` the old `C` is not read. With
/// [`Part::Lower`] only `C[i, j]` with `i ≥ j` is written.
pub(crate) fn gemm_tn(
    c: &mut [f64],
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    b: &[f64],
    beta: f64,
    part: Part,
) {
    debug_assert_eq!(a.len(), k * m);
    debug_assert_eq!(b.len(), k * n);
    debug_assert_eq!(c.len(), m * n);
    let store = |c: &mut f64, v: f64| {
        // beta == 0 must not read C (it may hold garbage such as NaN).
        *c = if beta == 0.0 {
            alpha * v
        } else {
            beta * *c + alpha * v
        };
    };
    let mut j = 0;
    while j < n {
        let two_cols = j + 1 < n;
        let b0 = &b[j * k..(j + 1) * k];
        let i_start = match part {
            Part::Full => 0,
            Part::Lower => j,
        };
        let mut i = i_start;
        if two_cols {
            let b1 = &b[(j + 1) * k..(j + 2) * k];
            while i + 1 < m {
                let a0 = &a[i * k..(i + 1) * k];
                let a1 = &a[(i + 1) * k..(i + 2) * k];
                let d = dot2x2(a0, a1, b0, b1);
                store(&mut c[i + j * m], d[0]);
                store(&mut c[i + 1 + j * m], d[1]);
                // In lower mode the entry (i, j+1) with i = j lies above the diagonal.
                if !(part == Part::Lower && i < j + 1) {
                    store(&mut c[i + (j + 1) * m], d[2]);
                }
                store(&mut c[i + 1 + (j + 1) * m], d[3]);
                i += 2;
            }
            if i < m {
                let a0 = &a[i * k..(i + 1) * k];
                store(&mut c[i + j * m], dot(a0, b0));
                if !(part == Part::Lower && i < j + 1) {
                    store(&mut c[i + (j + 1) * m], dot(a0, b1));
                }
            }
            j += 2;
        } else {
            while i < m {
                let a0 = &a[i * k..(i + 1) * k];
                store(&mut c[i + j * m], dot(a0, b0));
                i += 1;
            }
            j += 1;
        }
    }
}

/// `acc + a·b`, fused (one rounding) where the build has FMA, as the vector
/// lanes of [`gemm_nn`] are: every path of the kernel then sums in the same
/// arithmetic. Without FMA a product then a sum (a software fused
/// multiply-add would be slow).
#[inline(always)]
fn mul_add(a: f64, b: f64, acc: f64) -> f64 {
    #[cfg(target_feature = "fma")]
    {
        a.mul_add(b, acc)
    }
    #[cfg(not(target_feature = "fma"))]
    {
        acc + a * b
    }
}

/// Rows of `C` per register block of [`gemm_nn`], loaded as one contiguous
/// slice of an `A` column in four-lane vectors: one of them (two SSE2
/// registers) on baseline x86-64; two (one AVX register each) when the build
/// enables AVX, whose registers are twice as wide.
#[cfg(not(target_feature = "avx"))]
const BLOCK_ROWS: usize = 4;
#[cfg(target_feature = "avx")]
const BLOCK_ROWS: usize = 8;
/// Four-lane vectors per column of a full register block.
const BLOCK_QUADS: usize = BLOCK_ROWS / 4;
/// Columns of `C` per register block of [`gemm_nn`]: each broadcast entry of
/// `B` feeds [`BLOCK_ROWS`] products. The accumulators plus the `A` slice
/// and one broadcast fit in the 16 vector registers of x86-64.
const BLOCK_COLS: usize = 4;

/// Which entries of the `m × k` matrix `A` of [`gemm_nn`] may be nonzero.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    /// Every entry.
    Dense,
    /// On and below the diagonal (`A[i, p] = 0` for `p > i`): the
    /// products with the zeros outside the diagonal blocks are skipped.
    Lower,
    /// On and above the diagonal (`A[i, p] = 0` for `p < i`).
    Upper,
}

/// Length (in broadcast four-lane vectors) of the scratch [`gemm_nn`] needs
/// for an inner dimension `k`.
pub(crate) const fn gemm_nn_scratch_len(k: usize) -> usize {
    (BLOCK_COLS + 1) * k
}

/// The accumulators of one `MR × NR` register block: per column, `Q`
/// four-lane vectors, then a pair and an odd row where `MR` asks for them.
type BlockSums<const Q: usize, const NR: usize> = ([[f64x4; Q]; NR], [f64x2; NR], [f64; NR]);

/// One `MR × NR` block `Σ_{p0 ≤ p < p1} A[i.., p] B[p, j..]` of [`gemm_nn`]
/// with `MR = 4·Q + 2·PAIR + ODD`, as an outer product per `p`: a contiguous
/// slice of column `p` of `A` (as `Q` four-lane vectors, a pair and an odd
/// row) times the `NR` broadcast entries of row `p` of the packed `B` block,
/// summed in registers. No horizontal sums, and each loaded value feeds `NR`
/// or `MR` products. Every entry is summed over `p` in increasing order from
/// zero (deterministic).
#[inline(always)]
fn block_nn<const MR: usize, const Q: usize, const PAIR: bool, const ODD: bool, const NR: usize>(
    a: &[f64],
    lda: usize,
    packed_b: &[f64x4],
    i: usize,
    p0: usize,
    p1: usize,
) -> BlockSums<Q, NR> {
    debug_assert_eq!(MR, 4 * Q + 2 * usize::from(PAIR) + usize::from(ODD));
    let mut quads = [[f64x4::ZERO; Q]; NR];
    let mut pairs = [f64x2::ZERO; NR];
    let mut odd = [0.0f64; NR];
    if p0 < p1 {
        let b_rows = packed_b[p0 * NR..p1 * NR].chunks_exact(NR);
        // The A column slices by offset: a runtime-strided chunk iterator
        // zipped with `b_rows` would divide by `lda` to count its chunks.
        let last = (p1 - 1) * lda + i + MR;
        assert!(last <= a.len(), "A has k columns of lda rows");
        let mut offset = p0 * lda + i;
        for b_row in b_rows {
            let col = &a[offset..offset + MR];
            offset += lda;
            let (a_quads, rest) = col.as_chunks::<4>();
            let a_quads: [f64x4; Q] = std::array::from_fn(|q| f64x4::new(a_quads[q]));
            let a_pair = if PAIR {
                f64x2::new([rest[0], rest[1]])
            } else {
                f64x2::ZERO
            };
            let a_odd = if ODD { rest[rest.len() - 1] } else { 0.0 };
            for (((acc, pair_acc), odd_acc), b) in
                quads.iter_mut().zip(&mut pairs).zip(&mut odd).zip(b_row)
            {
                // A fused multiply-add where the build has FMA, else a
                // product then a sum: either way one fixed order.
                for (acc_quad, &a_quad) in acc.iter_mut().zip(&a_quads) {
                    *acc_quad = a_quad.mul_add(*b, *acc_quad);
                }
                let b = b.as_array();
                if PAIR {
                    *pair_acc = a_pair.mul_add(f64x2::new([b[0], b[1]]), *pair_acc);
                }
                if ODD {
                    *odd_acc = mul_add(a_odd, b[0], *odd_acc);
                }
            }
        }
    }
    (quads, pairs, odd)
}

/// Computes the `MR × NR` block at `(i, j)` of [`gemm_nn`] from the packed
/// `B` block and stores it.
#[inline(always)]
fn block_nn_store<
    const MR: usize,
    const Q: usize,
    const PAIR: bool,
    const ODD: bool,
    const NR: usize,
>(
    c: &mut [f64],
    ldc: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    packed_b: &[f64x4],
    beta: f64,
    part: Part,
    shape: Shape,
    i: usize,
    j: usize,
) {
    // Range of p where some row of the block has a nonzero A[i, p].
    let (p0, p1) = match shape {
        Shape::Dense => (0, k),
        Shape::Lower => (0, k.min(i + MR)),
        Shape::Upper => (i.min(k), k),
    };
    let (quads, pairs, odd) = block_nn::<MR, Q, PAIR, ODD, NR>(a, lda, packed_b, i, p0, p1);
    // Only blocks that cross the diagonal need the per-entry test.
    let masked = part == Part::Lower && i + 1 < j + NR;
    for jj in 0..NR {
        let c_col = &mut c[i + (j + jj) * ldc..][..MR];
        if masked {
            for (ii, cij) in c_col.iter_mut().enumerate() {
                if i + ii < j + jj {
                    continue;
                }
                let v = if ii < 4 * Q {
                    quads[jj][ii / 4].as_array()[ii % 4]
                } else if PAIR && ii < 4 * Q + 2 {
                    pairs[jj].as_array()[ii - 4 * Q]
                } else {
                    odd[jj]
                };
                // beta == 0 must not read C (it may hold garbage such as NaN).
                *cij = if beta == 0.0 {
                    alpha * v
                } else {
                    beta * *cij + alpha * v
                };
            }
            continue;
        }
        // Lanes as vectors (the same operations as the scalar path).
        let (c_quads, rest) = c_col.as_chunks_mut::<4>();
        let (alpha4, beta4) = (f64x4::splat(alpha), f64x4::splat(beta));
        for (c_quad, &v) in c_quads.iter_mut().zip(&quads[jj]) {
            *c_quad = if beta == 0.0 {
                alpha4 * v
            } else {
                beta4 * f64x4::new(*c_quad) + alpha4 * v
            }
            .to_array();
        }
        let (c_pair, c_odd) = rest.split_at_mut(2 * usize::from(PAIR));
        if PAIR {
            let (alpha2, beta2) = (f64x2::splat(alpha), f64x2::splat(beta));
            let v = pairs[jj];
            let old = f64x2::new([c_pair[0], c_pair[1]]);
            let new = if beta == 0.0 {
                alpha2 * v
            } else {
                beta2 * old + alpha2 * v
            };
            c_pair.copy_from_slice(new.as_array());
        }
        if ODD {
            let cij = &mut c_odd[0];
            *cij = if beta == 0.0 {
                alpha * odd[jj]
            } else {
                beta * *cij + alpha * odd[jj]
            };
        }
    }
}

/// One column block (`NR` columns from `j`) of [`gemm_nn`]: packs the block
/// of `B` once, each entry broadcast into a four-lane vector, then runs the
/// row blocks.
fn column_block_nn<const NR: usize>(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    beta: f64,
    part: Part,
    shape: Shape,
    j: usize,
    scratch: &mut [f64x4],
) {
    let packed_b = &mut scratch[..NR * k];
    // Exact-length column views, so the packing loop has no bounds checks.
    let b_cols: [&[f64]; NR] = std::array::from_fn(|jj| &b[(j + jj) * ldb..][..k]);
    for (p, row) in packed_b.chunks_exact_mut(NR).enumerate() {
        for (dst, b_col) in row.iter_mut().zip(&b_cols) {
            *dst = f64x4::splat(b_col[p]);
        }
    }
    let packed_b = &*packed_b;
    // In lower mode the blocks whose last row lies above column j are empty.
    let mut i = match part {
        Part::Full => 0,
        Part::Lower => j - j % BLOCK_ROWS,
    };
    // One block of MR = 4·Q + 2·PAIR + ODD rows at the current i.
    macro_rules! block {
        ($mr:expr, $q:expr, $pair:expr, $odd:expr) => {
            block_nn_store::<{ $mr }, { $q }, $pair, $odd, NR>(
                c, ldc, k, alpha, a, lda, packed_b, beta, part, shape, i, j,
            )
        };
    }
    while i + BLOCK_ROWS <= m {
        if i + BLOCK_ROWS + 1 == m {
            // One row left over: a taller last block instead of a 1-row one,
            // whose loop would pay the loads and overhead of a full block.
            block!(BLOCK_ROWS + 1, BLOCK_QUADS, false, true);
            return;
        }
        block!(BLOCK_ROWS, BLOCK_QUADS, false, false);
        i += BLOCK_ROWS;
    }
    // The rows left over (fewer than BLOCK_ROWS): quads, a pair, an odd row.
    match m - i {
        0 => {}
        1 => block!(1, 0, false, true),
        2 => block!(2, 0, true, false),
        3 => block!(3, 0, true, true),
        4 => block!(4, 1, false, false),
        5 => block!(5, 1, false, true),
        6 => block!(6, 1, true, false),
        rows => {
            debug_assert_eq!(rows, 7, "fewer than BLOCK_ROWS rows are left");
            block!(7, 1, true, true)
        }
    }
}

/// Products up to this many multiply-adds skip the packing and blocking of
/// [`gemm_nn`], whose fixed costs would outweigh them (a unicycle's 3 × 3).
const SMALL_PRODUCT: usize = 64;

/// [`gemm_nn`] one entry at a time, for small sizes. Each entry is summed
/// over `p` in increasing order from zero, as in the blocked path.
#[inline]
fn gemm_nn_small(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    beta: f64,
    part: Part,
    shape: Shape,
) {
    for j in 0..n {
        let i_start = match part {
            Part::Full => 0,
            Part::Lower => j,
        };
        for i in i_start..m {
            let (p0, p1) = match shape {
                Shape::Dense => (0, k),
                Shape::Lower => (0, k.min(i + 1)),
                Shape::Upper => (i.min(k), k),
            };
            let mut v = 0.0;
            if p0 < p1 {
                let a_row = a[i + p0 * lda..].iter().step_by(lda);
                for (a_ip, b_pj) in a_row.zip(&b[p0 + j * ldb..p1 + j * ldb]) {
                    v = mul_add(*a_ip, *b_pj, v);
                }
            }
            let cij = &mut c[i + j * ldc];
            // beta == 0 must not read C (it may hold garbage such as NaN).
            *cij = if beta == 0.0 {
                alpha * v
            } else {
                beta * *cij + alpha * v
            };
        }
    }
}

/// `C = beta·C + alpha·A B` for column-major `A` (`m × k`, leading
/// dimension `lda`), `B` (`k × n`, `ldb`) and `C` (`m × n`, `ldc`); with
/// `beta == 0` the old `C` is not read. With [`Part::Lower`] only
/// `C[i, j]` with `i ≥ j` is written; `shape` says which triangle of `A`
/// is nonzero, and the products with the other one are skipped, except
/// within the blocks on the diagonal: there the zeros must be stored. `scratch` holds at least
/// [`gemm_nn_scratch_len`]`(k)` pairs (a caller's buffer, so nothing
/// allocates). Register-blocked outer products (see [`block_nn`]): the
/// backward pass's kernel, where [`gemm_tn`]'s dot products would be bound
/// by loads and horizontal sums.
#[inline]
pub(crate) fn gemm_nn(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    beta: f64,
    part: Part,
    shape: Shape,
    scratch: &mut [f64x4],
) {
    debug_assert!(lda >= m && ldb >= k && ldc >= m);
    debug_assert!(k == 0 || a.len() >= (k - 1) * lda + m);
    debug_assert!(n == 0 || b.len() >= (n - 1) * ldb + k);
    debug_assert!(n == 0 || c.len() >= (n - 1) * ldc + m);
    debug_assert!(scratch.len() >= gemm_nn_scratch_len(k));
    if m * n * k <= SMALL_PRODUCT {
        gemm_nn_small(c, ldc, m, n, k, alpha, a, lda, b, ldb, beta, part, shape);
    } else {
        gemm_nn_blocked(
            c, ldc, m, n, k, alpha, a, lda, b, ldb, beta, part, shape, scratch,
        );
    }
}

/// The register-blocked path of [`gemm_nn`]; out of line, so that the
/// small-size path does not pay for its large stack frame.
#[inline(never)]
fn gemm_nn_blocked(
    c: &mut [f64],
    ldc: usize,
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    beta: f64,
    part: Part,
    shape: Shape,
    scratch: &mut [f64x4],
) {
    let mut j = 0;
    while j + BLOCK_COLS <= n {
        if j + BLOCK_COLS + 1 == n {
            // One column left over: a 5-column last block (as for the rows).
            column_block_nn::<{ BLOCK_COLS + 1 }>(
                c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, shape, j, scratch,
            );
            return;
        }
        column_block_nn::<BLOCK_COLS>(
            c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, shape, j, scratch,
        );
        j += BLOCK_COLS;
    }
    match n - j {
        0 => {}
        1 => column_block_nn::<1>(
            c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, shape, j, scratch,
        ),
        2 => column_block_nn::<2>(
            c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, shape, j, scratch,
        ),
        _ => column_block_nn::<3>(
            c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, shape, j, scratch,
        ),
    }
}

/// Sizes below which the backward pass is so small (a unicycle's 3 states
/// and 2 inputs) that [`gemm_tn`]'s dot products beat transposing for
/// [`gemm_nn`]: the blocked kernel only pays off from a few blocks on.
/// Fixed, not tied to the block height, so the path does not depend on the
/// build's vector width.
const SMALL_SIZE: usize = 8;

/// Whether [`gemm_tn`] or [`gemm_nn`] on a transpose serves the backward
/// pass (see [`SMALL_SIZE`]).
pub(crate) const fn is_small(ndx: usize, nu: usize) -> bool {
    ndx < SMALL_SIZE && nu < SMALL_SIZE
}

/// `C = beta·C + alpha·Aᵀ B` for column-major `A` (`k × m`), `B` (`k × n`),
/// `C` (`m × n`): by [`gemm_tn`] when `small`, else by [`gemm_nn`] on `a_t`,
/// the transpose of `A` the caller wrote (skipped when small), with
/// nonzero pattern `shape`.
pub(crate) fn gemm_tn_via_transpose(
    small: bool,
    c: &mut [f64],
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    a_t: &[f64],
    b: &[f64],
    beta: f64,
    part: Part,
    shape: Shape,
    scratch: &mut [f64x4],
) {
    if small {
        gemm_tn(c, m, n, k, alpha, a, b, beta, part);
    } else {
        gemm_nn(
            c, m, m, n, k, alpha, a_t, m, b, k, beta, part, shape, scratch,
        );
    }
}

/// Writes the transpose of the column-major `rows × cols` matrix `a` into
/// `at` (`cols × rows`), so that `Aᵀ B` products can run as [`gemm_nn`].
/// Writes run contiguously (reads are strided): strided stores cost more.
pub(crate) fn transpose(at: &mut [f64], a: &[f64], rows: usize, cols: usize) {
    debug_assert_eq!(a.len(), rows * cols);
    debug_assert_eq!(at.len(), rows * cols);
    for (i, at_col) in at.chunks_exact_mut(cols).enumerate() {
        for (v, a_col) in at_col.iter_mut().zip(a.chunks_exact(rows)) {
            *v = a_col[i];
        }
    }
}

/// A column-major matrix with its zero entries dropped (compressed sparse
/// columns), rebuilt in place without allocating once it has capacity for
/// every entry. Dynamics Jacobians often are mostly zero: the rows of states
/// that only integrate their inputs are identity or zero (the SBCD walk's
/// `F_x` holds 40–46 of 625 entries, the LQR benchmark's `A = I`).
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
    /// shape given at construction), rows increasing within each column,
    /// without a branch per entry: each entry is written to a small stack
    /// buffer and the count moves on only past a non-zero one (a pattern the
    /// branch predictor cannot learn then costs nothing), and only the
    /// non-zeros reach the stored arrays, which may be far from the cache.
    pub(crate) fn compress(&mut self, f: &[f64]) {
        debug_assert_eq!(f.len(), self.value.len());
        self.start.clear();
        self.start.push(0);
        let mut count = 0;
        if self.rows > 0 {
            for column in f.chunks_exact(self.rows) {
                for (i, &v) in column.iter().enumerate() {
                    self.row_index[count] = i as u32;
                    self.value[count] = v;
                    count += usize::from(v != 0.0);
                }
                self.start.push(count);
            }
        }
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
    /// (up to the sign of zeros). [`dots`] sums row `p`'s term in lane
    /// `p mod 4` (in the tail past the last whole quad), `p` increasing, by
    /// [`mul_add`]: here every entry is one four-lane fused multiply-add
    /// whose multiplier is zero in all lanes but its own (adding an exact
    /// zero to the others), plus one into the tail, so that no lane is
    /// chosen by an index or a branch.
    pub(crate) fn gemv_tn(&self, y: &mut [f64], alpha: f64, x: &[f64], beta: f64) {
        debug_assert_eq!(x.len(), self.rows);
        debug_assert_eq!(y.len(), self.start.len() - 1);
        let tail_start = 4 * (self.rows / 4);
        for (yj, range) in y.iter_mut().zip(self.start.windows(2)) {
            let (mut lanes, mut tail) = (f64x4::ZERO, 0.0);
            let entries = range[0]..range[1];
            for (&i, &v) in self.row_index[entries.clone()]
                .iter()
                .zip(&self.value[entries])
            {
                let i = i as usize;
                let in_tail = usize::from(i >= tail_start);
                let lane = (i & 3) * (1 - in_tail) + 4 * in_tail;
                let selector = f64x4::new(LANE_SELECTORS[lane]);
                let xi = x[i];
                lanes = (selector * f64x4::splat(v)).mul_add(f64x4::splat(xi), lanes);
                tail = mul_add(v * in_tail as f64, xi, tail);
            }
            let l = lanes.as_array();
            let dot = (l[0] + l[1]) + (l[2] + l[3]) + tail;
            // beta == 0 must not read y (it may hold garbage such as NaN).
            *yj = if beta == 0.0 {
                alpha * dot
            } else {
                beta * *yj + alpha * dot
            };
        }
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

/// `C += A F` for column-major `A` (`m × k`, `k` the rows of `F`) and `C`
/// (`m × n`, `n` the columns of `F`) over the stored entries of `F`: column
/// `j` of `C` gains `F_ij` times column `i` of `A`, a contiguous axpy, so
/// the cost is `m · nnz(F)` instead of `m · k · n`.
pub(crate) fn gemm_acc_sparse_right(c: &mut [f64], m: usize, a: &[f64], f: &SparseColumns) {
    debug_assert_eq!(a.len(), m * f.rows);
    debug_assert_eq!(c.len(), m * (f.start.len() - 1));
    if m == 0 {
        return;
    }
    for (c_col, range) in c.chunks_exact_mut(m).zip(f.start.windows(2)) {
        let entries = range[0]..range[1];
        for (&i, &fij) in f.row_index[entries.clone()].iter().zip(&f.value[entries]) {
            let i = i as usize;
            let a_col = &a[i * m..(i + 1) * m];
            for (ci, ai) in c_col.iter_mut().zip(a_col) {
                *ci += fij * ai;
            }
        }
    }
}

/// Whether every entry is finite, without a branch per entry: `x·0` is
/// `±0` for finite `x` and NaN for an infinity or NaN, so four lanes of
/// such products vectorise and one test at the end decides.
pub(crate) fn all_finite(v: &[f64]) -> bool {
    let (chunks, tail) = v.as_chunks::<4>();
    let mut acc = [0.0f64; 4];
    for c in chunks {
        for l in 0..4 {
            acc[l] += c[l] * 0.0;
        }
    }
    let t = tail.iter().fold(0.0, |s, x| s + x * 0.0);
    !(acc.iter().any(|a| a.is_nan()) || t.is_nan())
}

/// The dot products of `R` equally long columns with `x`, sharing the loads
/// of `x` and running `R` independent chains (one dot product at a time is
/// bound by the latency of its single chain). Each is summed in four lanes
/// (lane `l` over `p ≡ l mod 4`, `p` increasing, by [`mul_add`]'s
/// arithmetic), then `(l0 + l1) + (l2 + l3) + tail`: the same bits for any
/// `R`.
#[inline(always)]
fn dots<const R: usize>(cols: [&[f64]; R], x: &[f64]) -> [f64; R] {
    let (x_quads, x_tail) = x.as_chunks::<4>();
    let col_quads: [&[[f64; 4]]; R] = std::array::from_fn(|r| {
        assert_eq!(cols[r].len(), x.len(), "columns as long as x");
        cols[r].as_chunks::<4>().0
    });
    let mut acc = [f64x4::ZERO; R];
    for (p, &x_quad) in x_quads.iter().enumerate() {
        let x_quad = f64x4::new(x_quad);
        for (acc_r, col) in acc.iter_mut().zip(&col_quads) {
            *acc_r = f64x4::new(col[p]).mul_add(x_quad, *acc_r);
        }
    }
    let tail_start = 4 * x_quads.len();
    std::array::from_fn(|r| {
        let mut tail = 0.0;
        for (a, b) in cols[r][tail_start..].iter().zip(x_tail) {
            tail = mul_add(*a, *b, tail);
        }
        let l = acc[r].as_array();
        (l[0] + l[1]) + (l[2] + l[3]) + tail
    })
}

/// `y = beta·y + alpha·Aᵀ x` for column-major `A` (`k × m`): four columns'
/// dot products at a time (see [`dots`]).
#[inline]
pub(crate) fn gemv_tn(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64], beta: f64) {
    let k = x.len();
    let store = |yi: &mut f64, v: f64| {
        // beta == 0 must not read y (it may hold garbage such as NaN).
        *yi = if beta == 0.0 {
            alpha * v
        } else {
            beta * *yi + alpha * v
        };
    };
    if k == 0 {
        y.iter_mut().for_each(|yi| store(yi, 0.0));
        return;
    }
    let a = &a[..k * y.len()];
    let (y_quads, y_rest) = y.as_chunks_mut::<4>();
    let (a_quads, a_rest) = a.split_at(4 * k * y_quads.len());
    for (ys, cols) in y_quads.iter_mut().zip(a_quads.chunks_exact(4 * k)) {
        let d = dots::<4>(std::array::from_fn(|r| &cols[r * k..(r + 1) * k]), x);
        for (yi, v) in ys.iter_mut().zip(d) {
            store(yi, v);
        }
    }
    for (yi, col) in y_rest.iter_mut().zip(a_rest.chunks_exact(k)) {
        store(yi, dots::<1>([col], x)[0]);
    }
}

/// `y += alpha·A x` for column-major `A` (`m × k`), `y` of length `m`.
/// Four columns per pass over `y`: each `y_i` still receives the terms in
/// the order p = 0, 1, … (bitwise the same as one column at a time), with a
/// quarter of the loads and stores of `y`.
#[inline]
pub(crate) fn gemv_acc(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64]) {
    let m = y.len();
    if x.len() < 4 {
        // Too short to block (a unicycle's 2 inputs): one column at a time.
        for (p, &xp) in x.iter().enumerate() {
            let s = alpha * xp;
            for (yi, ai) in y.iter_mut().zip(&a[p * m..(p + 1) * m]) {
                *yi += ai * s;
            }
        }
        return;
    }
    let a = &a[..m * x.len()];
    let (x4, x_rest) = x.as_chunks::<4>();
    let (a4, a_rest) = a.split_at(4 * m * x4.len());
    for (xs, cols) in x4.iter().zip(a4.chunks_exact(4 * m)) {
        let s = xs.map(|xp| alpha * xp);
        let (c0, rest) = cols.split_at(m);
        let (c1, rest) = rest.split_at(m);
        let (c2, c3) = rest.split_at(m);
        for ((((yi, a0), a1), a2), a3) in y.iter_mut().zip(c0).zip(c1).zip(c2).zip(c3) {
            *yi = (((*yi + a0 * s[0]) + a1 * s[1]) + a2 * s[2]) + a3 * s[3];
        }
    }
    for (&xp, col) in x_rest.iter().zip(a_rest.chunks_exact(m.max(1))) {
        let s = alpha * xp;
        for (yi, ai) in y.iter_mut().zip(col) {
            *yi += ai * s;
        }
    }
}

/// Writes to `out` (cleared first) the indices of the columns of the
/// column-major matrix `a` with `rows` rows that hold a non-zero entry.
/// Nothing allocates while `out` has capacity for every column.
pub(crate) fn nonzero_columns(a: &[f64], rows: usize, out: &mut Vec<usize>) {
    out.clear();
    if rows == 0 {
        return;
    }
    for (j, column) in a.chunks_exact(rows).enumerate() {
        if column.iter().any(|v| *v != 0.0) {
            out.push(j);
        }
    }
}

/// `C[i, j] += alpha · A[:, i] · B[:, j]` for `i` in `a_columns` and `j` in
/// `b_columns` (with `lower_only`, for `i ≥ j` only), where `A` and `B` are
/// column-major with `k` rows and `C` has `m` rows. The product `Aᵀ B`
/// restricted to the listed columns: with the zero columns of sparse
/// constraint Jacobians left out, it adds exactly what the dense product
/// would (up to the sign of zeros) at a fraction of the work.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_tn_on_columns(
    c: &mut [f64],
    m: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    a_columns: &[usize],
    b: &[f64],
    b_columns: &[usize],
    lower_only: bool,
) {
    for &j in b_columns {
        let bj = &b[j * k..(j + 1) * k];
        for &i in a_columns {
            if lower_only && i < j {
                continue;
            }
            c[i + j * m] += alpha * dot(&a[i * k..(i + 1) * k], bj);
        }
    }
}

/// Copies the lower triangle of the square `n × n` matrix onto its upper
/// triangle, column by column of the upper part (contiguous writes).
pub(crate) fn mirror_lower(c: &mut [f64], n: usize) {
    for i in 1..n {
        for j in 0..i {
            c[j + i * n] = c[i + j * n];
        }
    }
}

/// In-place Cholesky factorisation `A = L Lᵀ` of the symmetric `n × n`
/// matrix whose lower triangle is given; `L` overwrites the lower triangle
/// (the upper one is not read and is left as it was). Returns `false` when a
/// pivot is not positive and finite (the matrix is not numerically positive
/// definite); the contents are then unspecified.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    debug_assert_eq!(a.len(), n * n);
    // Right-looking: each finished column updates all later ones. Entry
    // (i, j) still receives its updates in the order p = 0, 1, …, j − 1 (as
    // left-looking would), but consecutive updates go to different columns,
    // so they do not wait on each other through memory.
    for p in 0..n {
        let (done, rest) = a.split_at_mut((p + 1) * n);
        let col_p = &mut done[p * n..];
        let d = col_p[p];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let s = d.sqrt();
        col_p[p] = s;
        let inv = 1.0 / s;
        for v in &mut col_p[p + 1..] {
            *v *= inv;
        }
        let col_p = &*col_p;
        for (q, col_j) in rest.chunks_exact_mut(n).enumerate() {
            let j = p + 1 + q;
            let ljp = col_p[j];
            if ljp != 0.0 {
                for (cj, cp) in col_j[j..].iter_mut().zip(&col_p[j..]) {
                    *cj -= ljp * cp;
                }
            }
        }
    }
    true
}

/// Writes `L⁻¹` of the lower-triangular factor of [`cholesky_in_place`]
/// into `inverse` (`n × n`, zeros above the diagonal), column by column by
/// forward substitution on the identity. The `n` reciprocals of the
/// diagonal go to `reciprocals` first, so the `n²/2` substitution steps
/// multiply instead of divide (a division costs several multiplications).
pub(crate) fn invert_lower(l: &[f64], n: usize, inverse: &mut [f64], reciprocals: &mut [f64]) {
    debug_assert_eq!(l.len(), n * n);
    debug_assert_eq!(inverse.len(), n * n);
    debug_assert_eq!(reciprocals.len(), n);
    for (p, r) in reciprocals.iter_mut().enumerate() {
        *r = 1.0 / l[p * n + p];
    }
    inverse.fill(0.0);
    for j in 0..n {
        inverse[j * n + j] = 1.0;
    }
    // Step p of the substitution for every column at once: the columns are
    // independent, so their steps overlap instead of each waiting on the
    // previous one through memory. Each entry still receives its updates in
    // the order p = j, j + 1, … (the same arithmetic as column by column).
    for p in 0..n {
        let r = reciprocals[p];
        let l_col = &l[p * n + p + 1..(p + 1) * n];
        for x in inverse.chunks_exact_mut(n).take(p + 1) {
            let v = x[p] * r;
            x[p] = v;
            for (xi, li) in x[p + 1..].iter_mut().zip(l_col) {
                *xi -= v * li;
            }
        }
    }
}

/// Solves `L Y = B` in place (`B` is `n × ncols`, column-major) with the
/// lower-triangular factor of [`cholesky_in_place`].
pub(crate) fn solve_lower_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    for bcol in b.chunks_exact_mut(n) {
        for p in 0..n {
            let lcol = &l[p * n..(p + 1) * n];
            let v = bcol[p] / lcol[p];
            bcol[p] = v;
            if v != 0.0 {
                for (bi, li) in bcol[p + 1..].iter_mut().zip(&lcol[p + 1..]) {
                    *bi -= v * li;
                }
            }
        }
    }
}

/// Solves `Lᵀ X = Y` in place (`Y` is `n × ncols`, column-major); the
/// solver uses the explicit `L⁻¹` instead, this checks it in tests.
#[cfg(test)]
fn solve_lower_transposed_in_place(l: &[f64], n: usize, y: &mut [f64]) {
    for ycol in y.chunks_exact_mut(n) {
        for p in (0..n).rev() {
            let lcol = &l[p * n..(p + 1) * n];
            let s = dot(&lcol[p + 1..], &ycol[p + 1..]);
            ycol[p] = (ycol[p] - s) / lcol[p];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn test_matrix(r: usize, c: usize, seed: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 13) as f64 * 0.37 + seed).sin())
    }

    #[test]
    fn sparse_right_products_equal_the_dense_products() {
        // F with a dynamics Jacobian's pattern: a dense top block with
        // holes, identity and zero rows below; A dense. C += A F must match
        // the dense product, and compressing again reuses the buffers.
        let (m, k, n) = (27, 25, 25);
        let a = test_matrix(m, k, 0.7);
        let mut f = DMatrix::<f64>::zeros(k, n);
        for j in 0..n {
            for i in 0..12 {
                if (i + j) % 3 == 0 {
                    f[(i, j)] = ((i * 5 + j) as f64 * 0.11).cos();
                }
            }
            if j >= 12 {
                f[(j, j)] = 1.0;
            }
        }
        let mut sparse = SparseColumns::with_capacity(k, n);
        sparse.compress(DMatrix::<f64>::from_element(k, n, 1.0).as_slice());
        assert_eq!(sparse.nonzeros(), k * n);
        sparse.compress(f.as_slice());
        assert_eq!(sparse.nonzeros(), f.iter().filter(|v| **v != 0.0).count());
        assert!(sparse.nonzeros() < k * n / 4);
        let c0 = test_matrix(m, n, 2.3);
        let mut c = c0.clone();
        gemm_acc_sparse_right(c.as_mut_slice(), m, a.as_slice(), &sparse);
        let expected = &c0 + &a * &f;
        assert!((&c - &expected).amax() <= 1e-13 * expected.amax());
    }

    #[test]
    fn sparse_matrix_vector_products_equal_the_dense_ones_bitwise() {
        // The solver's iterates must not depend on whether a knot's F ran
        // sparse or dense, so the sparse products must reproduce the dense
        // kernels' bits, at sizes with and without a tail past the quads.
        for (rows, cols) in [(25, 25), (25, 27), (24, 7), (5, 3), (3, 5)] {
            let mut f = test_matrix(rows, cols, 0.4);
            for (idx, v) in f.iter_mut().enumerate() {
                if (idx * 7) % 5 != 0 {
                    *v = 0.0;
                }
            }
            let mut sparse = SparseColumns::with_capacity(rows, cols);
            sparse.compress(f.as_slice());
            let nonzeros = f.iter().filter(|v| **v != 0.0).count();
            assert_eq!(sparse.nonzeros(), nonzeros);
            assert!(at_most_nonzeros(f.as_slice(), nonzeros));
            assert!(!at_most_nonzeros(f.as_slice(), nonzeros - 1));
            let x = test_matrix(cols, 1, 1.9);
            let y0 = test_matrix(rows, 1, 0.2);
            let (mut dense_y, mut sparse_y) = (y0.clone(), y0.clone());
            gemv_acc(dense_y.as_mut_slice(), 0.7, f.as_slice(), x.as_slice());
            sparse.gemv_acc(sparse_y.as_mut_slice(), 0.7, x.as_slice());
            assert_eq!(dense_y, sparse_y, "F x at {rows} × {cols}");
            let v = test_matrix(rows, 1, 2.6);
            let w0 = test_matrix(cols, 1, 0.8);
            for beta in [0.0, 1.0] {
                let (mut dense_w, mut sparse_w) = (w0.clone(), w0.clone());
                gemv_tn(
                    dense_w.as_mut_slice(),
                    -1.3,
                    f.as_slice(),
                    v.as_slice(),
                    beta,
                );
                sparse.gemv_tn(sparse_w.as_mut_slice(), -1.3, v.as_slice(), beta);
                assert_eq!(dense_w, sparse_w, "Fᵀ v at {rows} × {cols}, beta {beta}");
            }
        }
    }

    #[test]
    fn products_on_nonzero_columns_equal_the_dense_products() {
        // Jacobian-like A (k × m) and B (k × n) with zeroed columns.
        let (k, m, n) = (32, 25, 27);
        let mut a = test_matrix(k, m, 0.3);
        let mut b = test_matrix(k, n, 1.1);
        for j in [0, 4, 5, 6, 11, 17, 18, 24] {
            a.as_mut_slice()[j * k..(j + 1) * k].fill(0.0);
        }
        for j in [1, 2, 3, 9, 20, 26] {
            b.as_mut_slice()[j * k..(j + 1) * k].fill(0.0);
        }
        let (mut a_cols, mut b_cols) = (Vec::with_capacity(m), Vec::with_capacity(n));
        nonzero_columns(a.as_slice(), k, &mut a_cols);
        nonzero_columns(b.as_slice(), k, &mut b_cols);
        assert_eq!(a_cols.len(), m - 8);
        assert!(!b_cols.contains(&9) && b_cols.contains(&10));
        let start = test_matrix(m, n, 2.0);
        let mut c = start.clone();
        gemm_tn_on_columns(
            c.as_mut_slice(),
            m,
            k,
            0.5,
            a.as_slice(),
            &a_cols,
            b.as_slice(),
            &b_cols,
            false,
        );
        let expected = &start + a.transpose() * &b * 0.5;
        assert!((c - &expected).amax() < 1e-12);
        // Lower-only on a square product leaves the strict upper triangle alone.
        let aa = test_matrix(m, m, 0.0);
        let mut lower = aa.clone();
        gemm_tn_on_columns(
            lower.as_mut_slice(),
            m,
            k,
            1.0,
            a.as_slice(),
            &a_cols,
            a.as_slice(),
            &a_cols,
            true,
        );
        let full = &aa + a.transpose() * &a;
        for j in 0..m {
            for i in 0..m {
                let want = if i >= j { full[(i, j)] } else { aa[(i, j)] };
                assert!((lower[(i, j)] - want).abs() < 1e-12, "({i}, {j})");
            }
        }
    }

    #[test]
    fn gemm_tn_matches_nalgebra_for_odd_and_even_sizes() {
        for &(m, n, k) in &[(1, 1, 1), (3, 2, 5), (25, 27, 25), (27, 25, 26), (4, 7, 9)] {
            let a = test_matrix(k, m, 0.1);
            let b = test_matrix(k, n, 0.7);
            let c0 = test_matrix(m, n, 1.3);
            let mut c = c0.clone();
            gemm_tn(
                c.as_mut_slice(),
                m,
                n,
                k,
                -2.0,
                a.as_slice(),
                b.as_slice(),
                0.5,
                Part::Full,
            );
            let expected = &c0 * 0.5 - a.transpose() * &b * 2.0;
            assert!((c - expected).amax() < 1e-12);
        }
    }

    #[test]
    fn gemm_tn_lower_writes_only_the_lower_triangle() {
        let n = 7;
        let a = test_matrix(5, n, 0.2);
        let mut c = DMatrix::from_element(n, n, f64::NAN);
        gemm_tn(
            c.as_mut_slice(),
            n,
            n,
            5,
            1.0,
            a.as_slice(),
            a.as_slice(),
            0.0,
            Part::Lower,
        );
        let expected = a.transpose() * &a;
        for j in 0..n {
            for i in 0..n {
                if i >= j {
                    assert!((c[(i, j)] - expected[(i, j)]).abs() < 1e-12);
                } else {
                    assert!(c[(i, j)].is_nan());
                }
            }
        }
    }

    #[test]
    fn cholesky_and_solves_invert_a_positive_definite_matrix() {
        let n = 9;
        let m = test_matrix(n, n, 0.3);
        let a = &m * m.transpose() + DMatrix::identity(n, n);
        let mut l = a.clone();
        assert!(cholesky_in_place(l.as_mut_slice(), n));
        let b = test_matrix(n, 4, 0.9);
        let mut x = b.clone();
        solve_lower_in_place(l.as_slice(), n, x.as_mut_slice());
        solve_lower_transposed_in_place(l.as_slice(), n, x.as_mut_slice());
        assert!((&a * x - b).amax() < 1e-10);
    }

    /// `A` with zeros where `shape` says so.
    fn shaped(a: DMatrix<f64>, shape: Shape) -> DMatrix<f64> {
        DMatrix::from_fn(a.nrows(), a.ncols(), |i, p| match shape {
            Shape::Dense => a[(i, p)],
            Shape::Lower if p <= i => a[(i, p)],
            Shape::Upper if p >= i => a[(i, p)],
            _ => 0.0,
        })
    }

    #[test]
    fn gemm_nn_matches_nalgebra_for_odd_and_even_sizes() {
        // Sizes cover every row remainder of either block height (0…7 and
        // the taller last blocks), every column remainder, the solver's
        // 25/27 and a k shorter than a block.
        let sizes = [
            (1, 1, 1),
            (2, 3, 2),
            (3, 5, 4),
            (5, 6, 3),
            (6, 7, 9),
            (7, 9, 1),
            (9, 2, 8),
            (25, 27, 25),
            (27, 25, 27),
            (25, 25, 27),
            (27, 52, 25),
            (1, 9, 8),
            (9, 1, 9),
            (3, 30, 3),
            (13, 13, 13),
            (12, 5, 7),
            (20, 11, 6),
            (15, 4, 10),
            (17, 9, 12),
            (14, 6, 5),
        ];
        let mut scratch = vec![f64x4::ZERO; gemm_nn_scratch_len(60)];
        for &(m, n, k) in &sizes {
            for shape in [Shape::Dense, Shape::Lower, Shape::Upper] {
                let a = shaped(test_matrix(m, k, 0.1), shape);
                let b = test_matrix(k, n, 0.7);
                let c0 = test_matrix(m, n, 1.3);
                let mut c = c0.clone();
                gemm_nn(
                    c.as_mut_slice(),
                    m,
                    m,
                    n,
                    k,
                    -2.0,
                    a.as_slice(),
                    m,
                    b.as_slice(),
                    k,
                    0.5,
                    Part::Full,
                    shape,
                    &mut scratch,
                );
                let expected = &c0 * 0.5 - &a * &b * 2.0;
                assert!(
                    (c - expected).amax() < 1e-12,
                    "m {m} n {n} k {k} shape {}",
                    shape as u8
                );
            }
        }
    }

    #[test]
    fn gemm_nn_lower_writes_only_the_lower_triangle_and_ignores_old_c() {
        let mut scratch = vec![f64x4::ZERO; gemm_nn_scratch_len(30)];
        for &(n, k) in &[(1, 3), (4, 2), (5, 5), (8, 7), (9, 4), (25, 27), (27, 25)] {
            let a = test_matrix(n, k, 0.2);
            let b = test_matrix(k, n, 0.5);
            // beta = 0 must not read C: NaN there must not leak.
            let mut c = DMatrix::from_element(n, n, f64::NAN);
            gemm_nn(
                c.as_mut_slice(),
                n,
                n,
                n,
                k,
                1.0,
                a.as_slice(),
                n,
                b.as_slice(),
                k,
                0.0,
                Part::Lower,
                Shape::Dense,
                &mut scratch,
            );
            let expected = &a * &b;
            for j in 0..n {
                for i in 0..n {
                    if i >= j {
                        assert!((c[(i, j)] - expected[(i, j)]).abs() < 1e-12, "n {n} k {k}");
                    } else {
                        assert!(c[(i, j)].is_nan());
                    }
                }
            }
        }
    }

    #[test]
    fn gemm_nn_respects_leading_dimensions() {
        // Sub-blocks of larger buffers: A rows 2.. of a 9-row buffer, B rows
        // 1.. of an 8-row buffer, C rows 3.. of an 11-row buffer.
        let (m, n, k) = (6, 5, 7);
        let a_big = test_matrix(9, k, 0.3);
        let b_big = test_matrix(8, n, 0.6);
        let mut c_big = test_matrix(11, n, 0.9);
        let c0 = c_big.clone();
        let mut scratch = vec![f64x4::ZERO; gemm_nn_scratch_len(k)];
        gemm_nn(
            &mut c_big.as_mut_slice()[3..],
            11,
            m,
            n,
            k,
            1.0,
            &a_big.as_slice()[2..],
            9,
            &b_big.as_slice()[1..],
            8,
            1.0,
            Part::Full,
            Shape::Dense,
            &mut scratch,
        );
        let product = a_big.rows(2, m) * b_big.rows(1, k);
        for j in 0..n {
            for i in 0..11 {
                let expected = if (3..3 + m).contains(&i) {
                    c0[(i, j)] + product[(i - 3, j)]
                } else {
                    c0[(i, j)]
                };
                assert!((c_big[(i, j)] - expected).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn gemm_nn_is_bitwise_reproducible() {
        let (m, n, k) = (25, 27, 25);
        let a = test_matrix(m, k, 0.4);
        let b = test_matrix(k, n, 0.8);
        let mut scratch = vec![f64x4::ZERO; gemm_nn_scratch_len(k)];
        let mut run = || {
            let mut c = DMatrix::zeros(m, n);
            gemm_nn(
                c.as_mut_slice(),
                m,
                m,
                n,
                k,
                1.0,
                a.as_slice(),
                m,
                b.as_slice(),
                k,
                0.0,
                Part::Full,
                Shape::Dense,
                &mut scratch,
            );
            c
        };
        let first = run();
        let second = run();
        assert!(
            first
                .iter()
                .zip(second.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        // The summation order is documented: from zero, p increasing (so
        // the small-size path gives the same bits as the blocked one), in
        // the build's one multiply-add.
        for j in 0..n {
            for i in 0..m {
                let mut v = 0.0;
                for p in 0..k {
                    v = mul_add(a[(i, p)], b[(p, j)], v);
                }
                assert_eq!(first[(i, j)].to_bits(), v.to_bits());
            }
        }
    }

    #[test]
    fn transpose_and_mirror_match_nalgebra() {
        for &(r, c) in &[(1, 1), (3, 5), (25, 27)] {
            let a = test_matrix(r, c, 0.2);
            let mut at = DMatrix::zeros(c, r);
            transpose(at.as_mut_slice(), a.as_slice(), r, c);
            assert_eq!(at, a.transpose());
        }
        let mut s = test_matrix(7, 7, 0.1);
        mirror_lower(s.as_mut_slice(), 7);
        assert_eq!(s, s.transpose());
    }

    #[test]
    fn invert_lower_inverts_the_cholesky_factor() {
        for n in [1, 2, 5, 27] {
            let m = test_matrix(n, n, 0.3);
            let a = &m * m.transpose() + DMatrix::identity(n, n);
            let mut l = a.clone();
            assert!(cholesky_in_place(l.as_mut_slice(), n));
            let l_lower = l.lower_triangle();
            let mut inverse = DMatrix::from_element(n, n, f64::NAN);
            let mut reciprocals = vec![0.0; n];
            invert_lower(l.as_slice(), n, inverse.as_mut_slice(), &mut reciprocals);
            assert!((&l_lower * &inverse - DMatrix::identity(n, n)).amax() < 1e-12);
            assert!((&l_lower * l_lower.transpose() - &a).amax() < 1e-10);
        }
    }

    #[test]
    fn gemv_acc_sums_columns_in_order() {
        for &(m, k) in &[(1, 1), (3, 4), (25, 27), (27, 25), (6, 9)] {
            let a = test_matrix(m, k, 0.5);
            let x = test_matrix(k, 1, 0.2);
            let y0 = test_matrix(m, 1, 1.1);
            let mut y = y0.clone();
            gemv_acc(y.as_mut_slice(), -1.5, a.as_slice(), x.as_slice());
            // One column at a time, the order the blocked loop must keep.
            let mut expected = y0.clone();
            for p in 0..k {
                let s = -1.5 * x[p];
                for i in 0..m {
                    expected[i] += a[(i, p)] * s;
                }
            }
            assert!(
                y.iter()
                    .zip(expected.iter())
                    .all(|(u, v)| u.to_bits() == v.to_bits())
            );
            assert!((y - (&y0 - &a * &x * 1.5)).amax() < 1e-12);
        }
    }

    #[test]
    fn gemv_tn_matches_nalgebra_and_sums_every_row_alike() {
        for &(k, m) in &[(1, 1), (3, 4), (25, 27), (27, 25), (6, 9), (0, 3), (8, 5)] {
            let a = test_matrix(k, m, 0.3);
            let x = test_matrix(k, 1, 0.9);
            let y0 = test_matrix(m, 1, 1.7);
            let mut y = y0.clone();
            gemv_tn(y.as_mut_slice(), -1.5, a.as_slice(), x.as_slice(), 0.5);
            assert!((&y - (&y0 * 0.5 - a.transpose() * &x * 1.5)).amax() < 1e-12);
            // A row computed in a block of four has the bits of the same
            // row computed alone.
            for i in 0..m {
                let alone = dots::<1>([&a.as_slice()[i * k..(i + 1) * k]], x.as_slice())[0];
                assert_eq!(y[i].to_bits(), (0.5 * y0[i] + -1.5 * alone).to_bits());
            }
            // beta = 0 ignores a NaN in y.
            let mut y = DMatrix::from_element(m, 1, f64::NAN);
            gemv_tn(y.as_mut_slice(), 1.0, a.as_slice(), x.as_slice(), 0.0);
            assert!((y - a.transpose() * &x).amax() < 1e-12);
        }
    }

    #[test]
    fn all_finite_finds_any_infinity_or_nan() {
        let mut v = vec![1.0; 11];
        assert!(all_finite(&v));
        assert!(all_finite(&[]));
        for i in [0, 3, 7, 10] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                v[i] = bad;
                assert!(!all_finite(&v), "index {i}");
                v[i] = -2.5;
            }
        }
    }

    #[test]
    fn cholesky_rejects_an_indefinite_matrix() {
        let mut a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!cholesky_in_place(a.as_mut_slice(), 2));
    }
}
