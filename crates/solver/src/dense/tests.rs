//! Each kernel against nalgebra's products and factorisations.

use super::isa::with_path;
use super::*;
use nalgebra::DMatrix;

/// Runs `test` with the kernels on each path this CPU has (portable, AVX2,
/// AVX-512): every test of this module holds on every path.
fn on_every_path(test: impl Fn(KernelPath)) {
    for path in KernelPath::available() {
        with_path(path, || test(path));
    }
}

/// `acc + a·b` in the arithmetic of `path`'s kernels: fused where it has
/// FMA, a product then a sum on the portable path.
fn mul_add(path: KernelPath, a: f64, b: f64, acc: f64) -> f64 {
    match path {
        KernelPath::Portable => acc + a * b,
        KernelPath::Avx2 | KernelPath::Avx512 => a.mul_add(b, acc),
    }
}

fn test_matrix(r: usize, c: usize, seed: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |i, j| ((i * 7 + j * 13) as f64 * 0.37 + seed).sin())
}

#[test]
fn sparse_right_products_equal_the_dense_products() {
    on_every_path(|_| {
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
        let start = Start::From(c0.as_slice());
        gemm_sparse_right(
            c.as_mut_slice(),
            m,
            m,
            start,
            a.as_slice(),
            &sparse,
            Part::Full,
        );
        let expected = &c0 + &a * &f;
        assert!((&c - &expected).amax() <= 1e-13 * expected.amax());
        // Bitwise the axpys in entry order (product, then sum), at any height.
        for m in [1, 3, 4, 27, 33, 70] {
            let a = test_matrix(m, k, 0.3);
            let c0 = test_matrix(m, n, 1.1);
            let mut c = c0.clone();
            let start = Start::From(c0.as_slice());
            gemm_sparse_right(
                c.as_mut_slice(),
                m,
                m,
                start,
                a.as_slice(),
                &sparse,
                Part::Full,
            );
            let mut axpys = c0.clone();
            for j in 0..n {
                for i in 0..k {
                    if f[(i, j)] != 0.0 {
                        for p in 0..m {
                            axpys[(p, j)] += f[(i, j)] * a[(p, i)];
                        }
                    }
                }
            }
            assert_eq!(c, axpys, "m = {m}");
            // From zero: the same axpys on a zero C (the old C, NaN here, unread).
            let mut from_zero = DMatrix::from_element(m, n, f64::NAN);
            let a_slice = a.as_slice();
            gemm_sparse_right(
                from_zero.as_mut_slice(),
                m,
                m,
                Start::Zero,
                a_slice,
                &sparse,
                Part::Full,
            );
            let mut c_zero = DMatrix::zeros(m, n);
            let start = Start::From(c_zero.as_slice());
            let mut expected_zero = c_zero.clone();
            gemm_sparse_right(
                expected_zero.as_mut_slice(),
                m,
                m,
                start,
                a_slice,
                &sparse,
                Part::Full,
            );
            c_zero.copy_from(&expected_zero);
            assert_eq!(from_zero, c_zero, "m = {m}");
        }
        // Lower: the same bits on and below the diagonal, the rest untouched.
        let a = test_matrix(n, k, 0.9);
        let c0 = test_matrix(n, n, 0.2);
        let (mut full, mut lower) = (c0.clone(), c0.clone());
        let start = Start::From(c0.as_slice());
        gemm_sparse_right(
            full.as_mut_slice(),
            n,
            n,
            start,
            a.as_slice(),
            &sparse,
            Part::Full,
        );
        gemm_sparse_right(
            lower.as_mut_slice(),
            n,
            n,
            start,
            a.as_slice(),
            &sparse,
            Part::Lower,
        );
        for j in 0..n {
            for i in 0..n {
                let want = if i >= j { full[(i, j)] } else { c0[(i, j)] };
                assert_eq!(lower[(i, j)].to_bits(), want.to_bits(), "({i}, {j})");
            }
        }
        // Into a block of a taller panel (leading dimension past n): the
        // same bits in its rows, the rows below untouched.
        let ldc = n + 3;
        let mut panel = vec![f64::NAN; ldc * n];
        gemm_sparse_right(
            &mut panel,
            ldc,
            n,
            start,
            a.as_slice(),
            &sparse,
            Part::Lower,
        );
        for j in 0..n {
            for i in j..n {
                assert_eq!(panel[i + j * ldc].to_bits(), lower[(i, j)].to_bits());
            }
            assert!(panel[j * ldc + n..(j + 1) * ldc].iter().all(|v| v.is_nan()));
        }
    });
}

