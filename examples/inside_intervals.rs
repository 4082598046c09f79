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
//! thread) that of the last, `solve [ms]` both together. With `--one-solve`
//! too, the rows are on from
//! the start: one solve from the reference guess. The solve with the rows
//! uses the problem's settings, with the task's barrier threshold times `S`
//! (default 1) shrinking with the weight to the power `P` (default 1,
//! `BarrierSettings::threshold_exponent`).
//!
//! `--boundary-fraction T [--boundary-weight W]` turn on the line search's
//! fraction-to-the-boundary trial in the solve with the rows
//! (`Settings::boundary_step`, `τ` = `T`, at barrier weights up to `W`,
//! default 1: every stage).
//!
//! `--gap-weight M`, `--weight-reduction R` and `--weight-exponent X` set
//! `Settings::gap_merit_weight`, `BarrierSettings::weight_reduction` and
//! `weight_exponent` of the solve with the rows.
//!
//! `--late-stage I --late-scale S --late-exponent E` bring the rows inside
//! the intervals in at barrier stage `I` of the solve with them, with their
//! own threshold (`BarrierSettings::late_rows_stage`,
//! `late_rows_threshold_scale`, `late_rows_threshold_exponent`; with
//! `--one-solve`: a continuation in one solve). `--enter-at W` ends the
//! first of two solves at weight `W` (its stage tolerance as the decrease
//! and gap tolerance) and starts the second there. `--trace` prints each
//! iteration of every solve to stderr.
//!
//! With `--out DIR`, each task's last problem, plan and rows are written to
//! `DIR/NAME-problem.json` (`sbcd-problem/2`, `interior_rows` as solved),
//! `DIR/NAME-solution.json` (`sbcd-solution/2`) and `DIR/NAME-rows.json`
//! (per interval, the value of every row at the plan, with each row's
//! block name from `RowLayout::blocks` and whether it is active): what
//! `benches/ipopt_reference.py --rows-at` compares its own rows with.

use std::path::{Path, PathBuf};

use sbcd::io::files::{ProblemFile, SolutionFile};
use sbcd::io::task::Task;
use sbcd::ocp::SbcdProblem;
use sbcd::planner::interval_check::{Worst, check_inside_intervals};
use sbcd::solver::{BoundaryStep, NoObserver, Problem, SolveReport, Solver};

/// Samples per interval (the interval's end included) unless `--samples` says.
const SAMPLES: usize = 20;

