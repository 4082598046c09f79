//! `sbcd mpc`: a closed-loop receding-horizon run on a task.
//!
//! A thin front-end over [`sbcd_planner::closed_loop::ClosedLoop`]: the
//! planner solves the task's window cold once, then the plant (the SBCD ODE
//! in its sum form by fine RK4 steps, not the planner's closed form) follows the
//! plan for one control period, once per interval or at `--rate HZ`, and
//! the planner replans from the simulated state. A push happens inside a
//! step and is seen at the next tick (once per interval, it triggers a
//! replan at once). The robot counts as fallen if its CoM height ever
//! leaves the reference height by more than 10 cm. SIGINT, SIGTERM and
//! SIGHUP end the run after the tick in progress; the log and the summary
//! are still written.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use nalgebra::Vector3;
use sbcd_io::load::load_problem;
use sbcd_mcap::{
    AnimationWriter, DEFAULT_LIVE_ADDRESS, LiveServer, LogInfo, McapLogError, SceneConfig,
    layout_path, live_layout, parse_live_address,
};
use sbcd_model::layout::point;
use sbcd_planner::closed_loop::{
    ClosedLoop, DEFAULT_FALL_MARGIN, DEFAULT_FALL_TILT, LoopSettings, LoopSummary, MAX_REPLANS,
    Percentiles, PredictionError, RunLength, Schedule, ScheduledPush, Stop, Tick,
};
use sbcd_planner::plant::Plant;
use sbcd_planner::{
    DEFAULT_RETRY_REGULARIZATION, Planner, PlannerError, PlannerSettings, ReplanBarrier,
    ReplanBarrierKind, ReplanReport, TailGuess, TerminalCost,
};
use sbcd_solver::{ForwardPass, Rollout};

use crate::bench::Toggle;
use crate::error::CliError;
use crate::{err, out};
use sbcd_io::paths::{Output, check_outputs};

/// A push given as `AT_S,VX,VY`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushArg {
    /// Time of the push, seconds of trajectory time.
    pub at_s: f64,
    /// Velocity change along x and y (m/s).
    pub velocity: [f64; 2],
}

fn parse_push(text: &str) -> Result<PushArg, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "--push {text:?}: expected AT_S,VX,VY (three numbers)"
        ));
    }
    let mut values = [0.0; 3];
    for (i, (v, name)) in parts.iter().zip(["AT_S", "VX", "VY"]).enumerate() {
        values[i] = v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("--push {text:?}: {name} = {v:?} is not a finite number"))?;
    }
    if values[0] < 0.0 {
        return Err(format!("--push {text:?}: AT_S = {} must be ≥ 0", values[0]));
    }
    Ok(PushArg {
        at_s: values[0],
        velocity: [values[1], values[2]],
    })
}

/// The `--tail` choices ([`TailGuess`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TailArg {
    /// The plan one gait period earlier, moved along by the stride.
    Periodic,
    /// States rolled out through the model with the reference inputs.
    Rollout,
    /// Reference states (time made consistent).
    Reference,
}

/// The `--forward-pass` choices ([`ForwardPass`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ForwardArg {
    /// Nonlinear rollout with feedback (FDDP).
    Nonlinear,
    /// Multiple shooting along the linearised step.
    MultipleShooting,
}

/// The `--barrier` choices ([`ReplanBarrier`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BarrierArg {
    /// Interior point from the final weight with the shifted multipliers.
    Warm,
    /// The problem's whole interior-point schedule at every replan.
    Schedule,
    /// A fixed barrier (`--barrier-weight`, `--barrier-threshold`).
    Fixed,
}

/// The `--terminal` choices ([`TerminalCost`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TerminalArg {
    /// The previous solve's value function one gait period back.
    ValueFunction,
    /// The task's terminal tracking term.
    Tracking,
}

