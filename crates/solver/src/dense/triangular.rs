//! Cholesky factorisation of a tall panel and triangular solves.

use super::vector::dot;
use super::{Isa, array_of, dispatched};

dispatched! {
    /// Left-looking Cholesky factorisation of a tall panel: `a` is
    /// column-major with `m` rows and `n ≤ m` columns, its first `n` rows the
    /// lower triangle of a symmetric `A`, the rows below a block `B`. `A =
    /// L Lᵀ`: `L` overwrites the first `n` rows (the entries above the
    /// diagonal are not read and are left as they were) and `B L⁻ᵀ` the
    /// rest, in the same pass (see [`cholesky_panel_on`]). Returns `false`
    /// when a pivot is not positive and finite (`A` is not numerically
    /// positive definite); the contents are then unspecified.
    pub(crate) fn cholesky_panel<'a>(a: &'a mut [f64], m: usize, n: usize) -> bool
        => cholesky_panel_on;
    /// `X = −B L⁻¹` in place of the rows `n..m` of a panel factorised by
    /// [`cholesky_panel`] (rows `0..n` hold `L`): a backward substitution
    /// on all of `B`'s rows at once (see [`negated_right_solve_on`]).
    pub(crate) fn negated_right_solve<'a>(a: &'a mut [f64], m: usize, n: usize)
        => negated_right_solve_on;
    /// Solves `L Y = B` in place (`B` is `n × ncols`, column-major) with the
    /// lower-triangular factor of [`cholesky_panel`].
    pub(crate) fn solve_lower_in_place<'a>(l: &'a [f64], n: usize, b: &'a mut [f64])
        => solve_lower_in_place_on;
}

/// In-place Cholesky factorisation `A = L Lᵀ` of the symmetric `n × n`
/// matrix whose lower triangle is given: [`cholesky_panel`] without rows
/// below.
#[cfg(test)]
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    cholesky_panel(a, n, n)
}

/// [`cholesky_panel`] on `isa`. Left-looking: column `j` gathers the
/// updates of the finished columns in registers, a block of rows at a time,
/// and is stored once. Entry `(i, j)` receives them in the order `p = 0, 1,
/// …, j − 1`, each a product then a difference, skipping the `p` with
/// `L[j, p] = 0`, then is scaled by `1 / L[j, j]` (`L[j, j]` is the square
/// root of its own difference). The rows of `B` are the same recursion as
/// those of `L` below the diagonal, `X[i, j] = (B[i, j] − Σ_{p<j} L[j, p]
/// X[i, p]) / L[j, j]`, i.e. `X Lᵀ = B`: they ride along each column's
/// chain of square root and division as independent work.
#[inline(always)]
fn cholesky_panel_on<I: Isa>(isa: I, a: &mut [f64], m: usize, n: usize) -> bool {
    debug_assert!(n <= m);
    debug_assert_eq!(a.len(), m * n);
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * m);
        let col = &mut rest[..m];
        let rows = m - j;
        if rows >= 32 && I::BLOCK_ROWS >= 8 {
            column_blocks::<I, 8>(isa, col, done, m, j);
        } else if rows >= 16 {
            column_blocks::<I, 4>(isa, col, done, m, j);
        } else if rows >= 8 {
            column_blocks::<I, 2>(isa, col, done, m, j);
        } else if rows >= 4 {
            column_blocks::<I, 1>(isa, col, done, m, j);
        } else {
            for (r, v) in col.iter_mut().enumerate().skip(j) {
                let mut acc = *v;
                for l_p in done.chunks_exact(m).take(j) {
                    let ljp = l_p[j];
                    if ljp != 0.0 {
                        acc -= ljp * l_p[r];
                    }
                }
                *v = acc;
            }
        }
        let d = col[j];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let s = d.sqrt();
        col[j] = s;
        let inv = 1.0 / s;
        for v in &mut col[j + 1..] {
            *v *= inv;
        }
    }
    true
}