/// The value after the flag `flag`, parsed; an error names the flag and the value.
fn value_of<T: std::str::FromStr>(
    args: &mut impl Iterator<Item = String>,
    flag: &str,
) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    let value = args.next().ok_or(format!("{flag} needs a value"))?;
    value
        .parse()
        .map_err(|e| format!("{flag} = {value:?}: {e}"))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut interior = false;
    let mut one_solve = false;
    let mut threshold_scale = None;
    let mut threshold_exponent = None;
    let mut swing_height = None;
    let mut samples = SAMPLES;
    let mut enter_at: Option<f64> = None;
    let mut trace = false;
    let mut late_stage: Option<usize> = None;
    let mut late_scale: Option<f64> = None;
    let mut late_exponent: Option<f64> = None;
    let mut gap_weight: Option<f64> = None;
    let mut weight_reduction: Option<f64> = None;
    let mut weight_exponent: Option<f64> = None;
    let mut boundary_fraction: Option<f64> = None;
    let mut boundary_weight = 1.0;
    let mut tasks: Vec<PathBuf> = Vec::new();
    let mut out_dir: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--interior-rows" => interior = true,
            "--one-solve" => one_solve = true,
            "--out" => out_dir = Some(args.next().ok_or("--out needs a directory")?.into()),
            "--threshold-scale" => threshold_scale = Some(value_of(&mut args, &arg)?),
            "--threshold-exponent" => threshold_exponent = Some(value_of(&mut args, &arg)?),
            "--trace" => trace = true,
            "--late-stage" => late_stage = Some(value_of(&mut args, &arg)?),
            "--late-exponent" => late_exponent = Some(value_of(&mut args, &arg)?),
            "--late-scale" => late_scale = Some(value_of(&mut args, &arg)?),
            "--weight-reduction" => weight_reduction = Some(value_of(&mut args, &arg)?),
            "--weight-exponent" => weight_exponent = Some(value_of(&mut args, &arg)?),
            "--gap-weight" => gap_weight = Some(value_of(&mut args, &arg)?),
            "--boundary-fraction" => boundary_fraction = Some(value_of(&mut args, &arg)?),
            "--boundary-weight" => boundary_weight = value_of(&mut args, &arg)?,
            "--enter-at" => enter_at = Some(value_of(&mut args, &arg)?),
            "--samples" => samples = value_of(&mut args, &arg)?,
            "--swing-height" => swing_height = Some(value_of(&mut args, &arg)?),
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
        "| task | status | iterations | ms/iteration | solve [ms] | J | friction [N] | CoP [mm] | torsion [mm] | box [mm] | extent [mm] | clearance [mm] | Σf_z/mg − 1 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for path in &tasks {
        let (mut task, robot) = Task::load(path)?;
        if let Some(h) = swing_height {
            task.model.swing_height = Some(h);
        }
        let mut problem = SbcdProblem::new(task.instantiate(&robot)?)?;
        problem.set_interior_rows(interior && one_solve);
        let (states, inputs) = problem.reference_guess();
        // The settings of a solve with the rows inside the intervals on:
        // the problem's without the recipe `solver_settings` would add, so
        // that every flag here says what the solve does.
        let with_rows = |problem: &SbcdProblem| {
            let mut settings = problem.knot_row_settings();
            if threshold_scale.is_some() || threshold_exponent.is_some() {
                let task_threshold = problem.definition().barrier.threshold;
                settings.barrier.threshold = task_threshold * threshold_scale.unwrap_or(1.0);
                settings.barrier.threshold_exponent = threshold_exponent.unwrap_or(1.0);
            }
            if let Some(stage) = late_stage {
                settings.barrier.late_rows_stage = stage;
            }
            if let Some(e) = late_exponent {
                settings.barrier.late_rows_threshold_exponent = e;
            }
            if let Some(scale) = late_scale {
                settings.barrier.late_rows_threshold_scale = scale;
            }
            if let Some(r) = weight_reduction {
                settings.barrier.weight_reduction = r;
            }
            if let Some(e) = weight_exponent {
                settings.barrier.weight_exponent = e;
            }
            if let Some(w) = gap_weight {
                settings.gap_merit_weight = w;
            }
            settings.boundary_step = boundary_fraction.map(|fraction| BoundaryStep {
                fraction,
                largest_weight: boundary_weight,
            });
            settings
        };
        let mut settings = if interior && one_solve {
            with_rows(&problem)
        } else {
            problem.solver_settings()
        };
        if let (true, Some(w)) = (interior && !one_solve, enter_at) {
            settings.barrier.final_weight = w;
            settings.decrease_tolerance = settings.barrier.stage_tolerance * w;
            settings.gap_tolerance = settings.barrier.stage_tolerance * w;
        }
        let mut solver = Solver::new(&problem, settings)?;
        let mut report = if trace {
            solver.solve(&problem, &states, &inputs, &mut Trace)?
        } else {
            solver.solve(&problem, &states, &inputs, &mut NoObserver)?
        };
        let mut iterations = format!("{}", report.iterations);
        let mut first_time_s = 0.0;
        if interior && !one_solve {
            let (states, inputs) = (solver.states().to_vec(), solver.inputs().to_vec());
            problem.set_interior_rows(true);
            let mut s2 = with_rows(&problem);
            if let Some(w) = enter_at {
                let b = &mut s2.barrier;
                b.threshold *= (w / b.weight).powf(b.threshold_exponent);
                b.weight = w;
            }
            solver = Solver::new(&problem, s2)?;
            let first = report.iterations;
            first_time_s = report.solve_time_s;
            report = if trace {
                solver.solve(&problem, &states, &inputs, &mut Trace)?
            } else {
                solver.solve(&problem, &states, &inputs, &mut NoObserver)?
            };
            iterations = format!("{first} + {}", report.iterations);
        }
        if let Some(dir) = &out_dir {
            write_plan(
                dir,
                &task.name,
                &problem,
                &report,
                solver.states(),
                solver.inputs(),
            )?;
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
            "| `{}` | {} | {} | {:.2} | {:.1} | {:.6} | {} | {} | {} | {} | {} | {} | {:.4} |",
            task.name,
            report.status.name(),
            iterations,
            1e3 * report.solve_time_s / report.iterations.max(1) as f64,
            1e3 * (first_time_s + report.solve_time_s),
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

/// Writes the problem, the plan and the plan's rows of task `name` into `dir`.
fn write_plan(
    dir: &Path,
    name: &str,
    problem: &SbcdProblem,
    report: &SolveReport,
    states: &[nalgebra::DVector<f64>],
    inputs: &[nalgebra::DVector<f64>],
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir)?;
    let write = |suffix: &str, value: String| {
        std::fs::write(dir.join(format!("{name}-{suffix}.json")), value)
    };
    write(
        "problem",
        serde_json::to_string(&ProblemFile::of_problem(problem))?,
    )?;
    let figures = problem.evaluate(states, inputs);
    let solution = SolutionFile::of_solve(problem.layout(), report, states, inputs, &figures);
    write("solution", serde_json::to_string(&solution)?)?;
    let layout = problem.constraint_context().row_layout();
    let mut names = vec![String::new(); layout.rows()];
    for block in layout.blocks() {
        for i in 0..block.count {
            names[block.first + i] = format!("{}[{i}]", block.name);
        }
    }
    let mut intervals = Vec::with_capacity(inputs.len());
    for (k, (x, u)) in states.iter().zip(inputs).enumerate() {
        let mut data = problem.create_knot_data(k);
        let mut g = nalgebra::DVector::zeros(problem.num_constraints(k));
        problem.constraints(k, x, u, &mut data, &mut g);
        let active: Vec<bool> = (0..g.len())
            .map(|r| problem.constraint_row_active(k, r))
            .collect();
        intervals.push(serde_json::json!({"values": g.as_slice(), "active": active}));
    }
    let rows = serde_json::json!({
        "format": "sbcd-rows/1",
        "interior_rows": problem.interior_rows(),
        "names": names,
        "intervals": intervals,
    });
    write("rows", serde_json::to_string(&rows)?)?;
    Ok(())
}

struct Trace;
impl sbcd::solver::Observer for Trace {
    fn observe(
        &mut self,
        i: &sbcd::solver::IterationInfo,
        _: sbcd::solver::Rollout<'_>,
    ) -> sbcd::solver::ObserverAction {
        eprintln!(
            "{:4} w {:.2e} J {:.6} bar {:.3e} step {:.3} reg {:.1e} gap {:.1e} ming {:.2e} dec {:.2e} trials {}",
            i.iteration,
            i.barrier_weight,
            i.problem_cost,
            i.barrier_cost,
            i.step,
            i.regularization,
            i.max_gap,
            i.min_constraint,
            i.expected_decrease,
            i.trials
        );
        sbcd::solver::ObserverAction::Continue
    }
}