/// Arguments of `sbcd mpc`.
#[derive(Debug, Args)]
pub struct MpcArgs {
    /// A task file (`sbcd-task/2`): its horizon is the planner's window.
    pub task: PathBuf,
    /// Number of warm replans (default 24 unless `--duration` is given; at most 10⁷).
    #[arg(long)]
    pub replans: Option<usize>,
    /// Run for this much trajectory time instead (s, > 0, at most 10⁵).
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Replan at this fixed rate (Hz, at most 10 kHz), inside the phases, instead of once per interval.
    #[arg(long, allow_hyphen_values = true)]
    pub rate: Option<f64>,
    /// Push the robot: at trajectory time AT_S add (VX, VY) m/s to its CoM velocity.
    #[arg(long, value_name = "AT_S,VX,VY", value_parser = parse_push, allow_hyphen_values = true)]
    pub push: Option<PushArg>,
    /// Wall-clock budget of each warm replan's solve (ms, ≥ 1e-6, at most an hour).
    #[arg(long, allow_hyphen_values = true)]
    pub deadline_ms: Option<f64>,
    /// Iteration cap of each warm replan.
    #[arg(long, default_value_t = PlannerSettings::default().max_iterations)]
    pub max_iter: usize,
    /// Iteration cap of the initial cold solve (default: the problem's own).
    #[arg(long)]
    pub cold_max_iter: Option<usize>,
    /// Threads for the knot-parallel linearisation.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Stopping test of a warm replan: predicted cost decrease below this.
    #[arg(long, default_value_t = PlannerSettings::default().decrease_tolerance, allow_hyphen_values = true)]
    pub decrease_tolerance: f64,
    /// Stopping test of a warm replan: every dynamics gap below this.
    #[arg(long, default_value_t = PlannerSettings::default().gap_tolerance, allow_hyphen_values = true)]
    pub gap_tolerance: f64,
    /// Initial regularisation of the one retry of a replan whose solve
    /// failed (line search, regularisation limit, non-finite value).
    #[arg(long, default_value_t = DEFAULT_RETRY_REGULARIZATION, allow_hyphen_values = true)]
    pub retry_regularization: f64,
    /// Do not retry a failed replan.
    #[arg(long)]
    pub no_retry: bool,
    /// Do not retry a replan whose retry failed from the reference.
    #[arg(long)]
    pub no_reference_retry: bool,
    /// Warm start of the intervals appended at the back of the window.
    #[arg(long, value_enum, default_value_t = TailArg::Periodic)]
    pub tail: TailArg,
    /// Forward pass of the warm replans (default: the planner's, nonlinear).
    #[arg(long, value_enum)]
    pub forward_pass: Option<ForwardArg>,
    /// Barrier of the warm replans (default: warm, or fixed with `--rti`).
    #[arg(long, value_enum)]
    pub barrier: Option<BarrierArg>,
    /// Weight of a fixed barrier (implies `--barrier fixed`; default 1e-5).
    #[arg(long, allow_hyphen_values = true)]
    pub barrier_weight: Option<f64>,
    /// Threshold of a fixed barrier (implies `--barrier fixed`; default: the weight / 100).
    #[arg(long, allow_hyphen_values = true)]
    pub barrier_threshold: Option<f64>,
    /// Terminal cost of a shifted window.
    #[arg(long, value_enum, default_value_t = TerminalArg::ValueFunction)]
    pub terminal: TerminalArg,
    /// Real-time iteration: one accepted step per replan.
    #[arg(long)]
    pub rti: bool,
    /// Confirm every replan's convergence with its own backward pass (no chord test).
    #[arg(long)]
    pub no_chord_test: bool,
    /// Move the multipliers of a warm replan by the primal step's length (no full dual step).
    #[arg(long)]
    pub no_full_dual_step: bool,
    /// Re-solves of the cold window with its own value function as terminal cost (at most 100).
    #[arg(long, default_value_t = PlannerSettings::default().cold_terminal_rounds)]
    pub cold_terminal_rounds: usize,
    /// Weight committing a phase to its input when replanning inside it (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().running_input_weight, allow_hyphen_values = true)]
    pub running_input_weight: f64,
    /// A tick whose measured CoM velocity is this far (m/s) from the plan's prediction is treated as a push (0: never).
    #[arg(long, default_value_t = 0.05, allow_hyphen_values = true)]
    pub disturbance_threshold: f64,
    /// The rows inside the intervals (docs/problem.md, section 5): every plan holds its rows along its intervals, not only at their starts.
    #[arg(long, value_enum, default_value_t = Toggle::Off)]
    pub interior_rows: Toggle,
    /// Write an MCAP animation of the executed closed-loop trajectory.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Serve every replan's plan live to Foxglove (WebSocket, default 127.0.0.1:8765; HOST:PORT or PORT, 0: any free port); the run starts once a viewer subscribes.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_LIVE_ADDRESS)]
    pub live: Option<String>,
    /// Write the live view's Foxglove layout to this file (with `--live`).
    #[arg(long, value_name = "FILE")]
    pub live_layout: Option<PathBuf>,
    /// Pace the loop at real time: each tick is printed and served once the wall clock has reached its trajectory time.
    #[arg(long)]
    pub real_time: bool,
    /// Overwrite an existing log file.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// A planner or loop setting's error in the flags' words; others name the task.
fn setting_error(task: &Path, error: PlannerError) -> CliError {
    match error {
        PlannerError::InvalidSetting {
            field,
            value,
            requirement,
        } => CliError::Input(format!("{} = {value:?}: {requirement}", flag_of(field))),
        e => CliError::Input(format!("{}: {e}", task.display())),
    }
}

/// The flag that sets a planner or loop setting.
fn flag_of(field: &str) -> String {
    match field {
        "max_iterations" => "--max-iter".into(),
        "cold_max_iterations" => "--cold-max-iter".into(),
        "deadline_s" => "--deadline-ms (in seconds)".into(),
        "weight" | "barrier.weight" => "--barrier-weight".into(),
        "threshold" | "barrier.threshold" => "--barrier-threshold".into(),
        "real_time_iteration" => "--rti".into(),
        "rate_hz" => "--rate".into(),
        "push.at_s" => "--push AT_S".into(),
        "push.velocity_change" => "--push VX,VY".into(),
        other => format!("--{}", other.replace('_', "-")),
    }
}

/// The address of `--live`, checked; `--live-layout` needs `--live`.
fn live_address(args: &MpcArgs) -> Result<Option<SocketAddr>, CliError> {
    if args.live_layout.is_some() && args.live.is_none() {
        return Err(CliError::Input(
            "--live-layout: the live view's layout needs --live".into(),
        ));
    }
    args.live
        .as_deref()
        .map(|text| {
            parse_live_address(text)
                .map_err(|why| CliError::Input(format!("--live = {text:?}: {why}")))
        })
        .transpose()
}

/// Starts the live server, writes its layout (`--live-layout`) and waits
/// for a viewer (or a stop signal).
fn start_live(
    args: &MpcArgs,
    address: SocketAddr,
    closed_loop: &ClosedLoop,
    interrupt: &sbcd_mcap::StopFlag,
) -> Result<LiveServer, CliError> {
    let scene = SceneConfig::from_problem(closed_loop.planner().problem());
    if let Some(path) = &args.live_layout {
        let mut text = serde_json::to_string_pretty(&live_layout(&scene))
            .map_err(|e| CliError::Other(e.to_string()))?;
        text.push('\n');
        sbcd_io::paths::write_atomically(path, text.as_bytes())
            .map_err(|e| CliError::Input(format!("--live-layout: {e}")))?;
    }
    let server = LiveServer::start(address, scene).map_err(|e| match e {
        McapLogError::Live { reason, .. } => CliError::Input(format!(
            "--live = {:?}: cannot serve there: {reason}",
            args.live.as_deref().unwrap_or_default()
        )),
        e => CliError::Other(e.to_string()),
    })?;
    err!(
        "live: serving {} (Foxglove: Open connection → Foxglove WebSocket{}); waiting for a viewer",
        server.url(),
        match &args.live_layout {
            Some(path) => format!(", layout {}", path.display()),
            None => String::new(),
        }
    );
    if server.wait_for_viewer(crate::live::VIEWER_SETTLE, || interrupt.is_stop_requested()) {
        err!("live: a viewer subscribed");
    }
    Ok(server)
}

/// The largest `--cold-terminal-rounds`.
const MAX_COLD_TERMINAL_ROUNDS: usize = 100;
/// The largest `--deadline-ms`: an hour.
const MAX_DEADLINE_MS: f64 = 3.6e6;

/// How long the run lasts, from `--replans` and `--duration`.
fn run_length(args: &MpcArgs) -> Result<RunLength, CliError> {
    let length = match (args.replans, args.duration) {
        (Some(_), Some(_)) => {
            return Err(CliError::Input(
                "--replans and --duration: give one of them".into(),
            ));
        }
        (Some(n), None) if n == 0 || n > MAX_REPLANS => {
            return Err(CliError::Input(format!(
                "--replans = {n}: must be between 1 and {MAX_REPLANS}"
            )));
        }
        (Some(n), None) => RunLength::Replans(n),
        (None, Some(s)) => RunLength::Duration(s),
        (None, None) => RunLength::Replans(24),
    };
    length
        .validate(args.rate.map_or(Schedule::OncePerInterval, Schedule::Rate))
        .map_err(|e| setting_error(&args.task, e))?;
    Ok(length)
}

/// The planner's settings from the flags.
fn planner_settings(args: &MpcArgs) -> Result<PlannerSettings, CliError> {
    if let Some(ms) = args.deadline_ms
        && !(ms.is_finite() && (1e-6..=MAX_DEADLINE_MS).contains(&ms))
    {
        return Err(CliError::Input(format!(
            "--deadline-ms = {ms}: must be finite, ≥ 1e-6 (a nanosecond) and at most {MAX_DEADLINE_MS} (an hour)"
        )));
    }
    if args.cold_terminal_rounds > MAX_COLD_TERMINAL_ROUNDS {
        return Err(CliError::Input(format!(
            "--cold-terminal-rounds = {}: must be at most {MAX_COLD_TERMINAL_ROUNDS}",
            args.cold_terminal_rounds
        )));
    }
    Ok(PlannerSettings {
        max_iterations: args.max_iter,
        deadline_s: args.deadline_ms.map(|ms| ms * 1e-3),
        cold_max_iterations: args.cold_max_iter,
        threads: args.threads,
        decrease_tolerance: args.decrease_tolerance,
        gap_tolerance: args.gap_tolerance,
        tail: match args.tail {
            TailArg::Periodic => TailGuess::Periodic,
            TailArg::Rollout => TailGuess::Rollout,
            TailArg::Reference => TailGuess::Reference,
        },
        forward_pass: args
            .forward_pass
            .map(|f| match f {
                ForwardArg::Nonlinear => ForwardPass::Nonlinear,
                ForwardArg::MultipleShooting => ForwardPass::MultipleShooting,
            })
            .or(PlannerSettings::default().forward_pass),
        retry_regularization: (!args.no_retry).then_some(args.retry_regularization),
        barrier: ReplanBarrier::chosen(
            args.barrier.map(|b| match b {
                BarrierArg::Warm => ReplanBarrierKind::Warm,
                BarrierArg::Schedule => ReplanBarrierKind::Schedule,
                BarrierArg::Fixed => ReplanBarrierKind::Fixed,
            }),
            args.rti,
            args.barrier_weight,
            args.barrier_threshold,
        )
        .map_err(|e| setting_error(&args.task, e))?,
        terminal: match args.terminal {
            TerminalArg::ValueFunction => TerminalCost::ValueFunction,
            TerminalArg::Tracking => TerminalCost::Tracking,
        },
        real_time_iteration: args.rti,
        cold_terminal_rounds: args.cold_terminal_rounds,
        chord_stopping_test: !args.no_chord_test,
        full_dual_step: !args.no_full_dual_step,
        reference_retry: !args.no_reference_retry,
        running_input_weight: args.running_input_weight,
        // 0 turns the test off; anything else is the planner's to check.
        disturbance_threshold: (args.disturbance_threshold != 0.0)
            .then_some(args.disturbance_threshold),
        interior_rows: args.interior_rows == Toggle::On,
    })
}

/// The loop's settings from the flags.
fn loop_settings(args: &MpcArgs) -> LoopSettings {
    LoopSettings {
        schedule: args.rate.map_or(Schedule::OncePerInterval, Schedule::Rate),
        push: args.push.map(|p| ScheduledPush {
            at_s: p.at_s,
            velocity_change: Vector3::new(p.velocity[0], p.velocity[1], 0.0),
        }),
        fall_margin: DEFAULT_FALL_MARGIN,
        fall_tilt: DEFAULT_FALL_TILT,
        record: args.mcap.is_some(),
    }
}

/// The planner and plant of the task, checked, with its definition.
fn build_loop(
    args: &MpcArgs,
    settings: PlannerSettings,
    loop_settings: LoopSettings,
) -> Result<(ClosedLoop, Vec<PathBuf>), CliError> {
    let loaded = load_problem(&args.task)?;
    let Some((task, robot)) = loaded.task else {
        return Err(CliError::Input(format!(
            "{}: format: sbcd mpc needs a task file (\"format\": \"sbcd-task/2\"): the planner extends the task's reference generator",
            args.task.display()
        )));
    };
    let bad_task =
        |e: &dyn std::fmt::Display| CliError::Input(format!("{}: {e}", args.task.display()));
    let definition = task.instantiate(&robot).map_err(|e| bad_task(&e))?;
    let reference = task.unbounded_reference(&robot).map_err(|e| bad_task(&e))?;
    let planner =
        Planner::new(definition, reference, settings).map_err(|e| setting_error(&args.task, e))?;
    let plant = Plant::of_problem(planner.problem().definition())
        .map_err(|e| setting_error(&args.task, e))?;
    let closed_loop =
        ClosedLoop::new(planner, plant, loop_settings).map_err(|e| setting_error(&args.task, e))?;
    Ok((closed_loop, loaded.inputs))
}

/// Runs `sbcd mpc`.
pub fn run(args: MpcArgs) -> Result<ExitCode, CliError> {
    let length = run_length(&args)?;
    let settings = planner_settings(&args)?;
    let loop_settings = loop_settings(&args);
    loop_settings
        .validate()
        .map_err(|e| setting_error(&args.task, e))?;
    let (mut closed_loop, inputs) = build_loop(&args, settings, loop_settings)?;
    let live_address = live_address(&args)?;
    let mcap_layout = args.mcap.as_deref().map(layout_path);
    let outputs: Vec<Output<'_>> = [
        (args.mcap.as_deref(), "--mcap"),
        (mcap_layout.as_deref(), "--mcap (its layout)"),
        (args.live_layout.as_deref(), "--live-layout"),
    ]
    .into_iter()
    .filter_map(|(path, flag)| path.map(|path| Output { flag, path }))
    .collect();
    if !outputs.is_empty() {
        let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
        check_outputs(&inputs, &outputs, args.force)?;
    }
    let definition = closed_loop.planner().problem().definition().clone();
    let t0 = definition.initial_state[point::TIME];
    let run_end = length.reference_end(
        closed_loop.planner().reference(),
        0,
        t0,
        loop_settings.schedule,
    );
    if let Some(p) = args.push
        && p.at_s >= run_end
    {
        return Err(CliError::Input(format!(
            "--push AT_S = {} s: after the run's end ({run_end:.2} s of reference time)",
            p.at_s
        )));
    }
    let scene = args
        .mcap
        .as_ref()
        .map(|_| SceneConfig::from_problem(closed_loop.planner().problem()));

