//! Cholesky factorisation and lower-triangular inverses and solves.

use super::gemm::transpose_on;
#[cfg(test)]
use super::vector::dot;
use super::{Isa, array_of, dispatched};

dispatched! {
    /// In-place Cholesky factorisation `A = L Lᵀ` of the symmetric `n × n`
    /// matrix whose lower triangle is given; `L` overwrites the lower
    /// triangle (the upper one is not read and is left as it was). Returns
    /// `false` when a pivot is not positive and finite (the matrix is not
    /// numerically positive definite); the contents are then unspecified.
    pub(crate) fn cholesky_in_place<'a>(a: &'a mut [f64], n: usize) -> bool
        => cholesky_in_place_on;
    /// Writes `L⁻ᵀ` of the lower-triangular factor of
    /// [`cholesky_in_place`] into `inverse_t` and its transpose `L⁻¹` into
    /// `inverse` (see [`invert_lower_on`]).
    pub(crate) fn invert_lower<'a>(
        l: &'a [f64],
        n: usize,
        inverse: &'a mut [f64],
        inverse_t: &'a mut [f64],
        reciprocals: &'a mut [f64],
    ) => invert_lower_on;
    /// Solves `L Y = B` in place (`B` is `n × ncols`, column-major) with the
    /// lower-triangular factor of [`cholesky_in_place`].
    pub(crate) fn solve_lower_in_place<'a>(l: &'a [f64], n: usize, b: &'a mut [f64])
        => solve_lower_in_place_on;
}

