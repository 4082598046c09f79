//! Solves the unicycle benchmark (N = 200, from xs = x0, us = 0) and prints
//! the per-iteration table; the optimum is J = 250.1265198.
//!
//! `cargo run --release --example unicycle`

use sbcd::solver::benchmarks::Unicycle;
use sbcd::solver::{IterationInfo, ObserverAction, Rollout, Settings, Solver};

fn main() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).expect("valid problem");
    println!(
        "{:>4} {:>14} {:>12} {:>12} {:>8} {:>10} {:>10}",
        "iter", "cost", "expected", "actual", "step", "reg", "gap"
    );
    let mut table = |i: &IterationInfo, _: Rollout<'_>| {
        println!(
            "{:>4} {:>14.7} {:>12.3e} {:>12.3e} {:>8.4} {:>10.2e} {:>10.2e}",
            i.iteration,
            i.cost,
            i.expected_decrease,
            i.actual_decrease,
            i.step,
            i.regularization,
            i.max_gap
        );
        ObserverAction::Continue
    };
    let report = solver
        .solve(&problem, &xs, &us, &mut table)
        .expect("valid guess");
    let last = &solver.states()[problem.horizon];
    println!(
        "status {} after {} iterations, J = {:.7}, final state ({:.4}, {:.4}, {:.4}), {:.3} ms",
        report.status,
        report.iterations,
        report.cost,
        last[0],
        last[1],
        last[2],
        report.solve_time_s * 1e3
    );
}