/// Rows `j..m` (at least `4·Q`) of column `j` of [`cholesky_panel`]
/// less the finished columns' updates, in blocks of `4·Q` rows from row
/// `j` and one more ending at row `m`. That one is computed first, from the
/// column as given, and stored last: where it overlaps the block before,
/// both computed the same values, and no narrower blocks or scalar rows
/// remain.
#[inline(always)]
fn column_blocks<I: Isa, const Q: usize>(
    isa: I,
    col: &mut [f64],
    done: &[f64],
    m: usize,
    j: usize,
) {
    let last = column_updates::<I, Q>(isa, col, done, m, j, m - 4 * Q);
    let mut r0 = j;
    while r0 + 4 * Q <= m {
        let sums = column_updates::<I, Q>(isa, col, done, m, j, r0);
        store_block(isa, col, r0, sums);
        r0 += 4 * Q;
    }
    store_block(isa, col, m - 4 * Q, last);
}

/// Rows `r0 .. r0 + 4·Q` of column `j` of [`cholesky_panel`] less
/// `L[j, p] L[.., p]` for the finished columns `p < j` (`done`, `m` rows
/// each), in registers.
#[inline(always)]
fn column_updates<I: Isa, const Q: usize>(
    isa: I,
    col: &[f64],
    done: &[f64],
    m: usize,
    j: usize,
    r0: usize,
) -> [I::F4; Q] {
    let (block, _) = col[r0..r0 + 4 * Q].as_chunks::<4>();
    let mut acc: [I::F4; Q] = array_of(isa.splat4(0.0), |q| isa.load4(block[q]));
    for l_p in done.chunks_exact(m).take(j) {
        let ljp = l_p[j];
        if ljp != 0.0 {
            let l4 = isa.splat4(ljp);
            let (quads, _) = l_p[r0..r0 + 4 * Q].as_chunks::<4>();
            for (acc_q, &l_q) in acc.iter_mut().zip(quads) {
                *acc_q = isa.sub4(*acc_q, isa.mul4(l4, isa.load4(l_q)));
            }
        }
    }
    acc
}

/// Stores `Q` four-lane registers at `col[r0..]`.
#[inline(always)]
pub(super) fn store_block<I: Isa, const Q: usize>(
    isa: I,
    col: &mut [f64],
    r0: usize,
    acc: [I::F4; Q],
) {
    let (quads, _) = col[r0..r0 + 4 * Q].as_chunks_mut::<4>();
    for (quad, acc_q) in quads.iter_mut().zip(acc) {
        *quad = isa.array4(acc_q);
    }
}

/// [`negated_right_solve`] on `isa`: `X L = −B` for the rows `n..m`,
/// column by column from the last, `X[i, j] = (−B[i, j] − Σ_{p>j} L[p, j]
/// X[i, p]) / L[j, j]` with `p` decreasing (the column finished last comes
/// last, so the terms before it overlap its chain), each term a product
/// then a difference, skipping `L[p, j] = 0`, and the sum scaled by
/// `1 / L[j, j]`. Every row of `B` is one lane of the column's register
/// blocks: for the backward pass's `[Yᵀ; yᵀ]`, the transposed gains
/// `[Kᵀ; kᵀ] = −[Yᵀ; yᵀ] L⁻¹` of all of `K = −L⁻ᵀ Y` and `k = −L⁻ᵀ y`
/// at once, with no explicit `L⁻¹`.
#[inline(always)]
fn negated_right_solve_on<I: Isa>(isa: I, a: &mut [f64], m: usize, n: usize) {
    debug_assert!(n <= m);
    debug_assert_eq!(a.len(), m * n);
    let rows = m - n;
    for j in (0..n).rev() {
        let (head, later) = a.split_at_mut((j + 1) * m);
        let col = &mut head[j * m..];
        let inv = 1.0 / col[j];
        if rows >= 32 && I::BLOCK_ROWS >= 8 {
            solve_blocks::<I, 8>(isa, col, later, m, n, j, inv);
        } else if rows >= 16 {
            solve_blocks::<I, 4>(isa, col, later, m, n, j, inv);
        } else if rows >= 8 {
            solve_blocks::<I, 2>(isa, col, later, m, n, j, inv);
        } else if rows >= 4 {
            solve_blocks::<I, 1>(isa, col, later, m, n, j, inv);
        } else {
            for r in n..m {
                let mut acc = -col[r];
                for (p, x_p) in (j + 1..n).zip(later.chunks_exact(m)).rev() {
                    let lpj = col[p];
                    if lpj != 0.0 {
                        acc -= lpj * x_p[r];
                    }
                }
                col[r] = acc * inv;
            }
        }
    }
}

