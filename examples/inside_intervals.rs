//! Solve task files and print the worst violations of each plan inside its
//! intervals, measured by RK4 of the model's ODE at 20 samples per interval
//! (`sbcd::planner::interval_check`), against the task's own limits.
//!
//! Run with `cargo run --release --example inside_intervals [--interior-rows
//! [--one-solve]] [--threshold-scale S] [--threshold-exponent P]
//! [--swing-height H] [--samples M] [TASK…]` (default: every task in
//! `data/tasks/`; `--swing-height` replaces the tasks' `model.swing_height`,
//! `--samples` the check's 20 samples per interval). With `--interior-rows`,
//! each task is solved as usual, then solved again from that plan with the
//! rows inside the intervals on (`SbcdProblem::set_interior_rows`); the
//! iterations are then those of both solves, the time per iteration (one
//! thread) that of the last. With `--one-solve` too, the rows are on from
//! the start: one solve from the reference guess. The solve with the rows
//! uses the problem's settings, with the task's barrier threshold times `S`
//! (default 1) shrinking with the weight to the power `P` (default 1,
//! `BarrierSettings::threshold_exponent`).

use std::path::PathBuf;

use sbcd::io::task::Task;
use sbcd::ocp::SbcdProblem;
use sbcd::planner::interval_check::{Worst, check_inside_intervals};
use sbcd::solver::{NoObserver, Solver};

/// Samples per interval (the interval's end included) unless `--samples` says.
const SAMPLES: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut interior = false;
    let mut one_solve = false;
    let mut threshold_scale = None;
    let mut threshold_exponent = None;
    let mut swing_height = None;
    let mut samples = SAMPLES;
    let mut tasks: Vec<PathBuf> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--interior-rows" => interior = true,
            "--one-solve" => one_solve = true,
            "--threshold-scale" => {
                let value = args.next().ok_or("--threshold-scale needs a value")?;
                threshold_scale = Some(
                    value
                        .parse::<f64>()
                        .map_err(|e| format!("--threshold-scale = {value:?}: {e}"))?,
                );
            }
            "--threshold-exponent" => {
                let value = args.next().ok_or("--threshold-exponent needs a value")?;
                threshold_exponent = Some(
                    value
                        .parse::<f64>()
                        .map_err(|e| format!("--threshold-exponent = {value:?}: {e}"))?,
                );
            }
            "--samples" => {
                let value = args.next().ok_or("--samples needs a value")?;
                samples = value
                    .parse()
                    .map_err(|e| format!("--samples = {value:?}: {e}"))?;
            }
            "--swing-height" => {
                let value = args.next().ok_or("--swing-height needs a value")?;
                swing_height = Some(
                    value
                        .parse::<f64>()
                        .map_err(|e| format!("--swing-height = {value:?}: {e}"))?,
                );
            }
            _ => tasks.push(PathBuf::from(arg)),
        }
    }
    if tasks.is_empty() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/tasks");
        tasks = std::fs::read_dir(dir)?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()?;
        tasks.sort();
    }
    println!(
        "| task | status | iterations | ms/iteration | J | friction [N] | CoP [mm] | torsion [mm] | box [mm] | extent [mm] | clearance [mm] | Σf_z/mg − 1 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for path in &tasks {
        let (mut task, robot) = Task::load(path)?;
        if let Some(h) = swing_height {
            task.model.swing_height = Some(h);
        }
        let mut problem = SbcdProblem::new(task.instantiate(&robot)?)?;
        problem.set_interior_rows(interior && one_solve);
        let (states, inputs) = problem.reference_guess();
        // The settings of a solve with the rows inside the intervals on.
        let with_rows = |problem: &SbcdProblem| {
            let mut settings = problem.solver_settings();
            if threshold_scale.is_some() || threshold_exponent.is_some() {
                let task_threshold = problem.definition().barrier.threshold;
                settings.barrier.threshold = task_threshold * threshold_scale.unwrap_or(1.0);
                settings.barrier.threshold_exponent = threshold_exponent.unwrap_or(1.0);
            }
            settings
        };
        let settings = if interior && one_solve {
            with_rows(&problem)
        } else {
            problem.solver_settings()
        };
        let mut solver = Solver::new(&problem, settings)?;
        let mut report = solver.solve(&problem, &states, &inputs, &mut NoObserver)?;
        let mut iterations = format!("{}", report.iterations);
        if interior && !one_solve {
            let (states, inputs) = (solver.states().to_vec(), solver.inputs().to_vec());
            problem.set_interior_rows(true);
            solver = Solver::new(&problem, with_rows(&problem))?;
            let first = report.iterations;
            report = solver.solve(&problem, &states, &inputs, &mut NoObserver)?;
            iterations = format!("{first} + {}", report.iterations);
        }
        let v = check_inside_intervals(&problem, solver.states(), solver.inputs(), samples)?;
        let at = |w: &Worst, scale: f64| {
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
            "| `{}` | {} | {} | {:.2} | {:.6} | {} | {} | {} | {} | {} | {} | {:.4} |",
            task.name,
            report.status.name(),
            iterations,
            1e3 * report.solve_time_s / report.iterations.max(1) as f64,
            report.cost,
            at(&v.friction, 1.0),
            at(&v.cop, 1e3),
            at(&v.torsion, 1e3),
            at(&v.kinematic_box, 1e3),
            at(&v.extent, 1e3),
            at(&v.clearance, 1e3),
            v.force_balance.value,
        );
    }
    Ok(())
}
