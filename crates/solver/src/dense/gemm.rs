//! Matrix products: `Aᵀ B` as dot products and `A B` as register-blocked
//! outer products, transposes and symmetric completion.

use super::vector::dot_on;
use super::{Isa, LANES, array_of, dispatched, store};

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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    /// Every entry.
    Full,
    /// Entries on and below the diagonal only (for symmetric results).
    Lower,
}

dispatched! {
    /// `C = beta·C + alpha·Aᵀ B` for column-major `A` (`k × m`), `B`
    /// (`k × n`), `C` (`m × n`, leading dimension `ldc`); with `beta == 0`
    /// the old `C` is not read. With [`Part::Lower`] only `C[i, j]` with
    /// `i ≥ j` is written.
    #[allow(
        clippy::too_many_arguments,
        reason = "a BLAS-style kernel: sizes, scalars and operands"
    )]
    pub(crate) fn gemm_tn<'a>(
        c: &'a mut [f64],
        ldc: usize,
        m: usize,
        n: usize,
        k: usize,
        alpha: f64,
        a: &'a [f64],
        b: &'a [f64],
        beta: f64,
        part: Part,
    ) => gemm_tn_on;
    /// The small-size path of [`gemm_nn`].
    #[allow(
        clippy::too_many_arguments,
        reason = "a BLAS-style kernel: sizes, scalars and operands"
    )]
    fn gemm_nn_small<'a>(
        c: &'a mut [f64],
        ldc: usize,
        m: usize,
        n: usize,
        k: usize,
        alpha: f64,
        a: &'a [f64],
        lda: usize,
        b: &'a [f64],
        ldb: usize,
        b_transposed: bool,
        beta: f64,
        part: Part,
    ) => gemm_nn_small_on;
    /// The register-blocked path of [`gemm_nn`]; a call of its own, so that
    /// the small-size path does not pay for its large stack frame.
    #[allow(
        clippy::too_many_arguments,
        reason = "a BLAS-style kernel: sizes, scalars and operands"
    )]
    fn gemm_nn_blocked<'a>(
        c: &'a mut [f64],
        ldc: usize,
        m: usize,
        n: usize,
        k: usize,
        alpha: f64,
        a: &'a [f64],
        lda: usize,
        b: &'a [f64],
        ldb: usize,
        b_transposed: bool,
        beta: f64,
        part: Part,
    ) => gemm_nn_blocked_on;
    /// Writes the transpose of the column-major `rows × cols` matrix `a`
    /// into `at` (`cols × rows`), so that `Aᵀ B` products can run as
    /// [`gemm_nn`] (see [`transpose_strided_on`]).
    pub(crate) fn transpose<'a>(at: &'a mut [f64], a: &'a [f64], rows: usize, cols: usize)
        => transpose_on;
    /// [`transpose`] of a `rows × cols` block of leading dimension `lda`
    /// into one of leading dimension `ldat` (blocks of a tall panel).
    pub(crate) fn transpose_strided<'a>(
        at: &'a mut [f64],
        ldat: usize,
        a: &'a [f64],
        lda: usize,
        rows: usize,
        cols: usize,
    ) => transpose_strided_on;
    /// `C = A Bᵀ` on and below the diagonal blocks for operands stored in
    /// panels (see [`syrk_lower_panels_on`]).
    pub(crate) fn syrk_lower_panels<'a>(c: &'a mut [f64], m: usize, k: usize, a: &'a [f64], b: &'a [f64])
        => syrk_lower_panels_on;
}