#[test]
fn sparse_right_products_give_the_scalar_axpys_bits_on_every_path() {
    // Whatever the register width a path sums in (four or eight lanes),
    // every entry of C = start + A F is its start plus F's entries' products
    // in entry order, a product then a sum: the scalar reference's bits, on
    // random patterns at every height 1–60, full and lower, into a taller
    // panel or not, from zero or from a start.
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    let mut rng = StdRng::seed_from_u64(32);
    for m in 1..=60 {
        let (k, n) = (rng.random_range(1..=60), rng.random_range(1..=60));
        let density = rng.random_range(0.02..0.5);
        let f = DMatrix::from_fn(k, n, |_, _| {
            if rng.random_bool(density) {
                rng.random_range(-2.0..2.0)
            } else {
                0.0
            }
        });
        let a = DMatrix::from_fn(m, k, |_, _| rng.random_range(-1.0..1.0));
        let c0 = DMatrix::from_fn(m, m.max(n), |_, _| rng.random_range(-1.0..1.0));
        let mut sparse = SparseColumns::with_capacity(k, n);
        sparse.compress(f.as_slice());
        // Lower needs a square C: F's first m columns then (n ≥ m) or F padded.
        let square = DMatrix::from_fn(k, m, |i, j| if j < n { f[(i, j)] } else { 0.0 });
        let mut sparse_square = SparseColumns::with_capacity(k, m);
        sparse_square.compress(square.as_slice());
        for (part, fm, sf, cols) in [
            (Part::Full, &f, &sparse, n),
            (Part::Lower, &square, &sparse_square, m),
        ] {
            let c0 = c0.columns(0, cols).into_owned();
            for from in [false, true] {
                let ldc = m + 2;
                let reference = |c: &mut Vec<f64>| {
                    for j in 0..cols {
                        let first = if part == Part::Lower { j } else { 0 };
                        for r in first..m {
                            let mut acc = if from { c0[(r, j)] } else { 0.0 };
                            for i in 0..k {
                                if fm[(i, j)] != 0.0 {
                                    acc += fm[(i, j)] * a[(r, i)];
                                }
                            }
                            c[j * ldc + r] = acc;
                        }
                    }
                };
                let mut expected = vec![f64::NAN; ldc * cols];
                reference(&mut expected);
                on_every_path(|path| {
                    let mut c = vec![f64::NAN; ldc * cols];
                    let start = if from {
                        Start::From(c0.as_slice())
                    } else {
                        Start::Zero
                    };
                    gemm_sparse_right(&mut c, ldc, m, start, a.as_slice(), sf, part);
                    for (idx, (x, y)) in c.iter().zip(&expected).enumerate() {
                        assert_eq!(
                            x.to_bits(),
                            y.to_bits(),
                            "{path:?} m {m} k {k} n {cols} {part:?} from {from}: entry {idx}"
                        );
                    }
                });
            }
        }
    }
}

#[test]
fn sparse_matrix_vector_products_equal_the_dense_ones_bitwise() {
    on_every_path(|_| {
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
    });
}

