//! Small dense kernels on column-major slices that never allocate.
//!
//! nalgebra's `gemm` hands dynamic matrices larger than 5 × 5 to
//! `matrixmultiply`, which allocates a packing buffer on every call, and its
//! `gemm_tr` runs one unblocked dot product per entry. The backward pass
//! needs allocation-free products of 10…60-sized matrices, so these kernels
//! are written here: dot products with four independent accumulators (which
//! the compiler turns into SIMD without reassociating anything, so results
//! are deterministic) blocked 2 × 2 so that each loaded column feeds two
//! products. Every kernel computes in a fixed order: results are bitwise
//! reproducible.

/// Dot product of two equally long slices, four lanes at a time.
#[inline(always)]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    debug_assert_eq!(x.len(), y.len());
    let (xc, xt) = x.as_chunks::<4>();
    let (yc, yt) = y.as_chunks::<4>();
    let mut acc = [0.0f64; 4];
    for (a, b) in xc.iter().zip(yc) {
        for l in 0..4 {
            acc[l] += a[l] * b[l];
        }
    }
    let mut tail = 0.0;
    for (a, b) in xt.iter().zip(yt) {
        tail += a * b;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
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

/// `C = alpha·Lᵀ B` for a lower-triangular `L` (`k × k`) and `B` (`k × n`):
/// like [`gemm_tn`] with `beta = 0`, skipping the zeros above the diagonal.
pub(crate) fn gemm_tn_lower_triangular(
    c: &mut [f64],
    n: usize,
    k: usize,
    alpha: f64,
    l: &[f64],
    b: &[f64],
) {
    debug_assert_eq!(l.len(), k * k);
    debug_assert_eq!(b.len(), k * n);
    debug_assert_eq!(c.len(), k * n);
    for j in 0..n {
        let bj = &b[j * k..(j + 1) * k];
        let mut i = 0;
        // Rows i and i+1 share the range i.. (L[i, i+1] is zero, adding nothing).
        while i + 1 < k {
            let l0 = &l[i * k + i..(i + 1) * k];
            let l1 = &l[(i + 1) * k + i..(i + 2) * k];
            let d = dot2x2(l0, l1, &bj[i..], &bj[i..]);
            c[i + j * k] = alpha * d[0];
            c[i + 1 + j * k] = alpha * d[1];
            i += 2;
        }
        if i < k {
            c[i + j * k] = alpha * l[i * k + i] * bj[i];
        }
    }
}

/// `y = beta·y + alpha·Aᵀ x` for column-major `A` (`k × m`).
#[inline]
pub(crate) fn gemv_tn(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64], beta: f64) {
    let k = x.len();
    for (i, yi) in y.iter_mut().enumerate() {
        let v = dot(&a[i * k..(i + 1) * k], x);
        *yi = if beta == 0.0 {
            alpha * v
        } else {
            beta * *yi + alpha * v
        };
    }
}

/// `y += alpha·A x` for column-major `A` (`m × k`), `y` of length `m`.
#[inline]
pub(crate) fn gemv_acc(y: &mut [f64], alpha: f64, a: &[f64], x: &[f64]) {
    let m = y.len();
    for (p, &xp) in x.iter().enumerate() {
        let s = alpha * xp;
        for (yi, ai) in y.iter_mut().zip(&a[p * m..(p + 1) * m]) {
            *yi += ai * s;
        }
    }
}

/// Copies the lower triangle of the square `n × n` matrix onto its upper triangle.
pub(crate) fn mirror_lower(c: &mut [f64], n: usize) {
    for j in 0..n {
        for i in j + 1..n {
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
    for j in 0..n {
        // Left-looking: column j minus the contributions of the finished columns.
        let (done, rest) = a.split_at_mut(j * n);
        let col_j = &mut rest[..n];
        for p in 0..j {
            let col_p = &done[p * n..(p + 1) * n];
            let ljp = col_p[j];
            if ljp != 0.0 {
                for (cj, cp) in col_j[j..].iter_mut().zip(&col_p[j..]) {
                    *cj -= ljp * cp;
                }
            }
        }
        let d = col_j[j];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let s = d.sqrt();
        col_j[j] = s;
        let inv = 1.0 / s;
        for v in &mut col_j[j + 1..] {
            *v *= inv;
        }
    }
    true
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

    #[test]
    fn triangular_product_matches_the_dense_one() {
        for &(k, n) in &[(1, 1), (5, 3), (27, 25), (26, 4)] {
            let l = DMatrix::from_fn(k, k, |i, j| {
                if i >= j {
                    ((i * 3 + j) as f64).cos()
                } else {
                    0.0
                }
            });
            let b = test_matrix(k, n, 0.4);
            let mut c = DMatrix::from_element(k, n, f64::NAN);
            gemm_tn_lower_triangular(c.as_mut_slice(), n, k, -1.0, l.as_slice(), b.as_slice());
            assert!((c + l.transpose() * &b).amax() < 1e-12);
        }
    }

    #[test]
    fn cholesky_rejects_an_indefinite_matrix() {
        let mut a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!cholesky_in_place(a.as_mut_slice(), 2));
    }
}
