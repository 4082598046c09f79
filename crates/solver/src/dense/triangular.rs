//! Cholesky factorisation and lower-triangular inverses and solves.

use wide::f64x4;

#[cfg(test)]
use super::vector::dot;

/// In-place Cholesky factorisation `A = L Lᵀ` of the symmetric `n × n`
/// matrix whose lower triangle is given; `L` overwrites the lower triangle
/// (the upper one is not read and is left as it was). Returns `false` when a
/// pivot is not positive and finite (the matrix is not numerically positive
/// definite); the contents are then unspecified.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    debug_assert_eq!(a.len(), n * n);
    // Left-looking: column j gathers the updates of the finished columns in
    // registers, a block of rows at a time, and is stored once. Entry (i, j)
    // receives them in the order p = 0, 1, …, j − 1, each a product then a
    // difference, skipping the p with L[j, p] = 0.
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let col = &mut rest[..n];
        if n - j >= 16 {
            column_blocks::<4>(col, done, n, j);
        } else if n - j >= 8 {
            column_blocks::<2>(col, done, n, j);
        } else if n - j >= 4 {
            column_blocks::<1>(col, done, n, j);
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
fn column_blocks<const Q: usize>(col: &mut [f64], done: &[f64], n: usize, j: usize) {
    let last = column_updates::<Q>(col, done, n, j, n - 4 * Q);
    let mut r0 = j;
    while r0 + 4 * Q <= n {
        store_block(col, r0, column_updates::<Q>(col, done, n, j, r0));
        r0 += 4 * Q;
    }
    store_block(col, n - 4 * Q, last);
}

/// Rows `r0 .. r0 + 4·Q` of column `j` of [`cholesky_in_place`] less
/// `L[j, p] L[.., p]` for the finished columns `p < j` (`done`), in
/// registers.
#[inline(always)]
fn column_updates<const Q: usize>(
    col: &[f64],
    done: &[f64],
    n: usize,
    j: usize,
    r0: usize,
) -> [f64x4; Q] {
    let (block, _) = col[r0..r0 + 4 * Q].as_chunks::<4>();
    let mut acc: [f64x4; Q] = std::array::from_fn(|q| f64x4::new(block[q]));
    for l_p in done.chunks_exact(n).take(j) {
        let ljp = l_p[j];
        if ljp != 0.0 {
            let l4 = f64x4::splat(ljp);
            let (quads, _) = l_p[r0..r0 + 4 * Q].as_chunks::<4>();
            for (acc_q, &l_q) in acc.iter_mut().zip(quads) {
                *acc_q -= l4 * f64x4::new(l_q);
            }
        }
    }
    acc
}

/// Stores `Q` four-lane registers at `col[r0..]`.
#[inline(always)]
fn store_block<const Q: usize>(col: &mut [f64], r0: usize, acc: [f64x4; Q]) {
    let (quads, _) = col[r0..r0 + 4 * Q].as_chunks_mut::<4>();
    for (quad, acc_q) in quads.iter_mut().zip(acc) {
        *quad = acc_q.to_array();
    }
}

/// Writes `L⁻ᵀ` of the lower-triangular factor of [`cholesky_in_place`]
/// into `inverse_t` (`n × n`, zeros below the diagonal) and its transpose
/// `L⁻¹` into `inverse`. Column `i` of `L⁻ᵀ` is row `i` of `L⁻¹`, by forward
/// substitution on the identity, `X[i, c] = (δ_ic − Σ_{c ≤ p < i} L[i, p]
/// X[p, c]) / L[i, i]`: contiguous in `L⁻ᵀ`, so every `c` is one lane of
/// four-lane registers, summed over `p` increasing, each term a product then
/// a difference (the terms with `p < c`, where `X[p, c] = 0`, add nothing).
/// The `n` reciprocals of the diagonal go to `reciprocals` first, so that
/// the substitution multiplies instead of divides.
pub(crate) fn invert_lower(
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
            substitute_lanes::<4>(row, done, l, n, i, c0);
            c0 += 16;
        }
        if c0 + 8 <= i {
            substitute_lanes::<2>(row, done, l, n, i, c0);
            c0 += 8;
        }
        if c0 + 4 <= i {
            substitute_lanes::<1>(row, done, l, n, i, c0);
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
    super::transpose(inverse, inverse_t, n, n);
}

/// Lanes `c0 .. c0 + 4·Q` of row `i` of `L⁻¹` in [`invert_lower`] before
/// the division: `−Σ_{c0 ≤ p < i} L[i, p] X[p, c]` from the finished rows
/// (`done`, columns of `L⁻ᵀ`), in registers.
#[inline(always)]
fn substitute_lanes<const Q: usize>(
    row: &mut [f64],
    done: &[f64],
    l: &[f64],
    n: usize,
    i: usize,
    c0: usize,
) {
    let mut acc = [f64x4::ZERO; Q];
    for p in c0..i {
        let l4 = f64x4::splat(l[p * n + i]);
        let (quads, _) = done[p * n + c0..p * n + c0 + 4 * Q].as_chunks::<4>();
        for (acc_q, &x_q) in acc.iter_mut().zip(quads) {
            *acc_q -= l4 * f64x4::new(x_q);
        }
    }
    for (quad, acc_q) in row[c0..c0 + 4 * Q]
        .as_chunks_mut::<4>()
        .0
        .iter_mut()
        .zip(acc)
    {
        *quad = acc_q.to_array();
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
pub(crate) fn solve_lower_transposed_in_place(l: &[f64], n: usize, y: &mut [f64]) {
    for ycol in y.chunks_exact_mut(n) {
        for p in (0..n).rev() {
            let lcol = &l[p * n..(p + 1) * n];
            let s = dot(&lcol[p + 1..], &ycol[p + 1..]);
            ycol[p] = (ycol[p] - s) / lcol[p];
        }
    }
}