#[test]
fn gemm_tn_matches_nalgebra_for_odd_and_even_sizes() {
    on_every_path(|_| {
        for &(m, n, k) in &[(1, 1, 1), (3, 2, 5), (25, 27, 25), (27, 25, 26), (4, 7, 9)] {
            let a = test_matrix(k, m, 0.1);
            let b = test_matrix(k, n, 0.7);
            let c0 = test_matrix(m, n, 1.3);
            let mut c = c0.clone();
            gemm_tn(
                c.as_mut_slice(),
                m,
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
    });
}

#[test]
fn gemm_tn_lower_writes_only_the_lower_triangle() {
    on_every_path(|_| {
        let n = 7;
        let a = test_matrix(5, n, 0.2);
        let mut c = DMatrix::from_element(n, n, f64::NAN);
        gemm_tn(
            c.as_mut_slice(),
            n,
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
    });
}

#[test]
fn cholesky_and_solves_invert_a_positive_definite_matrix() {
    on_every_path(|_| {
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
    });
}

#[test]
fn gemm_nn_matches_nalgebra_for_odd_and_even_sizes() {
    on_every_path(|path| {
        // Sizes cover every row remainder of each block height (0…15, the
        // taller and the overlapping last blocks), every column remainder, the
        // solver's 25/27/37 and a k shorter than a block.
        let sizes = [
            (8, 5, 7),
            (10, 6, 9),
            (11, 7, 8),
            (37, 53, 37),
            (53, 37, 53),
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
        // The leftover rows run as a block overlapping the last, which must not
        // store the overlapped rows again (with beta ≠ 0 they would be added
        // twice).
        for &(m, n, k) in &sizes {
            {
                for beta in [0.5, 0.0] {
                    let a = test_matrix(m, k, 0.1);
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
                        beta,
                        Part::Full,
                    );
                    let expected = &c0 * beta - &a * &b * 2.0;
                    assert!(
                        (&c - &expected).amax() < 1e-12,
                        "m {m} n {n} k {k} beta {beta}"
                    );
                    if beta == 0.0 {
                        // Every block path: each entry by fused multiply-adds from
                        // zero, p increasing.
                        for j in 0..n {
                            for i in 0..m {
                                let sum =
                                    (0..k).fold(0.0, |s, p| mul_add(path, a[(i, p)], b[(p, j)], s));
                                assert_eq!(
                                    c[(i, j)].to_bits(),
                                    (-2.0 * sum).to_bits(),
                                    "m {m} ({i}, {j})"
                                );
                            }
                        }
                    }
                }
            }
        }
    });
}

#[test]
fn gemm_nn_lower_writes_only_the_lower_triangle_and_ignores_old_c() {
    on_every_path(|_| {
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
    });
}

#[test]
fn gemm_nn_respects_leading_dimensions() {
    on_every_path(|_| {
        // Sub-blocks of larger buffers: A rows 2.. of a 9-row buffer, B rows
        // 1.. of an 8-row buffer, C rows 3.. of an 11-row buffer.
        let (m, n, k) = (6, 5, 7);
        let a_big = test_matrix(9, k, 0.3);
        let b_big = test_matrix(8, n, 0.6);
        let mut c_big = test_matrix(11, n, 0.9);
        let c0 = c_big.clone();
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
    });
}

#[test]
fn gemm_nn_is_bitwise_reproducible() {
    on_every_path(|path| {
        let (m, n, k) = (25, 27, 25);
        let a = test_matrix(m, k, 0.4);
        let b = test_matrix(k, n, 0.8);
        let run = || {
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
                    v = mul_add(path, a[(i, p)], b[(p, j)], v);
                }
                assert_eq!(first[(i, j)].to_bits(), v.to_bits());
            }
        }
    });
}

#[test]
fn transpose_and_mirror_match_nalgebra() {
    on_every_path(|_| {
        for &(r, c) in &[(1, 1), (3, 5), (25, 27)] {
            let a = test_matrix(r, c, 0.2);
            let mut at = DMatrix::zeros(c, r);
            transpose(at.as_mut_slice(), a.as_slice(), r, c);
            assert_eq!(at, a.transpose());
        }
        // A block of a taller matrix into a block of a wider one.
        let a = test_matrix(9, 6, 0.4);
        let mut at = DMatrix::from_element(7, 11, f64::NAN);
        transpose_strided(&mut at.as_mut_slice()[1..], 7, &a.as_slice()[1..], 9, 5, 6);
        for i in 0..5 {
            for j in 0..6 {
                assert_eq!(at[(1 + j, i)].to_bits(), a[(1 + i, j)].to_bits());
            }
        }
        // Whole 4 × 4 blocks below the diagonal, and rows past the last one.
        for n in [7, 12, 25] {
            let lower = test_matrix(n, n, 0.1);
            let mut s = lower.clone();
            mirror_lower(s.as_mut_slice(), n);
            assert_eq!(s, s.transpose());
            assert_eq!(s.lower_triangle(), lower.lower_triangle());
        }
    });
}

/// The panel `[A; B]` (`n + r` rows, `n` columns) of an SPD `A` (`n × n`)
/// and a block `B` (`r × n`) with some zeros, the upper triangle of its
/// first rows NaN (never read).
fn spd_panel(n: usize, r: usize, seed: f64) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let mut m = test_matrix(n, n, seed);
    for (idx, v) in m.iter_mut().enumerate() {
        if idx % 3 == 0 {
            *v = 0.0;
        }
    }
    let a = &m * m.transpose() + DMatrix::identity(n, n);
    let b = test_matrix(r, n, seed + 1.3);
    let panel = DMatrix::from_fn(n + r, n, |i, j| match i {
        i if i < j => f64::NAN,
        i if i < n => a[(i, j)],
        i => b[(i - n, j)],
    });
    (a, b, panel)
}

