//! `sbcd solve`: solve a task or problem file.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Args;
use nalgebra::DVector;
use sbcd_io::files::{ProblemFile, SolutionFile};
use sbcd_mcap::{
    AnimationWriter, LogCompression, LogInfo, LogOptions, McapObserver, SceneConfig, StopFlag,
    layout_path,
};
use sbcd_ocp::{SbcdProblem, SolutionFigures};
use sbcd_solver::{
    IterationInfo, Observer, ObserverAction, Rollout, SecondOrderReport, Solver, second_order_check,
};

use crate::bench::Toggle;
use crate::error::CliError;
use crate::{err, out};
use sbcd_io::load::load_problem;
use sbcd_io::paths::{Output, check_outputs, write_json_atomically};

/// Arguments of `sbcd solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// A task (`sbcd-task/2`) or problem (`sbcd-problem/2`) file; version 1 is read too.
    pub file: PathBuf,
    /// Write the solution here (`sbcd-solution/2`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the instantiated problem here (`sbcd-problem/2`).
    #[arg(long)]
    pub export_problem: Option<PathBuf>,
    /// Record every iteration to this MCAP file.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Write an MCAP animation of the final plan in trajectory time.
    #[arg(long)]
    pub animation: Option<PathBuf>,
    /// Replace existing output files (never an input, nor one output by another).
    #[arg(long)]
    pub force: bool,
    /// Chunk compression of the MCAP files (default: none for the iteration
    /// log, written while the solver runs; zstd for the animation).
    #[arg(long, value_enum)]
    pub log_compression: Option<Compression>,
    /// Iteration cap.
    #[arg(long)]
    pub max_iter: Option<usize>,
    /// Threads for the knot-parallel linearisation.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// After the solve, check that the plan is a strict local minimum: the
    /// exact Hessians of the Lagrangian (central differences of the
    /// analytic gradients) must make every `Q_uu` of the Riccati
    /// recursion positive definite.
    #[arg(long)]
    pub second_order: bool,
    /// The rows inside the intervals (default: the file's; a task's are
    /// off): `on` plans forces, CoP, box and clearance that hold between the
    /// knots too, with the solver settings for them (docs/problem.md,
    /// section 5).
    #[arg(long, value_enum)]
    pub interior_rows: Option<Toggle>,
}

/// Chunk compression of the MCAP files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Compression {
    /// Uncompressed.
    None,
    /// LZ4.
    Lz4,
    /// Zstandard: smallest files.
    Zstd,
}

/// `options` with the chosen compression, if any.
pub fn with_compression(mut options: LogOptions, compression: Option<Compression>) -> LogOptions {
    if let Some(c) = compression {
        options.compression = match c {
            Compression::None => LogCompression::None,
            Compression::Lz4 => LogCompression::Lz4,
            Compression::Zstd => LogCompression::Zstd,
        };
    }
    options
}

/// Prints one table row per iteration on stderr, feeds the MCAP log and
/// honours Ctrl-C.
struct Progress {
    stop: StopFlag,
    log: Option<McapObserver>,
}

impl Observer for Progress {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        if info.iteration == 0 {
            err!(
                "{:>4} {:>13} {:>13} {:>10} {:>10} {:>8} {:>9} {:>9} {:>10}",
                "iter",
                "cost",
                "merit",
                "expected",
                "actual",
                "step",
                "reg",
                "max gap",
                "min g"
            );
        }
        err!(
            "{:>4} {:>13.6e} {:>13.6e} {:>10.3e} {:>10.3e} {:>8.2e} {:>9.2e} {:>9.2e} {:>10.3e}",
            info.iteration,
            info.cost,
            info.merit,
            info.expected_decrease,
            info.actual_decrease,
            info.step,
            info.regularization,
            info.max_gap,
            info.min_constraint
        );
        if let Some(log) = self.log.as_mut() {
            // The log never stops a solve; its first write error is reported at the end.
            let _ = log.observe(info, rollout);
        }
        self.stop.action()
    }
}