/// [`gemm_tn`] on `isa`.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn gemm_tn_on<I: Isa>(
    isa: I,
    c: &mut [f64],
    ldc: usize,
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
    debug_assert!(ldc >= m && (n == 0 || c.len() >= (n - 1) * ldc + m));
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
                store(&mut c[i + j * ldc], alpha, beta, d[0]);
                store(&mut c[i + 1 + j * ldc], alpha, beta, d[1]);
                // In lower mode the entry (i, j+1) with i = j lies above the diagonal.
                if !(part == Part::Lower && i < j + 1) {
                    store(&mut c[i + (j + 1) * ldc], alpha, beta, d[2]);
                }
                store(&mut c[i + 1 + (j + 1) * ldc], alpha, beta, d[3]);
                i += 2;
            }
            if i < m {
                let a0 = &a[i * k..(i + 1) * k];
                store(&mut c[i + j * ldc], alpha, beta, dot_on(isa, a0, b0));
                if !(part == Part::Lower && i < j + 1) {
                    store(&mut c[i + (j + 1) * ldc], alpha, beta, dot_on(isa, a0, b1));
                }
            }
            j += 2;
        } else {
            while i < m {
                let a0 = &a[i * k..(i + 1) * k];
                store(&mut c[i + j * ldc], alpha, beta, dot_on(isa, a0, b0));
                i += 1;
            }
            j += 1;
        }
    }
}

/// Columns of `C` per register block of [`gemm_nn`]: each broadcast entry of
/// `B` feeds [`Isa::BLOCK_ROWS`] products. The accumulators plus the `A` slice
/// and one broadcast fit in the 16 vector registers of x86-64.
const BLOCK_COLS: usize = 4;

/// The accumulators of one `MR × NR` register block: per column, `Q`
/// four-lane vectors, then a pair and an odd row where `MR` asks for them.
type BlockSums<I, const Q: usize, const NR: usize> =
    ([[<I as Isa>::F4; Q]; NR], [<I as Isa>::F2; NR], [f64; NR]);

/// One `MR × NR` block `Σ_{p0 ≤ p < p1} A[i.., p] B[p, j..]` of [`gemm_nn`]
/// with `MR = 4·Q + 2·PAIR + ODD`, as an outer product per `p`: a contiguous
/// slice of column `p` of `A` (as `Q` four-lane vectors, a pair and an odd
/// row) times the `NR` entries of row `p` of `B`, each broadcast straight
/// from memory (a load, no shuffle), summed in registers. No horizontal
/// sums, and each loaded value feeds `NR` or `MR` products. Every entry is
/// summed over `p` in increasing order from zero (deterministic).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn block_nn<
    I: Isa,
    const MR: usize,
    const Q: usize,
    const PAIR: bool,
    const ODD: bool,
    const NR: usize,
    const BT: bool,
