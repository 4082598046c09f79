//! Solve task files and print the worst violations of each plan inside its
//! intervals, measured by RK4 of the model's ODE at 20 samples per interval
//! (`sbcd::planner::interval_check`), against the task's own limits.
//!
//! Run with `cargo run --release --example inside_intervals [TASK…]`
//! (default: every task in `data/tasks/`).

use std::path::PathBuf;

use sbcd::io::task::Task;
use sbcd::ocp::SbcdProblem;
use sbcd::planner::interval_check::check_inside_intervals;
use sbcd::solver::{NoObserver, Solver};

/// Samples per interval (the interval's end included).
const SAMPLES: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut tasks: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    if tasks.is_empty() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/tasks");
        tasks = std::fs::read_dir(dir)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()?;
        tasks.sort();
    }
    println!(
        "| task | status | iterations | J | friction [N] | CoP [mm] | torsion [mm] | box [mm] | extent [mm] | Σf_z/mg − 1 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for path in &tasks {
        let (task, robot) = Task::load(path)?;
        let problem = SbcdProblem::new(task.instantiate(&robot)?)?;
        let (states, inputs) = problem.reference_guess();
        let mut solver = Solver::new(&problem, problem.solver_settings())?;
        let report = solver.solve(&problem, &states, &inputs, &mut NoObserver)?;
        let v = check_inside_intervals(&problem, solver.states(), solver.inputs(), SAMPLES)?;
        let at = |w: &sbcd::planner::interval_check::Worst, scale: f64| {
            if w.value.is_finite() {
                format!(
                    "{:.4} (k {}, end {}, s {:.2})",
                    w.value * scale,
                    w.interval,
                    w.end,
                    w.time
                )
            } else {
                "–".to_string()
            }
        };
        println!(
            "| `{}` | {} | {} | {:.6} | {} | {} | {} | {} | {} | {:.4} |",
            task.name,
            report.status.name(),
            report.iterations,
            report.cost,
            at(&v.friction, 1.0),
            at(&v.cop, 1e3),
            at(&v.torsion, 1e3),
            at(&v.kinematic_box, 1e3),
            at(&v.extent, 1e3),
            v.force_balance.value,
        );
    }
    Ok(())
}