    // SIGINT, SIGTERM and SIGHUP end the run after the tick in progress;
    // the log and the summary are still written.
    let interrupt = crate::signals::stop_flag();

    let mut live = match live_address {
        Some(address) => Some(start_live(&args, address, &closed_loop, &interrupt)?),
        None => None,
    };
    let cold = match live.as_mut() {
        Some(server) => closed_loop.planner_mut().solve_cold_with_observer(server),
        None => closed_loop.planner_mut().solve_cold(),
    }
    .map_err(|e| setting_error(&args.task, e))?;
    err!(
        "cold solve: {} after {} iterations in {:.3} ms (min constraint {:.3e}, max gap {:.2e})",
        cold.status.name(),
        cold.iterations,
        cold.solve_time_s * 1e3,
        cold.min_constraint,
        cold.max_gap
    );
    print_header();
    let mut count = 0;
    let on_tick = |tick: &Tick| {
        print_row(count, tick);
        count += 1;
    };
    let (ticks, stop) = if live.is_some() || args.real_time {
        crate::live::run(
            &mut closed_loop,
            length,
            live.as_mut(),
            args.real_time,
            || interrupt.is_stop_requested(),
            on_tick,
        )?
    } else {
        closed_loop
            .run(length, || interrupt.is_stop_requested(), on_tick)
            .map_err(|e| CliError::Other(format!("replan {}: {e}", count)))?
    };
    let interrupted = interrupt.is_stop_requested();
    if let Some(server) = live {
        let served = server
            .finish()
            .map_err(|e| CliError::Other(e.to_string()))?;
        err!(
            "live: served {} plans (skipped: {} while no viewer was subscribed, {} while the writer was busy, {} coming faster than one per {:.1} ms)",
            served.published,
            served.unwatched,
            served.skipped,
            served.throttled,
            sbcd_mcap::MIN_LIVE_PERIOD.as_secs_f64() * 1e3
        );
    }
    if let Some(stop) = stop {
        err!("replan {}: {stop}: stopping", ticks.len());
    }
    if interrupted {
        err!("interrupted after {} replans", ticks.len());
    }