>(
    isa: I,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    i: usize,
    j: usize,
    p0: usize,
    p1: usize,
) -> BlockSums<I, Q, NR> {
    debug_assert_eq!(MR, 4 * Q + 2 * usize::from(PAIR) + usize::from(ODD));
    // Pairs of quads run as eight-lane vectors (one AVX-512 register, two
    // AVX ones): the same fused multiply-adds per lane. `octs[..][o]` for
    // `o < Q / 2` holds quads 2o and 2o + 1; an odd last quad runs alone.
    let mut octs = [[isa.splat8(0.0); Q]; NR];
    let mut quads = [[isa.splat4(0.0); Q]; NR];
    let mut pairs = [isa.splat2(0.0); NR];
    let mut odd = [0.0f64; NR];
    let (n_octs, last_quad) = (Q / 2, Q % 2 == 1);
    if p0 < p1 {
        let len = p1 - p0;
        // Exact-length views of the block's B rows p0..p1, one per column.
        // (With `BT`, `b` holds Bᵀ: row p of B is a slice of its column p.)
        let b_cols: [&[f64]; NR] = if BT {
            [&[]; NR]
        } else {
            array_of(&[], |jj| &b[(j + jj) * ldb + p0..][..len])
        };
        // The A column slices by offset: a runtime-strided chunk iterator
        // would divide by `lda` to count its chunks.
        let last = (p1 - 1) * lda + i + MR;
        assert!(last <= a.len(), "A has k columns of lda rows");
        let mut offset = p0 * lda + i;
        for t in 0..len {
            let col = &a[offset..offset + MR];
            offset += lda;
            let (a_eights, _) = col.as_chunks::<8>();
            let a_octs: [I::F8; Q] = array_of(isa.splat8(0.0), |o| {
                if o < n_octs {
                    isa.load8(a_eights[o])
                } else {
                    isa.splat8(0.0)
                }
            });
            let (a_fours, rest) = col.as_chunks::<4>();
            let a_quad = if last_quad {
                isa.load4(a_fours[Q - 1])
            } else {
                isa.splat4(0.0)
            };
            let a_pair = if PAIR {
                isa.load2([rest[0], rest[1]])
            } else {
                isa.splat2(0.0)
            };
            let a_odd = if ODD { rest[rest.len() - 1] } else { 0.0 };
            let b_row: &[f64] = if BT {
                &b[(p0 + t) * ldb + j..][..NR]
            } else {
                &[]
            };
            for (jj, ((((oct_acc, quad_acc), pair_acc), odd_acc), b_col)) in octs
                .iter_mut()
                .zip(&mut quads)
                .zip(&mut pairs)
                .zip(&mut odd)
                .zip(&b_cols)
                .enumerate()
            {
                let b = if BT { b_row[jj] } else { b_col[t] };
                // A fused multiply-add where the path has FMA, else a
                // product then a sum: either way one fixed order.
                let b8 = isa.splat8(b);
                for (acc, &a_oct) in oct_acc.iter_mut().zip(&a_octs).take(n_octs) {
                    *acc = isa.mul_add8(a_oct, b8, *acc);
                }
                if last_quad {
                    quad_acc[Q - 1] = isa.mul_add4(a_quad, isa.splat4(b), quad_acc[Q - 1]);
                }
                if PAIR {
                    *pair_acc = isa.mul_add2(a_pair, isa.splat2(b), *pair_acc);
                }
                if ODD {
                    *odd_acc = isa.mul_add(a_odd, b, *odd_acc);
                }
            }
        }
    }
    for (quad_acc, oct_acc) in quads.iter_mut().zip(&octs) {
        for (o, oct) in oct_acc.iter().enumerate().take(n_octs) {
            let lanes = isa.array8(*oct);
            quad_acc[2 * o] = isa.load4([lanes[0], lanes[1], lanes[2], lanes[3]]);
            quad_acc[2 * o + 1] = isa.load4([lanes[4], lanes[5], lanes[6], lanes[7]]);
        }
    }
    (quads, pairs, odd)
}

/// Computes the `MR × NR` block at `(i, j)` of [`gemm_nn`] and stores it.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn block_nn_store<
    I: Isa,
    const MR: usize,
    const Q: usize,
    const PAIR: bool,
    const ODD: bool,
    const NR: usize,
    const BT: bool,
>(
    isa: I,
    c: &mut [f64],
    ldc: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    lda: usize,
    b: &[f64],
    ldb: usize,
    beta: f64,
    part: Part,
    i: usize,
    j: usize,
    skip: usize,
) {
    let (quads, pairs, odd) =
        block_nn::<I, MR, Q, PAIR, ODD, NR, BT>(isa, a, lda, b, ldb, i, j, 0, k);
    let (alpha4, beta4) = (isa.splat4(alpha), isa.splat4(beta));
    let (alpha2, beta2) = (isa.splat2(alpha), isa.splat2(beta));
    for jj in 0..NR {
        let c_col = &mut c[i + (j + jj) * ldc..][..MR];
        // Rows `from..` of the column are stored: not the first `skip` (a
        // block overlapping the rows before) nor, in lower mode, those above
        // the diagonal. Whole quads past `from` are stored as vectors, the
        // one it cuts entry by entry (the same operations).
        let above_diagonal = match part {
            Part::Full => 0,
            Part::Lower => (j + jj).saturating_sub(i),
        };
        let from = skip.max(above_diagonal);
        let (c_quads, rest) = c_col.as_chunks_mut::<4>();
        for (q, (c_quad, &v)) in c_quads.iter_mut().zip(&quads[jj]).enumerate() {
            if 4 * q >= from {
                *c_quad = isa.array4(if beta == 0.0 {
                    isa.mul4(alpha4, v)
                } else {
                    isa.add4(isa.mul4(beta4, isa.load4(*c_quad)), isa.mul4(alpha4, v))
                });
            } else if 4 * q + 4 > from {
                let lanes = isa.array4(v);
                for (l, (cij, &vl)) in c_quad.iter_mut().zip(&lanes).enumerate() {
                    if 4 * q + l >= from {
                        store(cij, alpha, beta, vl);
                    }
                }
            }
        }
        let (c_pair, c_odd) = rest.split_at_mut(2 * usize::from(PAIR));
        if PAIR {
            let v = pairs[jj];
            if 4 * Q >= from {
                let old = isa.load2([c_pair[0], c_pair[1]]);
                let new = if beta == 0.0 {
                    isa.mul2(alpha2, v)
                } else {
                    isa.add2(isa.mul2(beta2, old), isa.mul2(alpha2, v))
                };
                c_pair.copy_from_slice(&isa.array2(new));
            } else {
                let lanes = isa.array2(v);
                for (l, (cij, &vl)) in c_pair.iter_mut().zip(&lanes).enumerate() {
                    if 4 * Q + l >= from {
                        store(cij, alpha, beta, vl);
                    }
                }
            }
        }
        if ODD && MR > from {
            store(&mut c_odd[0], alpha, beta, odd[jj]);
        }
    }
}

