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
//! Each backward pass is also counted in flops (dense, and over the
//! non-zeros of the Jacobians at the last solve's plan: see
//! `sbcd_solver::benchmarks::riccati_flops`) and divided by the time per
//! pass; the core's fused multiply-add peak on 4 and 8 lanes (AVX2,
//! AVX-512) is measured in the same run, so the rates read as fractions of
//! the machine's peak, comparable across machines and clock speeds.
//!
//! Problems: `lqr` is LQR(25, 27) (the SBCD tangent and input sizes), and
//! `unicycle` the unicycle, both with Crocoddyl's definitions (see
//! `sbcd_solver::benchmarks`); `still` and `walk` are the seed's tasks with `N` intervals
//! (`walk` needs an even `N`: `N / 2` swings).

use std::process::ExitCode;

use clap::{Args, ValueEnum};
use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::RotationScheme;
use sbcd_ocp::SbcdProblem;
use sbcd_solver::benchmarks::{FmaPeak, LqrProblem, Unicycle, fma_peak, riccati_flops};
use sbcd_solver::{KernelPath, NoObserver, Problem, Settings, Solver};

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
    /// The rows inside the intervals of `still` and `walk` (default: the
    /// problem's, `SbcdProblem::interior_rows`; docs/problem.md, section 5).
    #[arg(long, value_enum)]
    pub interior_rows: Option<Toggle>,
    /// How `still` and `walk` integrate the base rotation, `first-order` or
    /// `midpoint` (default: the task's, midpoint; docs/problem.md, section
    /// 4). `first-order` is the problem builds before the midpoint rule solved.
    #[arg(long, value_parser = rotation_scheme)]
    pub rotation_scheme: Option<RotationScheme>,
    /// The base rotation's sub-steps per interval of `still` and `walk`
    /// (default: the task's, 16; builds before the midpoint rule had 10).
    #[arg(long)]
    pub rotation_substeps: Option<usize>,
    /// The dense kernels' instruction set (default: the widest this CPU
    /// has, detected at run time); a narrower one times another machine's
    /// path here.
    #[arg(long, value_enum)]
    pub kernel_path: Option<KernelPathArg>,
}

/// The dense kernels' paths, as `--kernel-path` names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KernelPathArg {
    /// What the build targets (SSE2 on baseline x86-64), without FMA.
    Portable,
    /// AVX2 with FMA (x86-64-v3).
    Avx2,
    /// AVX-512 (x86-64-v4).
    Avx512,
}

impl KernelPathArg {
    /// The solver's path.
    fn path(self) -> KernelPath {
        match self {
            KernelPathArg::Portable => KernelPath::Portable,
            KernelPathArg::Avx2 => KernelPath::Avx2,
            KernelPathArg::Avx512 => KernelPath::Avx512,
        }
    }
}

/// `--rotation-scheme`'s value by the scheme's name in files.
fn rotation_scheme(name: &str) -> Result<RotationScheme, String> {
    RotationScheme::ALL
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| {
            let names: Vec<_> = RotationScheme::ALL.iter().map(|s| s.name()).collect();
            format!("expected one of: {}", names.join(", "))
        })
}

/// A setting turned on or off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Toggle {
    /// On.
    On,
    /// Off.
    Off,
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
    /// Flops of one backward pass, every entry counted.
    backward_flops_dense: f64,
    /// Flops of one backward pass over the Jacobians' non-zeros.
    backward_flops_structural: f64,
    /// Dense flops per second of backward pass.
    backward_gflops_dense: f64,
    /// Non-zero flops per second of backward pass.
    backward_gflops_structural: f64,
    /// `backward_gflops_dense` over the 4-lane (AVX2) peak.
    backward_fraction_of_avx2_peak: f64,
    /// `backward_gflops_dense` over the 8-lane (AVX-512) peak, when measured.
    backward_fraction_of_avx512_peak: Option<f64>,
}