    if let (Some(path), Some(mut scene)) = (&args.mcap, scene) {
        write_animation(
            path,
            args.force,
            &mut scene,
            &closed_loop,
            &args,
            &definition,
        )?;
    }

    let start_x = definition.initial_state[point::COM];
    let summary = LoopSummary::of(&ticks, start_x, closed_loop.state()[point::COM], stop);
    let max_violation = closed_loop
        .planner()
        .problem()
        .solver_settings()
        .barrier
        .max_violation;
    // Any early stop but a plan too short for the rate is a fall: a plan
    // whose duration is not positive or a diverged plant follows one.
    let fell = matches!(summary.stop, Some(Stop::Fell { .. }))
        || (summary
            .stop
            .is_some_and(|s| !matches!(s, Stop::PlanRanOut { .. }))
            && !interrupted);
    let outcome = match summary.stop {
        _ if fell => "FELL",
        Some(_) if !interrupted => "stopped",
        _ => "kept walking",
    };
    let push_pending = closed_loop.pending_push().is_some();
    if summary.replans == 0 {
        err!("0 replans; {outcome}");
    } else {
        err!(
            "{} replans: {} converged, median {} iterations (p99 {}), median latency {:.3} ms, p99 {:.3} ms, max {:.3} ms; {} phases finished; CoM height in [{:.4}, {:.4}] m (nominal {}); {}",
            summary.replans,
            summary.converged,
            summary.iterations.median,
            summary.iterations.p99,
            summary.latency_s.median * 1e3,
            summary.latency_s.p99 * 1e3,
            summary.latency_s.max * 1e3,
            summary.phases_finished,
            summary.com_height_range[0],
            summary.com_height_range[1],
            closed_loop.nominal_height(),
            outcome
        );
    }
    if args.json {
        let json = summary_json(
            &summary,
            &ticks,
            &cold,
            &closed_loop,
            args.push.map(|_| !push_pending),
            fell,
            interrupted,
            max_violation,
        );
        out!("{json}");
    }
    if push_pending && !fell {
        err!(
            "the push was not applied: the run ended at {:.3} s",
            closed_loop.time_s()
        );
    }
    let complete = summary.converged == summary.replans
        && summary.stop.is_none()
        && !push_pending
        && !interrupted;
    Ok(if complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}

fn print_header() {
    err!(
        "{:>5} {:>8} {:>8} {:>8} {:>8} {:>5} {:>10} {:>20} {:>11} {:>11} {:>9}",
        "r",
        "t [s]",
        "com x",
        "com y",
        "com z",
        "iter",
        "lat [ms]",
        "status",
        "min g plan",
        "min g x0",
        "max gap"
    );
}

fn print_row(r: usize, tick: &Tick) {
    let report = &tick.replan;
    err!(
        "{:>5} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>5} {:>10.3} {:>20} {:>11.3e} {:>11.3e} {:>9.2e}{}",
        r,
        tick.time_s,
        tick.com.x,
        tick.com.y,
        tick.com.z,
        report.iterations,
        report.latency_s * 1e3,
        report.status.name(),
        report.min_plan_constraint,
        report.min_measured_constraint,
        report.max_gap,
        match (tick.pushed, report.retried) {
            (true, true) if report.from_reference => "  pushed, retried from the reference",
            (false, true) if report.from_reference => "  retried from the reference",
            (true, true) => "  pushed, retried",
            (true, false) => "  pushed",
            (false, true) => "  retried",
            (false, false) => "",
        }
    );
}

/// Writes the executed motion as an MCAP animation.
fn write_animation(
    path: &Path,
    force: bool,
    scene: &mut SceneConfig,
    closed_loop: &ClosedLoop,
    args: &MpcArgs,
    definition: &sbcd_ocp::OcpDefinition,
) -> Result<(), CliError> {
    let recording = closed_loop.recording();
    if recording.inputs.is_empty() {
        err!("no motion to write to {}", path.display());
        return Ok(());
    }
    let mut summary = BTreeMap::new();
    summary.insert("task".into(), args.task.display().to_string());
    summary.insert("replans".into(), recording.inputs.len().to_string());
    summary.insert("horizon".into(), definition.contacts.len().to_string());
    if let Some(rate) = args.rate {
        summary.insert("rate_hz".into(), rate.to_string());
    }
    if let Some(p) = args.push {
        summary.insert(
            "push".into(),
            format!(
                "at {} s: ({}, {}) m/s",
                p.at_s, p.velocity[0], p.velocity[1]
            ),
        );
    }
    summary.insert("content".into(), "executed closed-loop trajectory".into());
    let info = LogInfo {
        problem_summary: summary,
        ..LogInfo::default()
    };
    scene.contacts.rows = recording.contacts.clone();
    let writer = AnimationWriter::create(path, force, scene.clone(), &info)?;
    let written = writer.write_plan(Rollout {
        states: &recording.states,
        inputs: &recording.inputs,
    })?;
    err!(
        "wrote {} ({} frames, {:.2} s)",
        written.path.display(),
        written.frames,
        written.duration_s
    );
    Ok(())
}

fn percentiles_json(p: &Percentiles) -> serde_json::Value {
    serde_json::json!({
        "median": finite_or_null(p.median),
        "p95": finite_or_null(p.p95),
        "p99": finite_or_null(p.p99),
        "max": finite_or_null(p.max),
    })
}

fn prediction_json(p: &PredictionError) -> serde_json::Value {
    serde_json::json!({
        "base_rad": p.base_rad,
        "com_m": p.com_m,
        "com_velocity": p.com_velocity,
        "angular_momentum": p.angular_momentum,
    })
}

/// The JSON summary of a run.
#[allow(clippy::too_many_arguments)]
fn summary_json(
    summary: &LoopSummary,
    ticks: &[Tick],
    cold: &ReplanReport,
    closed_loop: &ClosedLoop,
    push_applied: Option<bool>,
    fell: bool,
    interrupted: bool,
    max_violation: f64,
) -> serde_json::Value {
    let replans: Vec<_> = ticks
        .iter()
        .map(|t| {
            let r = &t.replan;
            serde_json::json!({
                "iterations": r.iterations,
                "latency_s": r.latency_s,
                "status": r.status.name(),
                "solve_time_s": r.solve_time_s,
                "time_s": t.time_s,
                "step_s": t.step_s,
                "com": [t.com.x, t.com.y, t.com.z],
                "min_constraint": finite_or_null(r.min_constraint),
                "min_plan_constraint": finite_or_null(r.min_plan_constraint),
                "min_measured_constraint": finite_or_null(r.min_measured_constraint),
                "max_gap": finite_or_null(r.max_gap),
                "dropped_intervals": r.dropped_intervals,
                "time_into_interval_s": r.time_into_interval_s,
                "phase_duration_s": finite_or_null(r.phase_duration_s),
                "pushed": t.pushed,
                "retried": r.retried,
                "from_reference": r.from_reference,
                "prediction_error": t.prediction.as_ref().map(prediction_json),
            })
        })
        .collect();
    serde_json::json!({
        "schedule": match closed_loop.settings().schedule {
            Schedule::OncePerInterval => serde_json::json!("once-per-interval"),
            Schedule::Rate(hz) => serde_json::json!({"rate_hz": hz}),
        },
        "interior_rows": closed_loop.planner().settings().interior_rows,
        "replans": replans,
        "median_iterations": finite_or_null(summary.iterations.median),
        "iterations": percentiles_json(&summary.iterations),
        "median_latency_s": finite_or_null(summary.latency_s.median),
        "max_latency_s": finite_or_null(summary.latency_s.max),
        "latency_s": percentiles_json(&summary.latency_s),
        "converged_replans": summary.converged,
        "retried_replans": summary.retried,
        "phases_finished": summary.phases_finished,
        "cold_solve": {
            "status": cold.status.name(),
            "iterations": cold.iterations,
            "solve_time_s": cold.solve_time_s,
        },
        "com_height_range": [
            finite_or_null(summary.com_height_range[0]),
            finite_or_null(summary.com_height_range[1]),
        ],
        "fell_at_s": match summary.stop {
            Some(Stop::Fell { at_s }) => serde_json::json!(at_s),
            _ => serde_json::Value::Null,
        },
        "stopped": summary.stop.map(|s| s.to_string()),
        "interrupted": interrupted,
        "push_applied": push_applied,
        "nominal_com_height": closed_loop.nominal_height(),
        "fell": fell,
        "min_constraint": finite_or_null(summary.min_constraint),
        "min_plan_constraint": finite_or_null(summary.min_plan_constraint),
        "min_measured_constraint": finite_or_null(summary.min_measured_constraint),
        // The plans are feasible when every row they can change holds to
        // the interior point's tolerance and every figure is finite (the
        // boxes at knot 0 hold the measured state, reported apart).
        "feasible": summary.feasible(max_violation),
        "max_gap": finite_or_null(summary.max_gap),
        "max_prediction_error": summary.max_prediction_error.as_ref().map(prediction_json),
        "max_iterations_after_push": summary.max_iterations_after_push,
        "distance_x": finite_or_null(summary.distance_x),
    })
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}