#[test]
fn the_panel_factorisation_matches_nalgebra_at_every_size() {
    // [A; B] → [L; B L⁻ᵀ] with A = L Lᵀ, and −[B L⁻ᵀ] L⁻¹ by the
    // substitution, against nalgebra's Cholesky and triangular solves, at
    // every size up to 60 (the walk's 27 inputs and 25 + 1 rows among them)
    // and on every path.
    on_every_path(|path| {
        for n in 1..=60 {
            for r in [0, 1, 3, 4, 7, 16, 26, 33] {
                let (a, b, mut panel) = spd_panel(n, r, 0.1 * n as f64);
                let m = n + r;
                assert!(cholesky_panel(panel.as_mut_slice(), m, n));
                let l = a.clone().cholesky().expect("SPD").l();
                let y_t = l
                    .solve_lower_triangular(&b.transpose())
                    .expect("invertible")
                    .transpose();
                let scale = l.amax().max(y_t.amax());
                for j in 0..n {
                    for i in j..n {
                        let e = (panel[(i, j)] - l[(i, j)]).abs();
                        assert!(e <= 1e-12 * scale, "{path:?} L ({i}, {j}), n = {n}: {e}");
                    }
                    for i in 0..r {
                        let e = (panel[(n + i, j)] - y_t[(i, j)]).abs();
                        assert!(e <= 1e-12 * scale, "{path:?} Yᵀ ({i}, {j}), n {n}, r {r}");
                    }
                }
                negated_right_solve(panel.as_mut_slice(), m, n);
                // −Yᵀ L⁻¹ = −(L⁻ᵀ Y)ᵀ.
                let gains = -l
                    .transpose()
                    .solve_upper_triangular(&y_t.transpose())
                    .expect("invertible")
                    .transpose();
                let scale = gains.amax().max(1.0);
                for j in 0..n {
                    for i in 0..r {
                        let e = (panel[(n + i, j)] - gains[(i, j)]).abs();
                        assert!(
                            e <= 1e-11 * scale,
                            "{path:?} K ({i}, {j}), n {n}, r {r}: {e}"
                        );
                    }
                }
            }
        }
    });
}

/// The documented recursion, entry by entry: the first `n` columns of the
/// panel `a` (all its rows) factorised left-looking, each term a product then
/// a difference with `p` increasing, the zero entries of `L` skipped.
fn plain_left_looking_cholesky(a: &mut DMatrix<f64>, n: usize) {
    let m = a.nrows();
    for j in 0..n {
        for i in j..m {
            let mut v = a[(i, j)];
            for p in 0..j {
                if a[(j, p)] != 0.0 {
                    v -= a[(j, p)] * a[(i, p)];
                }
            }
            a[(i, j)] = v;
        }
        let s = a[(j, j)].sqrt();
        a[(j, j)] = s;
        let inv = 1.0 / s;
        for i in j + 1..m {
            a[(i, j)] *= inv;
        }
    }
}

