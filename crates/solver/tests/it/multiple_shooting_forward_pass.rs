//! Guards: the multiple-shooting forward pass reaches the same optima as the
//! nonlinear rollout (the unicycle from its infeasible start, LQR in one
//! Newton step) with closed gaps.

use sbcd_solver::benchmarks::{LqrProblem, Unicycle};
use sbcd_solver::{ForwardPass, NoObserver, Settings, Solver, Status};

fn multiple_shooting() -> Settings {
    Settings {
        forward_pass: ForwardPass::MultipleShooting,
        ..Settings::default()
    }
}

#[test]
fn unicycle_optimum_with_multiple_shooting() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, multiple_shooting()).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert!((r.cost - 250.1265198).abs() < 1e-6, "cost {}", r.cost);
    assert!(r.max_gap < 1e-9, "max gap {:e}", r.max_gap);
    assert!(r.iterations <= 20, "iterations {}", r.iterations);
}

#[test]
fn lqr_takes_one_newton_step_with_multiple_shooting() {
    let problem = LqrProblem::benchmark(25, 27, 24);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, multiple_shooting()).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert_eq!(r.iterations, 2, "one step and one confirming pass");
    assert!((r.cost + 349.0).abs() < 1e-6, "cost {}", r.cost);
}