/// Prints the per-interval table of forces (seed tables 4 and 7) on stderr.
fn print_summary(problem: &SbcdProblem, inputs: &[DVector<f64>], figures: &SolutionFigures) {
    let d = problem.definition();
    let mut err = std::io::stderr().lock();
    let names: Vec<&str> = d.ends.iter().map(|e| e.name.as_str()).collect();
    let _ = write!(err, "{:>4} {:>6} {:>9}", "k", "τ [s]", "contacts");
    for name in &names {
        let _ = write!(err, " {:>30}", format!("{name} force [N]"));
    }
    let _ = writeln!(err, " {:>30}", "total force [N]");
    for (k, ends) in figures.wrenches.iter().enumerate() {
        let contacts: String = d.contacts.rows[k]
            .iter()
            .map(|c| match c {
                Some(s) => char::from_digit(*s as u32 % 10, 10).unwrap_or('#'),
                None => '-',
            })
            .collect();
        let _ = write!(err, "{:>4} {:>6.3} {:>9}", k, inputs[k][0], contacts);
        let mut total = nalgebra::Vector3::zeros();
        for w in ends {
            total += w.force;
            let _ = write!(
                err,
                " ({:>8.3}, {:>8.3}, {:>8.3})",
                w.force.x, w.force.y, w.force.z
            );
        }
        let _ = writeln!(
            err,
            " ({:>8.3}, {:>8.3}, {:>8.3})",
            total.x, total.y, total.z
        );
    }
    let parts: Vec<String> = figures
        .cost
        .parts()
        .map(|(part, value)| format!("{} {value:.6}", part.name()))
        .collect();
    let _ = writeln!(
        err,
        "cost J = {:.6} ({}); max gap {:.2e}; min constraint {:.3e}",
        figures.cost.total,
        parts.join(", "),
        figures.max_gap,
        figures.min_constraint
    );
}

/// One line on what [`second_order_check`] found.
fn second_order_line(check: &SecondOrderReport, converged: bool) -> String {
    let (knot, eigenvalue) = check.min_eigenvalue();
    let (gn_knot, gn_eigenvalue) = check.min_eigenvalue_gauss_newton();
    let left_out = check.max_curvature_left_out();
    let verdict = match (check.positive_definite(), converged) {
        (true, true) => "a strict local minimum",
        (true, false) => "positive definite, but the solve did not converge",
        (false, _) => "NOT a strict local minimum",
    };
    format!(
        "second-order check: {verdict}: smallest exact Q_uu eigenvalue {eigenvalue:.4e} at knot {knot} \
         (Gauss-Newton {gn_eigenvalue:.4e} at knot {gn_knot}); curvature the Gauss-Newton model leaves \
         out up to {left_out:.2e}; stationarity {:.2e}; max gap {:.2e}; costates up to {:.2e}",
        check.stationarity, check.max_gap, check.max_costate
    )
}

/// The check as JSON (per-knot figures included).
fn second_order_json(check: &SecondOrderReport) -> serde_json::Value {
    let (knot, eigenvalue) = check.min_eigenvalue();
    serde_json::json!({
        "positive_definite": check.positive_definite(),
        "min_eigenvalue": eigenvalue,
        "min_eigenvalue_knot": knot,
        "min_eigenvalue_gauss_newton": check.min_eigenvalue_gauss_newton().1,
        "stationarity": check.stationarity,
        "max_gap": check.max_gap,
        "max_costate": check.max_costate,
        "knots": check.knots.iter().map(|k| serde_json::json!({
            "min_eigenvalue": k.min_eigenvalue,
            "min_eigenvalue_gauss_newton": k.min_eigenvalue_gauss_newton,
            "min_eigenvalue_knot_block": k.min_eigenvalue_knot_block,
            "curvature_left_out": k.curvature_left_out,
        })).collect::<Vec<_>>(),
    })
}