#[test]
fn cholesky_and_gains_sum_each_entry_in_the_documented_order() {
    on_every_path(|_| {
        // The blocked kernels must give the bits of the plain recursions their
        // docs state (each term a product then a difference, p increasing in
        // the factorisation and decreasing in the substitution, the zero
        // entries of L skipped), at sizes with and without leftover rows, and
        // with zero entries in the factor.
        for n in [1, 3, 4, 5, 8, 17, 25, 27, 33] {
            let mut m = test_matrix(n, n, 0.6);
            for (idx, v) in m.iter_mut().enumerate() {
                if idx % 3 == 0 {
                    *v = 0.0;
                }
            }
            let a = &m * m.transpose() + DMatrix::identity(n, n);
            let mut l = a.clone();
            assert!(cholesky_in_place(l.as_mut_slice(), n));
            let mut want = a.clone();
            plain_left_looking_cholesky(&mut want, n);
            for j in 0..n {
                for i in j..n {
                    assert_eq!(
                        l[(i, j)].to_bits(),
                        want[(i, j)].to_bits(),
                        "L ({i}, {j}), n = {n}"
                    );
                }
            }
            // The panel's rows below: the same recursion, and its L rows are
            // cholesky_in_place's bits; then the substitution's order.
            for r in [1, 5, 26] {
                let (_, _, a_panel) = spd_panel(n, r, 0.6);
                let m = n + r;
                let mut panel = a_panel.clone();
                let mut square = a_panel.rows(0, n).into_owned();
                assert!(cholesky_panel(panel.as_mut_slice(), m, n));
                assert!(cholesky_in_place(square.as_mut_slice(), n));
                let mut want = a_panel.clone();
                plain_left_looking_cholesky(&mut want, n);
                for j in 0..n {
                    for i in j..m {
                        let got = panel[(i, j)].to_bits();
                        assert_eq!(got, want[(i, j)].to_bits(), "panel ({i}, {j}), n = {n}");
                        if i < n {
                            assert_eq!(got, square[(i, j)].to_bits(), "L ({i}, {j}), n = {n}");
                        }
                    }
                }
                negated_right_solve(panel.as_mut_slice(), m, n);
                for j in (0..n).rev() {
                    let inv = 1.0 / want[(j, j)];
                    for i in n..m {
                        let mut v = -want[(i, j)];
                        for p in (j + 1..n).rev() {
                            if want[(p, j)] != 0.0 {
                                v -= want[(p, j)] * want[(i, p)];
                            }
                        }
                        want[(i, j)] = v * inv;
                    }
                }
                for j in 0..n {
                    for i in n..m {
                        let (got, want) = (panel[(i, j)].to_bits(), want[(i, j)].to_bits());
                        assert_eq!(got, want, "gains ({i}, {j}), n = {n}, r = {r}");
                    }
                }
            }
        }
    });
}

#[test]
fn gemv_acc_sums_columns_in_order() {
    on_every_path(|_| {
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
    });
}

#[test]
fn products_on_a_transposed_operand_give_the_bits_of_the_untransposed_ones() {
    // The backward pass reads Yᵀ in the panel instead of a copy of Y: both
    // kernels must give exactly what they gave on the copy, at the walk's
    // sizes and at sizes with leftover rows, columns and quads (and tiny).
    on_every_path(|_| {
        for &(m, n, k) in &[(25, 25, 27), (25, 27, 25), (6, 5, 7), (3, 2, 4), (17, 9, 1)] {
            // Bᵀ (n × k) as a block of a taller panel, rows 2.. of n + 5.
            let ld = n + 5;
            let bt_big = test_matrix(ld, k, 0.6);
            let b = bt_big.rows(2, n).transpose();
            let a = test_matrix(m, k, 0.3);
            let c0 = test_matrix(m, n, 0.9);
            for part in [Part::Full, Part::Lower] {
                if part == Part::Lower && m != n {
                    continue;
                }
                let (mut on_b, mut on_bt) = (c0.clone(), c0.clone());
                let (a_s, b_s) = (a.as_slice(), b.as_slice());
                gemm_nn(
                    on_b.as_mut_slice(),
                    m,
                    m,
                    n,
                    k,
                    -1.0,
                    a_s,
                    m,
                    b_s,
                    k,
                    1.0,
                    part,
                );
                let bt = &bt_big.as_slice()[2..];
                gemm_nt(
                    on_bt.as_mut_slice(),
                    m,
                    m,
                    n,
                    k,
                    -1.0,
                    a_s,
                    m,
                    bt,
                    ld,
                    1.0,
                    part,
                );
                assert_eq!(on_b, on_bt, "{m} × {n} × {k}");
            }
            // gemv_tn on Aᵀ (k × m) against gemv_as_dots on A, a panel block.
            let (lda, x, y0) = (m + 4, test_matrix(k, 1, 0.2), test_matrix(m, 1, 1.3));
            let a_big = test_matrix(lda, k, 0.8);
            let a_t = a_big.rows(1, m).transpose();
            let (mut y_tn, mut y_dots) = (y0.clone(), y0.clone());
            gemv_tn(y_tn.as_mut_slice(), -1.0, a_t.as_slice(), x.as_slice(), 1.0);
            let a_block = &a_big.as_slice()[1..];
            gemv_as_dots(y_dots.as_mut_slice(), -1.0, a_block, lda, x.as_slice(), 1.0);
            assert_eq!(y_tn, y_dots, "{m} × {k}");
        }
    });
}

