//! Guards: `riccati_flops` counts a backward pass by the square-root
//! Riccati formula of `sbcd_solver::benchmarks` (dense, and over the
//! non-zeros of the Jacobians), checked by hand on LQR(25, 27), whose
//! `F_x = I` and `F_u = [I 0]` have 25 non-zeros each.

use sbcd_solver::benchmarks::{LqrProblem, riccati_flops};

#[test]
fn lqr_flops_match_the_formula_by_hand() {
    let (n, m, horizon) = (25.0, 27.0, 4);
    let problem = LqrProblem::benchmark(25, 27, horizon);
    let (xs, us) = problem.initial_guess();
    let flops = riccati_flops(&problem, &xs, &us);
    let cholesky = (n + m) * (n + m) * (n + m) / 3.0;
    let dense = (n + m) * n * n + (n + m) * (n + m) * n + cholesky;
    // nnz(F) = 50 over 50 non-zero columns, no constraint rows.
    let structural = n * 50.0 + n * 50.0 * 50.0 + cholesky;
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b;
    assert!(close(flops.dense, horizon as f64 * dense), "{flops:?}");
    assert!(
        close(flops.structural, horizon as f64 * structural),
        "{flops:?}"
    );
}
