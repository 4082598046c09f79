//! Vector kernels: dot products, matrix-vector products, finiteness and
//! non-zero scans.

use super::{Isa, array_of, dispatched, store};

dispatched! {
    /// Dot product of two equally long slices, four lanes at a time (see
    /// [`dots`]).
    pub(crate) fn dot<'a>(x: &'a [f64], y: &'a [f64]) -> f64 => dot_on;
    /// `y = beta·y + alpha·Aᵀ x` for column-major `A` (`k × m`): four
    /// columns' dot products at a time (see [`dots`]).
    pub(crate) fn gemv_tn<'a>(y: &'a mut [f64], alpha: f64, a: &'a [f64], x: &'a [f64], beta: f64)
        => gemv_tn_on;
    /// `y = beta·y + alpha·A x` for column-major `A` (`m × k`, leading
    /// dimension `lda`), each entry summed as [`gemv_tn`] sums it on `Aᵀ`
    /// (the same bits; see [`gemv_as_dots_on`]).
    pub(crate) fn gemv_as_dots<'a>(
        y: &'a mut [f64],
        alpha: f64,
        a: &'a [f64],
        lda: usize,
        x: &'a [f64],
        beta: f64,
    ) => gemv_as_dots_on;
    /// `y += alpha·A x` for column-major `A` (`m × k`), `y` of length `m`
    /// (see [`gemv_acc_on`]).
    pub(crate) fn gemv_acc<'a>(y: &'a mut [f64], alpha: f64, a: &'a [f64], x: &'a [f64])
        => gemv_acc_on;
    /// Copies the lower triangle of the square `n × n` matrix onto its
    /// upper triangle (see [`mirror_lower_on`]).
    pub(crate) fn mirror_lower<'a>(c: &'a mut [f64], n: usize) => mirror_lower_on;
}

/// [`dot`] on `isa`.
#[inline(always)]
pub(super) fn dot_on<I: Isa>(isa: I, x: &[f64], y: &[f64]) -> f64 {
    dots::<I, 1>(isa, [x], y)[0]
}

/// Whether every entry is finite, without a branch per entry: `x·0` is
/// `±0` for finite `x` and NaN for an infinity or NaN, so sums of such
/// products in two chains of eight lanes (one chain waits on each add's
/// latency) decide with one test at the end. Not dispatched: most vectors
/// checked are a knot's few dozen entries, for which the dispatch cost
/// about as much as the scan; the build's own vector width does.
pub(crate) fn all_finite(v: &[f64]) -> bool {
    const LANES: usize = 16;
    let (blocks, tail) = v.as_chunks::<LANES>();
    let mut acc = [0.0f64; LANES];
    for block in blocks {
        for (acc, x) in acc.iter_mut().zip(block) {
            *acc += x * 0.0;
        }
    }
    let t = tail.iter().fold(0.0, |s, x| s + x * 0.0);
    !(acc.iter().any(|a| a.is_nan()) || t.is_nan())
}

/// The dot products of `R` equally long columns with `x`, sharing the loads
/// of `x` and running `R` independent chains (one dot product at a time is
/// bound by the latency of its single chain). Each is summed in four lanes
/// (lane `l` over `p ≡ l mod 4`, `p` increasing, by [`Isa::mul_add`]'s
/// arithmetic), then `(l0 + l1) + (l2 + l3) + tail`: the same bits for any
/// `R`.
#[inline(always)]
pub(super) fn dots<I: Isa, const R: usize>(isa: I, cols: [&[f64]; R], x: &[f64]) -> [f64; R] {
    let (x_quads, x_tail) = x.as_chunks::<4>();
    let col_quads: [&[[f64; 4]]; R] = array_of(&[], |r| {
        assert_eq!(cols[r].len(), x.len(), "columns as long as x");
        cols[r].as_chunks::<4>().0
    });
    let mut acc = [isa.splat4(0.0); R];
    for (p, &x_quad) in x_quads.iter().enumerate() {
        let x_quad = isa.load4(x_quad);
        for (acc_r, col) in acc.iter_mut().zip(&col_quads) {
            *acc_r = isa.mul_add4(isa.load4(col[p]), x_quad, *acc_r);
        }
    }
    let tail_start = 4 * x_quads.len();
    array_of(0.0, |r| {
        let mut tail = 0.0;
        for (a, b) in cols[r][tail_start..].iter().zip(x_tail) {
            tail = isa.mul_add(*a, *b, tail);
        }
        let l = isa.array4(acc[r]);
        (l[0] + l[1]) + (l[2] + l[3]) + tail
    })
}

/// [`gemv_tn`] on `isa`.
#[inline(always)]
fn gemv_tn_on<I: Isa>(isa: I, y: &mut [f64], alpha: f64, a: &[f64], x: &[f64], beta: f64) {
    let k = x.len();
    if k == 0 {
        y.iter_mut().for_each(|yi| store(yi, alpha, beta, 0.0));
        return;
    }
    let a = &a[..k * y.len()];
    let (y_quads, y_rest) = y.as_chunks_mut::<4>();
    let (a_quads, a_rest) = a.split_at(4 * k * y_quads.len());
    for (ys, cols) in y_quads.iter_mut().zip(a_quads.chunks_exact(4 * k)) {
        let d = dots::<I, 4>(isa, array_of(&[], |r| &cols[r * k..(r + 1) * k]), x);
        for (yi, v) in ys.iter_mut().zip(d) {
            store(yi, alpha, beta, v);
        }
    }
    for (yi, col) in y_rest.iter_mut().zip(a_rest.chunks_exact(k)) {
        store(yi, alpha, beta, dots::<I, 1>(isa, [col], x)[0]);
    }
}