/// One column block (`NR` columns from `j`) of [`gemm_nn`]: its row blocks.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn column_block_nn<I: Isa, const NR: usize, const BT: bool>(
    isa: I,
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
    j: usize,
) {
    // In lower mode the blocks whose last row lies above column j are empty.
    let mut i = match part {
        Part::Full => 0,
        Part::Lower => j - j % I::BLOCK_ROWS,
    };
    let block_rows = I::BLOCK_ROWS;
    // One block of MR = 4·Q + 2·PAIR + ODD rows at the current i.
    macro_rules! block {
        ($mr:expr, $q:expr, $pair:expr, $odd:expr) => {
            block!($mr, $q, $pair, $odd, 0)
        };
        ($mr:expr, $q:expr, $pair:expr, $odd:expr, $skip:expr) => {
            block_nn_store::<I, { $mr }, { $q }, $pair, $odd, NR, BT>(
                isa, c, ldc, k, alpha, a, lda, b, ldb, beta, part, i, j, $skip,
            )
        };
    }
    // A full block (`$odd`: and one more row), as a match on the path's
    // constant height (a const generic cannot be computed from it).
    macro_rules! full_block {
        ($odd:expr, $skip:expr) => {
            match block_rows {
                4 => block!(4 + $odd as usize, 1, false, $odd, $skip),
                8 => block!(8 + $odd as usize, 2, false, $odd, $skip),
                _ => block!(16 + $odd as usize, 4, false, $odd, $skip),
            }
        };
    }
    while i + block_rows <= m {
        if i + block_rows + 1 == m {
            // One row left over: a taller last block instead of a 1-row one,
            // whose loop would pay the loads and overhead of a full block.
            full_block!(true, 0);
            return;
        }
        full_block!(false, 0);
        i += block_rows;
    }
    if i < m && m >= block_rows {
        // The rows left over as a full block ending at row m, overlapping
        // the one before, whose rows it computes again but does not store:
        // the narrow blocks' few accumulator chains were bound by the
        // latency of their multiply-adds.
        let done = i;
        i = m - block_rows;
        full_block!(false, done - i);
        return;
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
        7 => block!(7, 1, true, true),
        8 => block!(8, 2, false, false),
        9 => block!(9, 2, false, true),
        10 => block!(10, 2, true, false),
        11 => block!(11, 2, true, true),
        12 => block!(12, 3, false, false),
        13 => block!(13, 3, false, true),
        14 => block!(14, 3, true, false),
        rows => {
            debug_assert_eq!(rows, 15, "fewer than BLOCK_ROWS (at most 16) rows are left");
            block!(15, 3, true, true)
        }
    }
}

/// Products up to this many multiply-adds skip the blocking of
/// [`gemm_nn`], whose fixed costs would outweigh them (a unicycle's 3 × 3).
const SMALL_PRODUCT: usize = 64;