/// Rows `n..m` (at least `4·Q`) of column `j` of [`negated_right_solve`],
/// in blocks of `4·Q` rows and one more ending at row `m`, computed first
/// and stored last (as [`column_blocks`]).
#[inline(always)]
fn solve_blocks<I: Isa, const Q: usize>(
    isa: I,
    col: &mut [f64],
    later: &[f64],
    m: usize,
    n: usize,
    j: usize,
    inv: f64,
) {
    let last = solve_updates::<I, Q>(isa, col, later, m, n, j, m - 4 * Q, inv);
    let mut r0 = n;
    while r0 + 4 * Q <= m {
        let sums = solve_updates::<I, Q>(isa, col, later, m, n, j, r0, inv);
        store_block(isa, col, r0, sums);
        r0 += 4 * Q;
    }
    store_block(isa, col, m - 4 * Q, last);
}

/// Rows `r0 .. r0 + 4·Q` of column `j` of [`negated_right_solve`]: `−B`
/// less `L[p, j] X[.., p]` for the finished columns `p > j` (`later`, `m`
/// rows each), scaled by `inv`, in registers.
#[inline(always)]
#[allow(
    clippy::too_many_arguments,
    reason = "a BLAS-style kernel: sizes, scalars and operands"
)]
fn solve_updates<I: Isa, const Q: usize>(
    isa: I,
    col: &[f64],
    later: &[f64],
    m: usize,
    n: usize,
    j: usize,
    r0: usize,
    inv: f64,
) -> [I::F4; Q] {
    let (block, _) = col[r0..r0 + 4 * Q].as_chunks::<4>();
    let minus_one = isa.splat4(-1.0);
    let mut acc: [I::F4; Q] = array_of(isa.splat4(0.0), |q| {
        isa.mul4(minus_one, isa.load4(block[q]))
    });
    for (p, x_p) in (j + 1..n).zip(later.chunks_exact(m)).rev() {
        let lpj = col[p];
        if lpj != 0.0 {
            let l4 = isa.splat4(lpj);
            let (quads, _) = x_p[r0..r0 + 4 * Q].as_chunks::<4>();
            for (acc_q, &x_q) in acc.iter_mut().zip(quads) {
                *acc_q = isa.sub4(*acc_q, isa.mul4(l4, isa.load4(x_q)));
            }
        }
    }
    let inv4 = isa.splat4(inv);
    array_of(isa.splat4(0.0), |q| isa.mul4(acc[q], inv4))
}
/// [`solve_lower_in_place`] on `isa` (a column at a time, vectorised by the
/// compiler).
#[inline(always)]
fn solve_lower_in_place_on<I: Isa>(_isa: I, l: &[f64], n: usize, b: &mut [f64]) {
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

/// Solves `Lᵀ X = Y` in place (`Y` is `n × ncols`, column-major) with the
/// lower-triangular factor of [`cholesky_panel`]: for vectors (the chord
/// model, the second-order correction), as dot products.
pub(crate) fn solve_lower_transposed_in_place(l: &[f64], n: usize, y: &mut [f64]) {
    for ycol in y.chunks_exact_mut(n) {
        for p in (0..n).rev() {
            let lcol = &l[p * n..(p + 1) * n];
            let s = dot(&lcol[p + 1..], &ycol[p + 1..]);
            ycol[p] = (ycol[p] - s) / lcol[p];
        }
    }
}
