//! `sbcd bench`: what a solver iteration costs, split into linearisation,
//! backward and forward passes, and how many heap allocations it makes.
//!
//! For each problem, horizon and thread count: one solver is built, solves
//! once from the problem's initial guess (warm-up: first-touch page faults,
//! the thread pool's start), then `R` more times from the same guess; each
//! figure is the median over those `R` solves of the solve's total divided
//! by its iterations. Allocations are counted when the binary is built with
//! the `count-allocations` feature, which installs a counting global
//! allocator (the `stats_alloc` crate: a relaxed atomic add per allocation);
//! otherwise the figure is absent (`null`).
//!
//! Problems: `lqr` is LQR(25, 27) (the SBCD tangent and input sizes), and
//! `unicycle` the unicycle, both with Crocoddyl's definitions (see
//! `sbcd_solver::benchmarks`); `still` and `walk` are the seed's tasks with `N` intervals
//! (`walk` needs an even `N`: `N / 2` swings).

use std::process::ExitCode;

use clap::{Args, ValueEnum};
use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::benchmarks::{LqrProblem, Unicycle};
use sbcd_solver::{NoObserver, Problem, Settings, Solver};

use crate::error::{CliError, check_count};
use crate::{err, out};

/// Heap allocations counted by the counting global allocator.
#[cfg(feature = "count-allocations")]
mod counting {
    use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
    use std::alloc::System;

    #[global_allocator]
    static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

    /// `f`'s result and the allocations (and reallocations) it made.
    pub fn allocations_in<T>(f: impl FnOnce() -> T) -> (T, Option<usize>) {
        let region = Region::new(GLOBAL);
        let value = f();
        let stats = region.change();
        (value, Some(stats.allocations + stats.reallocations))
    }
}

/// Without the counting allocator: `f`'s result, no count.
#[cfg(not(feature = "count-allocations"))]
mod counting {
    pub fn allocations_in<T>(f: impl FnOnce() -> T) -> (T, Option<usize>) {
        (f(), None)
    }
}

/// A benchmark problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchProblem {
    /// LQR(25, 27): nx = 25, nu = 27, default N = 24.
    Lqr,
    /// The unicycle, default N = 200.
    Unicycle,
    /// The seed's still task, default N = 4.
    Still,
    /// The seed's walk, default N = 24 (12 swings).
    Walk,
}

impl BenchProblem {
    fn name(self) -> &'static str {
        match self {
            Self::Lqr => "lqr",
            Self::Unicycle => "unicycle",
            Self::Still => "still",
            Self::Walk => "walk",
        }
    }
    fn default_horizon(self) -> usize {
        match self {
            Self::Lqr | Self::Walk => 24,
            Self::Unicycle => 200,
            Self::Still => 4,
        }
    }
}

/// Arguments of `sbcd bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The problem (default: all four, each at its default horizon).
    #[arg(long, value_enum)]
    pub problem: Option<BenchProblem>,
    /// Horizons N (comma-separated; default: the problem's own).
    #[arg(long, value_delimiter = ',')]
    pub horizon: Vec<usize>,
    /// Thread counts (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub threads: Vec<usize>,
    /// Measured solves per configuration, after one warm-up solve (1 ..= 10 000).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Iteration cap of each solve (default: the solver's, 100).
    #[arg(long)]
    pub max_iter: Option<usize>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Most `--repeats`: each keeps a few figures, and a benchmark of more
/// solves than this says no more than one of this many.
pub const MAX_REPEATS: usize = 10_000;