/// The measured peak, as reported.
#[derive(Debug, Clone, serde::Serialize)]
struct PeakReport {
    /// 4-lane fused multiply-add peak, Gflop/s.
    avx2_gflops: f64,
    /// 8-lane peak, Gflop/s (`null` when the CPU lacks AVX-512).
    avx512_gflops: Option<f64>,
    /// The kernel path the 4-lane loop ran on.
    isa_256: &'static str,
    /// Whether this CPU has AVX-512 (x86-64-v4).
    cpu_has_avx512: bool,
    /// The path the solver's dense kernels run on, chosen from the CPU at
    /// run time.
    kernel_path: &'static str,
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
    peak: &FmaPeak,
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
    let flops = riccati_flops(problem, solver.states(), solver.inputs());
    let backward_per_pass_s = median(&mut per_pass);
    let rate = |f: f64| f / backward_per_pass_s * 1e-9;
    let dense_gflops = rate(flops.dense);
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
        backward_per_pass_s,
        forward_per_trial_s: median(&mut per_trial),
        allocations_per_iteration: allocations.map(|a| a as f64 / iterations.max(1) as f64),
        backward_flops_dense: flops.dense,
        backward_flops_structural: flops.structural,
        backward_gflops_dense: dense_gflops,
        backward_gflops_structural: rate(flops.structural),
        backward_fraction_of_avx2_peak: dense_gflops * 1e9 / peak.lanes_4,
        backward_fraction_of_avx512_peak: peak.lanes_8.map(|p| dense_gflops * 1e9 / p),
    })
}

/// The seed's still or walk task with `horizon` intervals.
fn seed_problem(
    which: BenchProblem,
    horizon: usize,
    args: &BenchArgs,
) -> Result<SbcdProblem, CliError> {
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
    if let Some(scheme) = args.rotation_scheme {
        task.model.rotation_scheme = Some(scheme.into());
    }
    if let Some(n) = args.rotation_substeps {
        task.model.rotation_substeps = n;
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
    peak: &FmaPeak,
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
                peak,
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
                peak,
            )
        }
        BenchProblem::Still | BenchProblem::Walk => {
            let mut p = seed_problem(which, horizon, args)?;
            if let Some(rows) = args.interior_rows {
                p.set_interior_rows(rows == Toggle::On);
            }
            let settings = cap(p.solver_settings());
            measure(name, &p, p.reference_guess(), settings, args.repeats, peak)
        }
    }
}

/// Runs `sbcd bench`.
pub fn run(args: BenchArgs) -> Result<ExitCode, CliError> {
    check_count("--repeats", args.repeats, MAX_REPEATS)?;
    if let Some(arg) = args.kernel_path {
        let value = arg.to_possible_value().expect("no skipped variants");
        KernelPath::select(arg.path())
            .map_err(|e| CliError::flag("--kernel-path", value.get_name(), e))?;
    }
    for &t in &args.threads {
        check_count("--threads", t, sbcd_solver::MAX_THREADS)?;
    }
    if let Some(n) = args.rotation_substeps {
        check_count("--rotation-substeps", n, sbcd_model::MAX_ROTATION_SUBSTEPS)?;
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
    let peak = fma_peak();
    let gflops = |f: f64| f * 1e-9;
    let peak_report = PeakReport {
        avx2_gflops: gflops(peak.lanes_4),
        avx512_gflops: peak.lanes_8.map(gflops),
        isa_256: peak.isa_256,
        cpu_has_avx512: peak.cpu_has_avx512,
        kernel_path: peak.kernel_path,
    };
    err!(
        "FMA peak of one core: {:.1} Gflop/s on 4 lanes ({}), {}; the dense kernels run on {}",
        peak_report.avx2_gflops,
        peak.isa_256,
        match peak_report.avx512_gflops {
            Some(p) => format!("{p:.1} Gflop/s on 8 lanes (avx512)"),
            None => "no AVX-512 on this CPU".to_string(),
        },
        peak.kernel_path,
    );
    err!(
        "{:>9} {:>5} {:>3} {:>5} {:>14} {:>11} {:>11} {:>11} {:>11} {:>9} {:>8} {:>13} {:>14} {:>10} {:>10} {:>7} {:>7}",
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
        "fwd/trial [ms]",
        "bwd Gflop",
        "nnz Gflop",
        "%avx2",
        "%avx512"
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
                let r = bench_one(which, horizon, threads, &args, &peak)?;
                err!(
                    "{:>9} {:>5} {:>3} {:>5} {:>14.6e} {:>11.4} {:>11.4} {:>11.4} {:>11.4} {:>9} {:>8.2} {:>13.4} {:>14.4} {:>10.2} {:>10.2} {:>7.1} {:>7}",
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
                    r.forward_per_trial_s * 1e3,
                    r.backward_gflops_dense,
                    r.backward_gflops_structural,
                    100.0 * r.backward_fraction_of_avx2_peak,
                    r.backward_fraction_of_avx512_peak
                        .map_or("-".to_string(), |f| format!("{:.1}", 100.0 * f))
                );
                results.push(r);
            }
        }
    }
    if args.json {
        let json = serde_json::json!({ "peak": peak_report, "results": results });
        out!("{json}");
    }
    Ok(ExitCode::SUCCESS)
}