/// Runs `sbcd solve`.
pub fn run(args: SolveArgs) -> Result<ExitCode, CliError> {
    let loaded = load_problem(&args.file)?;
    let mut problem = loaded.problem;
    if let Some(rows) = args.interior_rows {
        problem.set_interior_rows(rows == Toggle::On);
    }
    // Each MCAP file has its Foxglove layout written beside it.
    let layouts = [&args.mcap, &args.animation].map(|p| p.as_deref().map(layout_path));
    let outputs: Vec<Output<'_>> = [
        ("--out", &args.out),
        ("--export-problem", &args.export_problem),
        ("--mcap", &args.mcap),
        ("--animation", &args.animation),
        ("--mcap (its layout)", &layouts[0]),
        ("--animation (its layout)", &layouts[1]),
    ]
    .into_iter()
    .filter_map(|(flag, path)| path.as_deref().map(|path| Output { flag, path }))
    .collect();
    let inputs: Vec<&Path> = loaded.inputs.iter().map(PathBuf::as_path).collect();
    check_outputs(&inputs, &outputs, args.force)?;
    let settings = problem.solver_settings_with(args.max_iter, args.threads);
    settings.validate().map_err(CliError::setting)?;
    if let Some(path) = &args.export_problem {
        write_json_atomically(path, &ProblemFile::of_problem(&problem))?;
    }

    // Open the logs before solving so that a bad path fails fast.
    let scene = SceneConfig::from_problem(&problem);
    let info = LogInfo::of_solve(&loaded.name, &problem, &settings);
    let log = match &args.mcap {
        Some(path) => Some(McapObserver::create_with_options(
            path,
            args.force,
            scene.clone(),
            &info,
            with_compression(LogOptions::default(), args.log_compression),
        )?),
        None => None,
    };
    let animation = match &args.animation {
        Some(path) => Some(AnimationWriter::create_with_options(
            path,
            args.force,
            scene,
            &info,
            with_compression(LogOptions::animation(), args.log_compression),
        )?),
        None => None,
    };

    // SIGINT, SIGTERM and SIGHUP end the solve at the next iteration; the
    // log, the solution and the JSON are still written.
    let stop = crate::signals::stop_flag();

    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, settings)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.file.display())))?;
    let mut observer = Progress { stop, log };
    let report = solver
        .solve(&problem, &states, &inputs, &mut observer)
        .map_err(|e| CliError::Input(format!("{}: {e}", args.file.display())))?;
    if let Some(log) = observer.log.take() {
        let summary = log.finish_with_report(&report)?;
        err!(
            "wrote {} ({} iterations; its Foxglove layout {})",
            summary.path.display(),
            summary.iterations,
            layout_path(&summary.path).display()
        );
    }
    if let Some(animation) = animation {
        let summary = animation.write_plan(Rollout {
            states: solver.states(),
            inputs: solver.inputs(),
        })?;
        err!(
            "wrote {} ({} frames, {:.2} s; its Foxglove layout {})",
            summary.path.display(),
            summary.frames,
            summary.duration_s,
            layout_path(&summary.path).display()
        );
    }

    let states = solver.states().to_vec();
    let inputs = solver.inputs().to_vec();
    let figures = problem.evaluate(&states, &inputs);
    print_summary(&problem, &inputs, &figures);
    err!(
        "{}: {} after {} iterations in {:.3} ms ({:.3} ms per iteration)",
        loaded.name,
        report.status.name(),
        report.iterations,
        report.solve_time_s * 1e3,
        report.solve_time_s * 1e3 / report.iterations.max(1) as f64
    );
    if let Some(path) = &args.out {
        write_json_atomically(
            path,
            &SolutionFile::of_solve(problem.layout(), &report, &states, &inputs, &figures),
        )?;
    }
    let second_order = if args.second_order {
        let check = second_order_check(&problem, &settings, &states, &inputs)
            .map_err(|e| CliError::Other(format!("second-order check: {e}")))?;
        err!(
            "{}",
            second_order_line(&check, report.status.is_converged())
        );
        Some(second_order_json(&check))
    } else {
        None
    };
    if args.json {
        let mut summary = serde_json::json!({
            "status": report.status.name(),
            "iterations": report.iterations,
            "cost": figures.cost.total,
            "solve_time_s": report.solve_time_s,
            "time_per_iteration_s": report.solve_time_s / report.iterations.max(1) as f64,
            "max_gap": figures.max_gap,
            "min_constraint": figures.min_constraint,
            "trials": report.trials,
            "backward_passes": report.backward_passes,
            "barrier_weight": report.barrier_weight,
        });
        if let Some(check) = second_order {
            summary["second_order"] = check;
        }
        out!("{summary}");
    }
    Ok(if report.status.is_converged() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}