#[test]
fn gemv_tn_matches_nalgebra_and_sums_every_row_alike() {
    on_every_path(|_| {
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
                let alone = dot(&a.as_slice()[i * k..(i + 1) * k], x.as_slice());
                assert_eq!(y[i].to_bits(), (0.5 * y0[i] + -1.5 * alone).to_bits());
            }
            // beta = 0 ignores a NaN in y.
            let mut y = DMatrix::from_element(m, 1, f64::NAN);
            gemv_tn(y.as_mut_slice(), 1.0, a.as_slice(), x.as_slice(), 0.0);
            assert!((y - a.transpose() * &x).amax() < 1e-12);
        }
    });
}

#[test]
fn all_finite_finds_any_infinity_or_nan() {
    on_every_path(|_| {
        assert!(all_finite(&[]));
        // Short, past whole blocks of 32 and eighths, and with a tail.
        for n in [11, 32, 77] {
            let mut v = vec![1.0; n];
            assert!(all_finite(&v));
            for i in [0, 3, 7, 10, 31, 40, 69, 76].into_iter().filter(|&i| i < n) {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    v[i] = bad;
                    assert!(!all_finite(&v), "length {n}, index {i}");
                    v[i] = -2.5;
                }
            }
        }
    });
}

#[test]
fn cholesky_rejects_an_indefinite_matrix() {
    on_every_path(|_| {
        let mut a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!cholesky_in_place(a.as_mut_slice(), 2));
    });
}

#[test]
fn syrk_on_panels_matches_nalgebra_on_and_below_the_diagonal() {
    on_every_path(|path| {
        // A diag(σ) Aᵀ for a long inner dimension (a knot's rows), from A and
        // A diag(σ) stored in panels; every entry on and below the diagonal
        // must match, and summing p in order gives the same bits at any k.
        for (m, k) in [(8, 1), (16, 7), (40, 250), (56, 33)] {
            let a = test_matrix(m, k, 0.4);
            let sigma: Vec<f64> = (0..k).map(|p| 0.5 + (p as f64 * 0.3).cos().abs()).collect();
            let scaled = DMatrix::from_fn(m, k, |i, p| a[(i, p)] * sigma[p]);
            let pack = |x: &DMatrix<f64>| {
                let mut out = vec![0.0; m * k];
                for i in 0..m {
                    for p in 0..k {
                        out[panel_index(i, p, k)] = x[(i, p)];
                    }
                }
                out
            };
            let mut c = vec![f64::NAN; m * m];
            syrk_lower_panels(&mut c, m, k, &pack(&a), &pack(&scaled));
            let expected = &a * scaled.transpose();
            for j in 0..m {
                for i in j..m {
                    let e = expected[(i, j)];
                    assert!(
                        (c[i + j * m] - e).abs() <= 1e-13 * (1.0 + e.abs()),
                        "({i}, {j})"
                    );
                    let in_order =
                        (0..k).fold(0.0, |s, p| mul_add(path, a[(i, p)], scaled[(j, p)], s));
                    assert_eq!(c[i + j * m].to_bits(), in_order.to_bits(), "({i}, {j})");
                }
            }
        }
    });
}

