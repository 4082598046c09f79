//! Cholesky factorisation and lower-triangular inverses and solves.

#[cfg(test)]
use super::vector::dot;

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
pub(crate) fn solve_lower_transposed_in_place(l: &[f64], n: usize, y: &mut [f64]) {
    for ycol in y.chunks_exact_mut(n) {
        for p in (0..n).rev() {
            let lcol = &l[p * n..(p + 1) * n];
            let s = dot(&lcol[p + 1..], &ycol[p + 1..]);
            ycol[p] = (ycol[p] - s) / lcol[p];
        }
    }
}