/// [`cholesky_in_place`] on `isa`.
#[inline(always)]
fn cholesky_in_place_on<I: Isa>(isa: I, a: &mut [f64], n: usize) -> bool {
    debug_assert_eq!(a.len(), n * n);
    // Left-looking: column j gathers the updates of the finished columns in
    // registers, a block of rows at a time, and is stored once. Entry (i, j)
    // receives them in the order p = 0, 1, …, j − 1, each a product then a
    // difference, skipping the p with L[j, p] = 0.
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let col = &mut rest[..n];
        if n - j >= 16 {
            column_blocks::<I, 4>(isa, col, done, n, j);
        } else if n - j >= 8 {
            column_blocks::<I, 2>(isa, col, done, n, j);
        } else if n - j >= 4 {
            column_blocks::<I, 1>(isa, col, done, n, j);
        } else {
            for (r, v) in col.iter_mut().enumerate().skip(j) {
                let mut acc = *v;
                for l_p in done.chunks_exact(n).take(j) {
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

/// Rows `j..n` (at least `4·Q`) of column `j` of [`cholesky_in_place`]
/// less the finished columns' updates, in blocks of `4·Q` rows from row
/// `j` and one more ending at row `n`. That one is computed first, from the
/// column as given, and stored last: where it overlaps the block before,
/// both computed the same values, and no narrower blocks or scalar rows
/// remain.
#[inline(always)]
fn column_blocks<I: Isa, const Q: usize>(
    isa: I,
    col: &mut [f64],
    done: &[f64],
    n: usize,
    j: usize,
) {
    let last = column_updates::<I, Q>(isa, col, done, n, j, n - 4 * Q);
    let mut r0 = j;
    while r0 + 4 * Q <= n {
        let sums = column_updates::<I, Q>(isa, col, done, n, j, r0);
        store_block(isa, col, r0, sums);
        r0 += 4 * Q;
    }
    store_block(isa, col, n - 4 * Q, last);
}

/// Rows `r0 .. r0 + 4·Q` of column `j` of [`cholesky_in_place`] less
/// `L[j, p] L[.., p]` for the finished columns `p < j` (`done`), in
/// registers.
#[inline(always)]
fn column_updates<I: Isa, const Q: usize>(
    isa: I,
    col: &[f64],
    done: &[f64],
    n: usize,
    j: usize,
    r0: usize,
) -> [I::F4; Q] {
    let (block, _) = col[r0..r0 + 4 * Q].as_chunks::<4>();
    let mut acc: [I::F4; Q] = array_of(isa.splat4(0.0), |q| isa.load4(block[q]));
    for l_p in done.chunks_exact(n).take(j) {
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

/// [`invert_lower`] on `isa`: `L⁻ᵀ` into `inverse_t` (`n × n`, zeros below
/// the diagonal) and its transpose `L⁻¹` into `inverse`. Column `i` of `L⁻ᵀ` is row `i` of `L⁻¹`, by forward
/// substitution on the identity, `X[i, c] = (δ_ic − Σ_{c ≤ p < i} L[i, p]
/// X[p, c]) / L[i, i]`: contiguous in `L⁻ᵀ`, so every `c` is one lane of
/// four-lane registers, summed over `p` increasing, each term a product then
/// a difference (the terms with `p < c`, where `X[p, c] = 0`, add nothing).
/// The `n` reciprocals of the diagonal go to `reciprocals` first, so that
/// the substitution multiplies instead of divides.
#[inline(always)]
fn invert_lower_on<I: Isa>(
    isa: I,
    l: &[f64],
    n: usize,
    inverse: &mut [f64],
    inverse_t: &mut [f64],
    reciprocals: &mut [f64],
) {
    debug_assert_eq!(l.len(), n * n);
    debug_assert_eq!(inverse.len(), n * n);
    debug_assert_eq!(inverse_t.len(), n * n);
    debug_assert_eq!(reciprocals.len(), n);
    for (p, r) in reciprocals.iter_mut().enumerate() {
        *r = 1.0 / l[p * n + p];
    }
    inverse_t.fill(0.0);
    for i in 0..n {
        let (done, rest) = inverse_t.split_at_mut(i * n);
        let row = &mut rest[..n];
        let mut c0 = 0;
        while c0 + 16 <= i {
            substitute_lanes::<I, 4>(isa, row, done, l, n, i, c0);
            c0 += 16;
        }
        if c0 + 8 <= i {
            substitute_lanes::<I, 2>(isa, row, done, l, n, i, c0);
            c0 += 8;
        }
        if c0 + 4 <= i {
            substitute_lanes::<I, 1>(isa, row, done, l, n, i, c0);
            c0 += 4;
        }
        for c in c0..i {
            let mut v = 0.0;
            for p in c..i {
                v -= l[p * n + i] * done[p * n + c];
            }
            row[c] = v;
        }
        let r = reciprocals[i];
        for v in &mut row[..i] {
            *v *= r;
        }
        row[i] = r;
    }
    transpose_on(isa, inverse, inverse_t, n, n);
}

/// Lanes `c0 .. c0 + 4·Q` of row `i` of `L⁻¹` in [`invert_lower`] before
/// the division: `−Σ_{c0 ≤ p < i} L[i, p] X[p, c]` from the finished rows
/// (`done`, columns of `L⁻ᵀ`), in registers.
#[inline(always)]
fn substitute_lanes<I: Isa, const Q: usize>(
    isa: I,
    row: &mut [f64],
    done: &[f64],
    l: &[f64],
    n: usize,
    i: usize,
    c0: usize,
) {
    let mut acc = [isa.splat4(0.0); Q];
    for p in c0..i {
        let l4 = isa.splat4(l[p * n + i]);
        let (quads, _) = done[p * n + c0..p * n + c0 + 4 * Q].as_chunks::<4>();
        for (acc_q, &x_q) in acc.iter_mut().zip(quads) {
            *acc_q = isa.sub4(*acc_q, isa.mul4(l4, isa.load4(x_q)));
        }
    }
    store_block(isa, row, c0, acc);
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

/// Solves `Lᵀ X = Y` in place (`Y` is `n × ncols`, column-major); the
/// solver uses the explicit `L⁻¹` instead, this checks it in tests.
#[cfg(test)]
pub(crate) fn solve_lower_transposed_in_place(l: &[f64], n: usize, y: &mut [f64]) {
    for ycol in y.chunks_exact_mut(n) {
        for p in (0..n).rev() {
            let lcol = &l[p * n..(p + 1) * n];
            let s = dot(&lcol[p + 1..], &ycol[p + 1..]);
            ycol[p] = (ycol[p] - s) / lcol[p];
        }
    }
}
