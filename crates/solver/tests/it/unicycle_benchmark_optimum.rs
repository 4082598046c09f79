//! The unicycle benchmark from xs = x0, us = 0 reaches the known optimum
//! J = 250.1265198 (±1e-6) in at most 10 iterations with closed gaps.

use sbcd_solver::benchmarks::Unicycle;
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn unicycle_reaches_the_known_optimum_within_ten_iterations() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert!(r.iterations <= 10, "iterations {}", r.iterations);
    assert!((r.cost - 250.1265198).abs() < 1e-6, "cost {}", r.cost);
    assert!(r.max_gap < 1e-9);
}