/// [`gemm_nn`] one entry at a time, for small sizes. Each entry is summed
/// over `p` in increasing order from zero, as in the blocked path.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn gemm_nn_small_on<I: Isa>(
    isa: I,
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
    b_transposed: bool,
    beta: f64,
    part: Part,
) {
    for j in 0..n {
        let i_start = match part {
            Part::Full => 0,
            Part::Lower => j,
        };
        for i in i_start..m {
            let mut v = 0.0;
            if k > 0 {
                let a_row = a[i..].iter().step_by(lda);
                if b_transposed {
                    for (a_ip, b_pj) in a_row.zip(b[j..].iter().step_by(ldb)).take(k) {
                        v = isa.mul_add(*a_ip, *b_pj, v);
                    }
                } else {
                    for (a_ip, b_pj) in a_row.zip(&b[j * ldb..k + j * ldb]) {
                        v = isa.mul_add(*a_ip, *b_pj, v);
                    }
                }
            }
            store(&mut c[i + j * ldc], alpha, beta, v);
        }
    }
}

/// `C = beta·C + alpha·A B` for column-major `A` (`m × k`, leading
/// dimension `lda`), `B` (`k × n`, `ldb`) and `C` (`m × n`, `ldc`); with
/// `beta == 0` the old `C` is not read. With [`Part::Lower`] only
/// `C[i, j]` with `i ≥ j` is written. Nothing allocates. Register-blocked outer products (see [`block_nn`]): the
/// backward pass's kernel, where [`gemm_tn`]'s dot products would be bound
/// by loads and horizontal sums.
#[inline]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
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
) {
    debug_assert!(ldb >= k && (n == 0 || b.len() >= (n - 1) * ldb + k));
    product_nn(c, ldc, m, n, k, alpha, a, lda, b, ldb, false, beta, part);
}

/// [`gemm_nn`] with `B` given as its transpose `b` (`n × k`, leading
/// dimension `ldb`): `C = beta·C + alpha·A bᵀ`, every entry summed as
/// [`gemm_nn`] sums it on `B` itself (the same bits), so that a block of a
/// panel serves as `B` without a transposed copy.
#[inline]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
pub(crate) fn gemm_nt(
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
) {
    debug_assert!(ldb >= n && (k == 0 || b.len() >= (k - 1) * ldb + n));
    product_nn(c, ldc, m, n, k, alpha, a, lda, b, ldb, true, beta, part);
}

/// [`gemm_nn`] (`b_transposed`: [`gemm_nt`]) on the small or the blocked
/// kernel by the product's size.
#[inline]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn product_nn(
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
    b_transposed: bool,
    beta: f64,
    part: Part,
) {
    debug_assert!(lda >= m && ldc >= m);
    debug_assert!(k == 0 || a.len() >= (k - 1) * lda + m);
    debug_assert!(n == 0 || c.len() >= (n - 1) * ldc + m);
    if m * n * k <= SMALL_PRODUCT {
        gemm_nn_small(
            c,
            ldc,
            m,
            n,
            k,
            alpha,
            a,
            lda,
            b,
            ldb,
            b_transposed,
            beta,
            part,
        );
    } else {
        gemm_nn_blocked(
            c,
            ldc,
            m,
            n,
            k,
            alpha,
            a,
            lda,
            b,
            ldb,
            b_transposed,
            beta,
            part,
        );
    }
}

/// [`gemm_nn_blocked`] on `isa`: column blocks of [`BLOCK_COLS`].
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn gemm_nn_blocked_on<I: Isa>(
    isa: I,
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
    b_transposed: bool,
    beta: f64,
    part: Part,
) {
    if b_transposed {
        blocked_nn_on::<I, true>(isa, c, ldc, m, n, k, alpha, a, lda, b, ldb, beta, part);
    } else {
        blocked_nn_on::<I, false>(isa, c, ldc, m, n, k, alpha, a, lda, b, ldb, beta, part);
    }
}

