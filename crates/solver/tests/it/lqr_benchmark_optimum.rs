//! The benchmark LQR(25, 27) reaches the known optima J = −349 (N = 24) and
//! −1375 (N = 100) in one step plus a confirming iteration.

use sbcd_solver::benchmarks::LqrProblem;
use sbcd_solver::{NoObserver, Settings, Solver, Status};

fn solve(nx: usize, nu: usize, n: usize) -> (f64, usize, Status) {
    let problem = LqrProblem::benchmark(nx, nu, n);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    (r.cost, r.iterations, r.status)
}

#[test]
fn lqr_25_27_n24_reaches_minus_349() {
    let (cost, iterations, status) = solve(25, 27, 24);
    assert_eq!(status, Status::Converged);
    assert_eq!(iterations, 2);
    // −349 rounded; Crocoddyl 3.2.1 FDDP prints −348.9999999967861 to every digit.
    assert!((cost + 349.0).abs() < 1e-8, "cost {cost}");
    assert!((cost + 348.9999999967861).abs() < 1e-10, "cost {cost}");
}

#[test]
fn lqr_25_27_n100_reaches_minus_1375() {
    let (cost, _, status) = solve(25, 27, 100);
    assert_eq!(status, Status::Converged);
    assert!((cost + 1375.0).abs() < 1e-8, "cost {cost}");
}

#[test]
fn lqr_37_12_and_9_12_reach_their_optima() {
    let (cost, _, status) = solve(37, 12, 100);
    assert_eq!(status, Status::Converged);
    assert!((cost + 612.0).abs() < 1e-8, "cost {cost}");
    let (cost, _, status) = solve(9, 12, 100);
    assert_eq!(status, Status::Converged);
    assert!((cost + 609.0).abs() < 1e-8, "cost {cost}");
}