/// The figures of one configuration.
#[derive(Debug, Clone, serde::Serialize)]
struct BenchResult {
    problem: &'static str,
    horizon: usize,
    threads: usize,
    status: &'static str,
    iterations: usize,
    cost: f64,
    solve_time_s: f64,
    time_per_iteration_s: f64,
    linearize_s: f64,
    backward_s: f64,
    forward_s: f64,
    /// Backward passes per iteration (regularisation retries included).
    backward_passes_per_iteration: f64,
    /// Line-search trial points per iteration (corrections included).
    trials_per_iteration: f64,
    /// Backward time per backward pass: the Riccati recursion's cost alone.
    backward_per_pass_s: f64,
    /// Forward time per trial point: one evaluation of every knot.
    forward_per_trial_s: f64,
    allocations_per_iteration: Option<f64>,
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

fn measure<P: Problem>(
    name: &'static str,
    problem: &P,
    (states, inputs): (Vec<DVector<f64>>, Vec<DVector<f64>>),
    settings: Settings,
    repeats: usize,
) -> Result<BenchResult, CliError> {
    let mut solver =
        Solver::new(problem, settings).map_err(|e| CliError::Input(format!("{name}: {e}")))?;
    let bad = |e| CliError::Other(format!("{name}: {e}"));
    solver
        .solve(problem, &states, &inputs, &mut NoObserver)
        .map_err(bad)?;
    let mut per_iteration = [(); 4].map(|_| Vec::with_capacity(repeats));
    let mut per_unit = [(); 4].map(|_| Vec::with_capacity(repeats));
    let mut solve_times = Vec::with_capacity(repeats);
    let (mut allocations, mut iterations) = (Some(0usize), 0usize);
    let mut last = None;
    for _ in 0..repeats {
        let (report, counted) =
            counting::allocations_in(|| solver.solve(problem, &states, &inputs, &mut NoObserver));
        let report = report.map_err(bad)?;
        allocations = allocations.zip(counted).map(|(a, c)| a + c);
        iterations += report.iterations;
        let n = report.iterations.max(1) as f64;
        per_iteration[0].push(report.solve_time_s / n);
        per_iteration[1].push(report.times.linearize_s / n);
        per_iteration[2].push(report.times.backward_s / n);
        per_iteration[3].push(report.times.forward_s / n);
        per_unit[0].push(report.backward_passes as f64 / n);
        per_unit[1].push(report.trials as f64 / n);
        per_unit[2].push(report.times.backward_s / report.backward_passes.max(1) as f64);
        per_unit[3].push(report.times.forward_s / report.trials.max(1) as f64);
        solve_times.push(report.solve_time_s);
        last = Some(report);
    }
    let last = last.expect("at least one repeat");
    let [mut total, mut linearize, mut backward, mut forward] = per_iteration;
    let [mut passes, mut trials, mut per_pass, mut per_trial] = per_unit;
    Ok(BenchResult {
        problem: name,
        horizon: problem.horizon(),
        threads: settings.threads,
        status: last.status.name(),
        iterations: last.iterations,
        cost: last.cost,
        solve_time_s: median(&mut solve_times),
        time_per_iteration_s: median(&mut total),
        linearize_s: median(&mut linearize),
        backward_s: median(&mut backward),
        forward_s: median(&mut forward),
        backward_passes_per_iteration: median(&mut passes),
        trials_per_iteration: median(&mut trials),
        backward_per_pass_s: median(&mut per_pass),
        forward_per_trial_s: median(&mut per_trial),
        allocations_per_iteration: allocations.map(|a| a as f64 / iterations.max(1) as f64),
    })
}

/// The seed's still or walk task with `horizon` intervals.
fn seed_problem(which: BenchProblem, horizon: usize) -> Result<SbcdProblem, CliError> {
    let mut task = match which {
        BenchProblem::Walk => {
            if !horizon.is_multiple_of(2) || horizon == 0 {
                return Err(CliError::Input(format!(
                    "--horizon {horizon}: a walk needs an even N ≥ 2 (N = 2 × steps)"
                )));
            }
            Task::seed_walk(horizon / 2)
        }
        _ => Task::seed_still(),
    };
    if which == BenchProblem::Still {
        task.reference.phase_count = Some(horizon);
    }
    let definition = task
        .instantiate(&RobotFile::seed_biped())
        .map_err(|e| CliError::Input(format!("{}: {e}", which.name())))?;
    SbcdProblem::new(definition).map_err(|e| CliError::Input(format!("{}: {e}", which.name())))
}

fn bench_one(
    which: BenchProblem,
    horizon: usize,
    threads: usize,
    args: &BenchArgs,
) -> Result<BenchResult, CliError> {
    if horizon == 0 || horizon > sbcd_ocp::MAX_INTERVALS {
        return Err(CliError::Input(format!(
            "--horizon {horizon}: N must be in 1 ..= {}",
            sbcd_ocp::MAX_INTERVALS
        )));
    }
    let cap = |mut s: Settings| {
        s.threads = threads;
        if let Some(n) = args.max_iter {
            s.max_iterations = n;
        }
        s
    };
    let name = which.name();
    match which {
        BenchProblem::Lqr => {
            let p = LqrProblem::benchmark(25, 27, horizon);
            measure(
                name,
                &p,
                p.initial_guess(),
                cap(Settings::default()),
                args.repeats,
            )
        }
        BenchProblem::Unicycle => {
            let p = Unicycle::benchmark(horizon);
            measure(
                name,
                &p,
                p.initial_guess(),
                cap(Settings::default()),
                args.repeats,
            )
        }
        BenchProblem::Still | BenchProblem::Walk => {
            let p = seed_problem(which, horizon)?;
            let settings = cap(p.solver_settings());
            measure(name, &p, p.reference_guess(), settings, args.repeats)
        }
    }
}

/// Runs `sbcd bench`.
pub fn run(args: BenchArgs) -> Result<ExitCode, CliError> {
    check_count("--repeats", args.repeats, MAX_REPEATS)?;
    for &t in &args.threads {
        check_count("--threads", t, sbcd_solver::MAX_THREADS)?;
    }
    for &n in &args.horizon {
        check_count("--horizon", n, sbcd_ocp::MAX_INTERVALS)?;
        let walks = matches!(args.problem, None | Some(BenchProblem::Walk));
        if walks && !n.is_multiple_of(2) {
            return Err(CliError::flag(
                "--horizon",
                n,
                "a walk needs an even N (N = 2 × steps)",
            ));
        }
    }
    if let Some(n) = args.max_iter {
        check_count("--max-iter", n, usize::MAX)?;
    }
    let problems = match args.problem {
        Some(p) => vec![p],
        None => vec![
            BenchProblem::Lqr,
            BenchProblem::Unicycle,
            BenchProblem::Still,
            BenchProblem::Walk,
        ],
    };
    err!(
        "{:>9} {:>5} {:>3} {:>5} {:>14} {:>11} {:>11} {:>11} {:>11} {:>9} {:>8} {:>13} {:>14}",
        "problem",
        "N",
        "T",
        "iter",
        "cost",
        "iter [ms]",
        "lin [ms]",
        "bwd [ms]",
        "fwd [ms]",
        "alloc/it",
        "trials",
        "bwd/pass [ms]",
        "fwd/trial [ms]"
    );
    let mut results = Vec::new();
    // Thread counts outermost, fewest first: the allocation counter is
    // global, and the worker threads of a dropped pool may still be
    // exiting (and freeing) while the next configuration is measured.
    let mut thread_counts = args.threads.clone();
    thread_counts.sort_unstable();
    thread_counts.dedup();
    for &threads in &thread_counts {
        for &which in &problems {
            let horizons = if args.horizon.is_empty() {
                vec![which.default_horizon()]
            } else {
                args.horizon.clone()
            };
            for &horizon in &horizons {
                let r = bench_one(which, horizon, threads, &args)?;
                err!(
                    "{:>9} {:>5} {:>3} {:>5} {:>14.6e} {:>11.4} {:>11.4} {:>11.4} {:>11.4} {:>9} {:>8.2} {:>13.4} {:>14.4}",
                    r.problem,
                    r.horizon,
                    r.threads,
                    r.iterations,
                    r.cost,
                    r.time_per_iteration_s * 1e3,
                    r.linearize_s * 1e3,
                    r.backward_s * 1e3,
                    r.forward_s * 1e3,
                    r.allocations_per_iteration
                        .map_or("-".to_string(), |a| format!("{a:.2}")),
                    r.trials_per_iteration,
                    r.backward_per_pass_s * 1e3,
                    r.forward_per_trial_s * 1e3
                );
                results.push(r);
            }
        }
    }
    if args.json {
        let json = serde_json::json!({ "results": results });
        out!("{json}");
    }
    Ok(ExitCode::SUCCESS)
}