#[test]
fn the_avx2_and_avx512_paths_give_the_same_bits() {
    // The two AVX paths differ only in register blocking, never in how an
    // entry is summed, so a solve does not depend on which of them a CPU
    // has (checked where the CPU has both).
    let available = KernelPath::available();
    if !(available.contains(&KernelPath::Avx2) && available.contains(&KernelPath::Avx512)) {
        return;
    }
    let kernels = |path: KernelPath| {
        with_path(path, || {
            let mut out = Vec::new();
            for &(m, n, k) in &[
                (25, 27, 25),
                (27, 25, 27),
                (37, 53, 37),
                (17, 9, 12),
                (5, 6, 3),
            ] {
                {
                    let a = test_matrix(m, k, 0.1);
                    let b = test_matrix(k, n, 0.7);
                    let mut c = test_matrix(m, n, 1.3);
                    let (lda, ldb) = (m, k);
                    let (a, b) = (a.as_slice(), b.as_slice());
                    let c_slice = c.as_mut_slice();
                    gemm_nn(c_slice, m, m, n, k, -2.0, a, lda, b, ldb, 0.5, Part::Full);
                    out.extend_from_slice(c.as_slice());
                }
                let a = test_matrix(k, m, 0.2);
                let b = test_matrix(k, n, 0.5);
                let mut c = DMatrix::zeros(m, n);
                gemm_tn(
                    c.as_mut_slice(),
                    m,
                    m,
                    n,
                    k,
                    1.0,
                    a.as_slice(),
                    b.as_slice(),
                    0.0,
                    Part::Full,
                );
                out.extend_from_slice(c.as_slice());
                let x = test_matrix(k, 1, 0.9);
                let mut y = test_matrix(m, 1, 1.7);
                gemv_tn(y.as_mut_slice(), -1.5, a.as_slice(), x.as_slice(), 0.5);
                out.extend_from_slice(y.as_slice());
            }
            let n = 27;
            let m = test_matrix(n, n, 0.6);
            let mut l = &m * m.transpose() + DMatrix::identity(n, n);
            assert!(cholesky_in_place(l.as_mut_slice(), n));
            out.extend_from_slice(l.as_slice());
            let (_, _, mut panel) = spd_panel(n, 26, 0.6);
            assert!(cholesky_panel(panel.as_mut_slice(), n + 26, n));
            negated_right_solve(panel.as_mut_slice(), n + 26, n);
            out.extend(panel.iter().filter(|v| !v.is_nan()));
            out
        })
    };
    let (avx2, avx512) = (kernels(KernelPath::Avx2), kernels(KernelPath::Avx512));
    assert_eq!(avx2.len(), avx512.len());
    for (idx, (x, y)) in avx2.iter().zip(&avx512).enumerate() {
        assert_eq!(x.to_bits(), y.to_bits(), "entry {idx}");
    }
}

#[test]
fn the_detected_path_is_the_widest_the_cpu_has() {
    // The kernels run on the widest path the CPU can run, and the portable
    // one is always there.
    let available = KernelPath::available();
    assert_eq!(available[0], KernelPath::Portable);
    assert_eq!(Some(&KernelPath::detected()), available.last());
}

#[test]
fn a_path_is_selected_only_if_the_cpu_has_it_and_before_the_kernels_run() {
    // The path is fixed for the process once the kernels run: selecting it
    // again is fine, another one is refused, and so is one the CPU lacks.
    let chosen = KernelPath::detected();
    assert_eq!(KernelPath::select(chosen), Ok(()));
    let available = KernelPath::available();
    for path in [KernelPath::Portable, KernelPath::Avx2, KernelPath::Avx512] {
        let expected = if !available.contains(&path) {
            Err(KernelPathError::Unavailable(path))
        } else if path != chosen {
            Err(KernelPathError::AlreadyChosen(chosen))
        } else {
            Ok(())
        };
        assert_eq!(KernelPath::select(path), expected, "{path:?}");
    }
}
