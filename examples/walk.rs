//! Build the seed's walking task in code, solve it, and print the contact
//! forces of every interval (the seed's table 7).
//!
//! Run with `cargo run --release --example walk [STEPS]` (default 12 swings).

use nalgebra::Vector3;
use sbcd::io::task::{RobotFile, Task};
use sbcd::ocp::SbcdProblem;
use sbcd::solver::{NoObserver, Problem, Solver};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps = match std::env::args().nth(1) {
        Some(arg) => arg.parse().map_err(|e| format!("STEPS = {arg:?}: {e}"))?,
        None => 12,
    };
    // The seed's robot and walking parameters; edit any field of `task` here.
    let robot = RobotFile::seed_biped();
    let task = Task::seed_walk(steps);
    let problem = SbcdProblem::new(task.instantiate(&robot)?)?;

    // Start from the reference (gaps between knots are fine: multiple shooting).
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings())?;
    let report = solver.solve(&problem, &states, &inputs, &mut NoObserver)?;
    println!(
        "{}: {} iterations, {:.1} ms, J = {:.4}",
        report.status.name(),
        report.iterations,
        report.solve_time_s * 1e3,
        report.cost
    );

    let figures = problem.evaluate(solver.states(), solver.inputs());
    println!(
        "{:>3} {:>6} {:>27} {:>27} {:>9}",
        "k", "τ [s]", "right foot f [N]", "left foot f [N]", "Σf_z [N]"
    );
    for (k, ends) in figures.wrenches.iter().enumerate() {
        let total: Vector3<f64> = ends.iter().map(|w| w.force).sum();
        let f = |l: usize| ends[l].force;
        println!(
            "{k:>3} {:>6.3} ({:>7.2}, {:>7.2}, {:>7.2}) ({:>7.2}, {:>7.2}, {:>7.2}) {:>9.3}",
            solver.inputs()[k][0],
            f(0).x,
            f(0).y,
            f(0).z,
            f(1).x,
            f(1).y,
            f(1).z,
            total.z
        );
    }
    println!(
        "horizon {} intervals, max gap {:.1e}",
        problem.horizon(),
        figures.max_gap
    );
    Ok(())
}