/// [`gemv_as_dots`] on `isa`: four rows of `A` at a time, their entries
/// in lane `r` of four-lane accumulators, one accumulator per `p mod 4`
/// (the lanes of [`dots`]) and one for the tail past the last whole quad
/// of `x`, then `(l0 + l1) + (l2 + l3) + tail` per row: [`dots`]' order
/// on strided rows, loaded as contiguous column slices. `p` runs by quads
/// of `x`, so that each accumulator is named in the code and stays in a
/// register (chosen by `p mod 4` at run time, they were kept in memory).
#[inline(always)]
fn gemv_as_dots_on<I: Isa>(
    isa: I,
    y: &mut [f64],
    alpha: f64,
    a: &[f64],
    lda: usize,
    x: &[f64],
    beta: f64,
) {
    let (m, k) = (y.len(), x.len());
    debug_assert!(lda >= m && (k == 0 || a.len() >= (k - 1) * lda + m));
    let (x_quads, x_tail) = x.as_chunks::<4>();
    let tail_start = 4 * x_quads.len();
    let m4 = m - m % 4;
    for i in (0..m4 / 4).map(|b| 4 * b) {
        let column = |p: usize| isa.load4(a[p * lda + i..][..4].as_chunks::<4>().0[0]);
        let mut lanes = [isa.splat4(0.0); 4];
        let mut tail = isa.splat4(0.0);
        for (q, x_quad) in x_quads.iter().enumerate() {
            for (l, (acc, &xp)) in lanes.iter_mut().zip(x_quad).enumerate() {
                *acc = isa.mul_add4(column(4 * q + l), isa.splat4(xp), *acc);
            }
        }
        for (p, &xp) in x_tail.iter().enumerate() {
            tail = isa.mul_add4(column(tail_start + p), isa.splat4(xp), tail);
        }
        let (l, t) = (lanes.map(|v| isa.array4(v)), isa.array4(tail));
        for (r, yi) in y[i..i + 4].iter_mut().enumerate() {
            let dot = (l[0][r] + l[1][r]) + (l[2][r] + l[3][r]) + t[r];
            store(yi, alpha, beta, dot);
        }
    }
    for (i, yi) in y.iter_mut().enumerate().skip(m4) {
        let (mut lanes, mut tail) = ([0.0; 4], 0.0);
        for (q, x_quad) in x_quads.iter().enumerate() {
            for (l, (acc, &xp)) in lanes.iter_mut().zip(x_quad).enumerate() {
                *acc = isa.mul_add(a[(4 * q + l) * lda + i], xp, *acc);
            }
        }
        for (p, &xp) in x_tail.iter().enumerate() {
            tail = isa.mul_add(a[(tail_start + p) * lda + i], xp, tail);
        }
        let dot = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + tail;
        store(yi, alpha, beta, dot);
    }
}

/// [`gemv_acc`] four columns per pass over `y`: each `y_i` still receives
/// the terms in the order p = 0, 1, … (bitwise the same as one column at a
/// time), with a quarter of the loads and stores of `y`.
#[inline(always)]
fn gemv_acc_on<I: Isa>(_isa: I, y: &mut [f64], alpha: f64, a: &[f64], x: &[f64]) {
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
        // Eight entries at a time without an exit per entry (vectorises).
        let nonzero = column
            .chunks(8)
            .any(|c| c.iter().fold(false, |any, v| any | (*v != 0.0)));
        if nonzero {
            out.push(j);
        }
    }
}

/// [`mirror_lower`] on `isa`: the 4 × 4 blocks wholly below the diagonal
/// transposed in registers into their mirror blocks, the diagonal blocks
/// and the rows past the last whole block entry by entry.
#[inline(always)]
fn mirror_lower_on<I: Isa>(isa: I, c: &mut [f64], n: usize) {
    const B: usize = 4;
    assert!(c.len() >= n * n, "an n × n matrix");
    let whole = n / B;
    for j0 in (0..whole).map(|b| b * B) {
        for i0 in (j0 + B..whole * B).step_by(B) {
            // Column `j0 + jj`'s rows `i0 …`, as rows of the block's transpose.
            let columns = array_of(isa.splat4(0.0), |jj| {
                isa.load4(c[i0 + (j0 + jj) * n..][..B].try_into().expect("four rows"))
            });
            for (ii, row) in isa.transpose4(columns).into_iter().enumerate() {
                c[j0 + (i0 + ii) * n..][..B].copy_from_slice(&isa.array4(row));
            }
        }
    }
    for i in 1..n {
        let first = if i < whole * B { i / B * B } else { 0 };
        for j in first..i {
            c[j + i * n] = c[i + j * n];
        }
    }
}
