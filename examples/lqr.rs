//! Solves the benchmark LQR(25, 27) over 24 intervals and prints the
//! per-iteration table; the optimum is J = −349 (−348.9999999967861).
//!
//! `cargo run --release --example lqr`

use sbcd::solver::benchmarks::LqrProblem;
use sbcd::solver::{IterationInfo, ObserverAction, Rollout, Settings, Solver};

fn main() {
    let problem = LqrProblem::benchmark(25, 27, 24);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).expect("valid problem");
    println!(
        "{:>4} {:>16} {:>12} {:>12} {:>8} {:>10} {:>10}",
        "iter", "cost", "expected", "actual", "step", "reg", "gap"
    );
    let mut table = |i: &IterationInfo, _: Rollout<'_>| {
        println!(
            "{:>4} {:>16.9} {:>12.3e} {:>12.3e} {:>8.4} {:>10.2e} {:>10.2e}",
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
    println!(
        "status {} after {} iterations, J = {:.10}, {:.3} ms",
        report.status,
        report.iterations,
        report.cost,
        report.solve_time_s * 1e3
    );
}