/// [`gemm_nn_blocked_on`] for one layout of `B` (`BT`: given as `Bᵀ`).
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn blocked_nn_on<I: Isa, const BT: bool>(
    isa: I,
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
) {
    let mut j = 0;
    while j + BLOCK_COLS <= n {
        if j + BLOCK_COLS + 1 == n {
            // One column left over: a 5-column last block (as for the rows).
            column_block_nn::<I, { BLOCK_COLS + 1 }, BT>(
                isa, c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, j,
            );
            return;
        }
        column_block_nn::<I, BLOCK_COLS, BT>(
            isa, c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, j,
        );
        j += BLOCK_COLS;
    }
    match n - j {
        0 => {}
        1 => column_block_nn::<I, 1, BT>(isa, c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, j),
        2 => column_block_nn::<I, 2, BT>(isa, c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, j),
        _ => column_block_nn::<I, 3, BT>(isa, c, ldc, m, k, alpha, a, lda, b, ldb, beta, part, j),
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
/// `C` (`m × n`, leading dimension `ldc`): by [`gemm_tn`] when `small`, else by [`gemm_nn`] on `a_t`,
/// the transpose of `A` the caller wrote (skipped when small).
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
pub(crate) fn gemm_tn_via_transpose(
    small: bool,
    c: &mut [f64],
    ldc: usize,
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    a: &[f64],
    a_t: &[f64],
    b: &[f64],
    beta: f64,
    part: Part,
) {
    if small {
        gemm_tn(c, ldc, m, n, k, alpha, a, b, beta, part);
    } else {
        gemm_nn(c, ldc, m, n, k, alpha, a_t, m, b, k, beta, part);
    }
}

/// [`transpose`] on `isa`.
#[inline(always)]
fn transpose_on<I: Isa>(isa: I, at: &mut [f64], a: &[f64], rows: usize, cols: usize) {
    debug_assert_eq!(a.len(), rows * cols);
    debug_assert_eq!(at.len(), rows * cols);
    transpose_strided_on(isa, at, cols, a, rows, rows, cols);
}

/// [`transpose_strided`] on `isa`: 4 × 4 blocks read as four column
/// slices, transposed in registers and written as four (a loop per entry
/// was bound by its own counting). The blocks are counted by plain ranges
/// and each column slice is cut once, into quads, per four columns: a
/// `step_by` loop that indexed every quad spent most of its time on the
/// counting and the bounds.
#[inline(always)]
fn transpose_strided_on<I: Isa>(
    isa: I,
    at: &mut [f64],
    ldat: usize,
    a: &[f64],
    lda: usize,
    rows: usize,
    cols: usize,
) {
    debug_assert!(lda >= rows && ldat >= cols);
    debug_assert!(cols == 0 || a.len() >= (cols - 1) * lda + rows);
    debug_assert!(rows == 0 || at.len() >= (rows - 1) * ldat + cols);
    let rows4 = rows - rows % 4;
    for jb in 0..cols / 4 {
        let j0 = 4 * jb;
        // Columns j0 … j0 + 3 of A, as quads of rows, and their rows past the last quad.
        let columns: [&[f64]; 4] = array_of(&[], |jj| &a[(j0 + jj) * lda..][..rows]);
        let quads: [&[[f64; 4]]; 4] = array_of(&[], |jj| columns[jj].as_chunks::<4>().0);
        let blocks = quads[0].iter().zip(quads[1]).zip(quads[2]).zip(quads[3]);
        for (ib, (((q0, q1), q2), q3)) in blocks.enumerate() {
            let block = [
                isa.load4(*q0),
                isa.load4(*q1),
                isa.load4(*q2),
                isa.load4(*q3),
            ];
            for (ii, row) in isa.transpose4(block).into_iter().enumerate() {
                at[(4 * ib + ii) * ldat + j0..][..4].copy_from_slice(&isa.array4(row));
            }
        }
        for i in rows4..rows {
            for (jj, column) in columns.iter().enumerate() {
                at[i * ldat + j0 + jj] = column[i];
            }
        }
    }
    for j in cols - cols % 4..cols {
        let column = &a[j * lda..][..rows];
        for (i, &v) in column.iter().enumerate() {
            at[i * ldat + j] = v;
        }
    }
}

/// Rows of `A` per panel of [`syrk_lower_panels`]: the register block's height.
pub(crate) const SYRK_BLOCK: usize = 8;
/// Where entry `(i, p)` of an `m × k` matrix stored in panels of
/// [`SYRK_BLOCK`] rows lies: each panel holds its rows for every `p`, the
/// [`SYRK_BLOCK`] entries of one `p` side by side.
pub(crate) const fn panel_index(i: usize, p: usize, k: usize) -> usize {
    (i / SYRK_BLOCK) * SYRK_BLOCK * k + p * SYRK_BLOCK + i % SYRK_BLOCK
}

/// `C = A Bᵀ` on and below the diagonal blocks, for `A` and `B` (`m × k`
/// each, `m` a multiple of [`SYRK_BLOCK`], stored in panels:
/// [`panel_index`]) and column-major `C` (`m × m`): `C[i, j] = Σ_p A[i, p]
/// B[j, p]`, summed from zero with `p` increasing by fused multiply-adds
/// where the path has them. With `B = A diag(σ)` it is the symmetric
/// `A diag(σ) Aᵀ`, whose lower triangle it computes (the entries above the
/// diagonal inside the diagonal blocks are written too). Register blocks
/// of 8 × 4 (8 × 8 on AVX-512: an accumulator per column, enough
/// independent chains of fused multiply-adds to fill its pipes) as outer
/// products (an 8-lane vector per column: one AVX-512 register, two AVX
/// ones), each `B` entry broadcast straight from memory: no packing
/// inside, and each block streams one contiguous panel of `A` against a
/// panel of `B` that stays in cache, however long the inner dimension (a
/// knot's constraint rows). The block's width changes no sum.
#[inline(always)]
fn syrk_lower_panels_on<I: Isa>(isa: I, c: &mut [f64], m: usize, k: usize, a: &[f64], b: &[f64]) {
    if I::BLOCK_ROWS >= 16 {
        syrk_lower_blocks::<I, 8>(isa, c, m, k, a, b);
    } else {
        syrk_lower_blocks::<I, 4>(isa, c, m, k, a, b);
    }
}

/// [`syrk_lower_panels_on`] in register blocks of 8 × `COLS` (`COLS`
/// dividing [`SYRK_BLOCK`]).
#[inline(always)]
fn syrk_lower_blocks<I: Isa, const COLS: usize>(
    isa: I,
    c: &mut [f64],
    m: usize,
    k: usize,
    a: &[f64],
    b: &[f64],
) {
    assert!(m.is_multiple_of(SYRK_BLOCK), "m is padded to whole panels");
    assert!(a.len() >= m * k && b.len() >= m * k && c.len() >= m * m);
    let panel = SYRK_BLOCK * k;
    for j in (0..m).step_by(COLS) {
        let (b_panel, offset) = (&b[(j / SYRK_BLOCK) * panel..][..panel], j % SYRK_BLOCK);
        for i in (j - offset..m).step_by(SYRK_BLOCK) {
            let a_panel = &a[(i / SYRK_BLOCK) * panel..][..panel];
            let mut acc = [isa.splat8(0.0); COLS];
            for (a_p, b_p) in a_panel
                .as_chunks::<SYRK_BLOCK>()
                .0
                .iter()
                .zip(b_panel.as_chunks::<SYRK_BLOCK>().0)
            {
                let a_p = isa.load8(*a_p);
                for (acc_j, &b_j) in acc.iter_mut().zip(&b_p[offset..offset + COLS]) {
                    *acc_j = isa.mul_add8(a_p, isa.splat8(b_j), *acc_j);
                }
            }
            for (jj, acc_j) in acc.iter().enumerate() {
                c[i + (j + jj) * m..][..SYRK_BLOCK].copy_from_slice(&isa.array8(*acc_j));
            }
        }
    }
}
