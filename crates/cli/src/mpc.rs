//! `sbcd mpc`: a closed-loop receding-horizon run on a task.
//!
//! The planner ([`sbcd_planner::Planner`]) solves the task's window
//! cold once, then, every interval, the plant
//! ([`sbcd_planner::plant::Plant`]: the SBCD ODE in its sum form by
//! 1 ms RK4, not the planner's closed form with its rotation sub-steps)
//! applies the plan's first input `u_0` for its optimised duration `τ_0`,
//! and the planner replans from the simulated state, warm-started from its
//! shifted plan. An optional push (a sudden CoM velocity change at a given
//! time) cuts its interval short: the planner replans at once from the
//! pushed state (an event-triggered replan; the interval's remainder is
//! re-optimised, not run open loop). The robot counts as fallen if its CoM height ever leaves
//! the reference height by more than 10 cm.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use nalgebra::{DVector, Vector3};
use sbcd_io::task::{Task, is_task};
use sbcd_mcap::{AnimationWriter, LogInfo, McapLogError, SceneConfig};
use sbcd_model::layout::tangent;
use sbcd_model::layout::{StateView, input, point};
use sbcd_planner::plant::{Plant, Push};
use sbcd_planner::{
    DEFAULT_RETRY_REGULARIZATION, Planner, PlannerError, PlannerSettings, ReplanBarrier,
    ReplanReport, TailGuess, TerminalCost,
};
use sbcd_solver::{ForwardPass, Problem, Rollout};

use crate::error::CliError;

/// A CoM height further than this from the reference height is a fall (m).
const FALL_MARGIN: f64 = 0.1;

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
    /// Number of warm replans (one per interval).
    #[arg(long, default_value_t = 24)]
    pub replans: usize,
    /// Push the robot: at trajectory time AT_S add (VX, VY) m/s to its CoM velocity.
    #[arg(long, value_name = "AT_S,VX,VY", value_parser = parse_push, allow_hyphen_values = true)]
    pub push: Option<PushArg>,
    /// Wall-clock budget of each warm replan's solve (ms, > 0).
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
    /// Weight of `--barrier fixed`.
    #[arg(long, default_value_t = ReplanBarrier::DEFAULT_FIXED_WEIGHT, allow_hyphen_values = true)]
    pub barrier_weight: f64,
    /// Threshold of `--barrier fixed` (default: the weight / 100).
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
    /// Re-solves of the cold window with its own value function as terminal cost.
    #[arg(long, default_value_t = PlannerSettings::default().cold_terminal_rounds)]
    pub cold_terminal_rounds: usize,
    /// Write an MCAP animation of the executed closed-loop trajectory.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Overwrite an existing log file.
    #[arg(long)]
    pub force: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn log_error(error: McapLogError) -> CliError {
    match error {
        McapLogError::FileExists { .. }
        | McapLogError::IsADirectory { .. }
        | McapLogError::FolderMissing { .. }
        | McapLogError::InvalidScene { .. } => CliError::Input(error.to_string()),
        _ => CliError::Other(error.to_string()),
    }
}

fn planner_error(task: &std::path::Path, error: PlannerError) -> CliError {
    CliError::Input(format!("{}: {error}", task.display()))
}

/// One replan's line of the JSON output.
struct ReplanRow {
    report: ReplanReport,
    time_s: f64,
    com: Vector3<f64>,
    pushed: bool,
    prediction: Option<PredictionError>,
}

/// How far the plant's state at the end of an interval is from the
/// planner's model, `f(x, u)` from the same state and input (tangent norms).
#[derive(Debug, Clone, Copy)]
struct PredictionError {
    /// Base orientation, `‖Log(q_plant q_model⁻¹)‖` (rad).
    base_rad: f64,
    /// CoM position (m).
    com_m: f64,
    /// CoM velocity (m/s).
    com_velocity: f64,
    /// Angular momentum (kg m²/s).
    angular_momentum: f64,
}

impl PredictionError {
    fn of(tangent_error: &DVector<f64>) -> Self {
        let norm = |at: usize| tangent_error.fixed_rows::<3>(at).norm();
        Self {
            base_rad: norm(tangent::BASE),
            com_m: norm(tangent::COM),
            com_velocity: norm(tangent::COM_VELOCITY),
            angular_momentum: norm(tangent::ANGULAR_MOMENTUM),
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "base_rad": self.base_rad,
            "com_m": self.com_m,
            "com_velocity": self.com_velocity,
            "angular_momentum": self.angular_momentum,
        })
    }
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Runs `sbcd mpc`.
pub fn run(args: MpcArgs) -> Result<ExitCode, CliError> {
    let text = sbcd_io::files::read_text(&args.task)?;
    if !is_task(&text) {
        return Err(CliError::Input(format!(
            "{}: format: sbcd mpc needs a task file (\"format\": \"sbcd-task/2\"): the planner extends the task's reference generator",
            args.task.display()
        )));
    }
    if args.replans == 0 {
        return Err(CliError::Input("--replans = 0: must be at least 1".into()));
    }
    let (task, robot) = Task::load(&args.task)?;
    let settings = PlannerSettings {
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
        barrier: match args.barrier {
            None => ReplanBarrier::default_for(args.rti),
            Some(BarrierArg::Warm) => ReplanBarrier::WarmInteriorPoint,
            Some(BarrierArg::Schedule) => ReplanBarrier::Schedule,
            Some(BarrierArg::Fixed) => {
                ReplanBarrier::fixed(args.barrier_weight, args.barrier_threshold)
            }
        },
        terminal: match args.terminal {
            TerminalArg::ValueFunction => TerminalCost::ValueFunction,
            TerminalArg::Tracking => TerminalCost::Tracking,
        },
        real_time_iteration: args.rti,
        cold_terminal_rounds: args.cold_terminal_rounds,
        chord_stopping_test: !args.no_chord_test,
        full_dual_step: !args.no_full_dual_step,
        reference_retry: !args.no_reference_retry,
    };
    if let Some(ms) = args.deadline_ms
        && !(ms.is_finite() && ms >= 1e-6)
    {
        return Err(CliError::Input(format!(
            "--deadline-ms = {ms}: must be finite and ≥ 1e-6 (a nanosecond)"
        )));
    }
    let bad_task =
        |e: &dyn std::fmt::Display| CliError::Input(format!("{}: {e}", args.task.display()));
    let definition = task.instantiate(&robot).map_err(|e| bad_task(&e))?;
    let reference = task.unbounded_reference(&robot).map_err(|e| bad_task(&e))?;
    let mut planner = Planner::new(definition, reference, settings).map_err(|e| match e {
        PlannerError::InvalidSetting {
            field,
            value,
            requirement,
        } => CliError::Input(format!("{field} = {value}: {requirement}")),
        e => planner_error(&args.task, e),
    })?;
    let definition = planner.problem().definition().clone();
    let plant = Plant::of_problem(&definition).map_err(|e| planner_error(&args.task, e))?;
    if let Some(p) = args.push {
        let end = reference_run_time(&planner, args.replans);
        if p.at_s >= end {
            return Err(CliError::Input(format!(
                "--push AT_S = {} s: after the run's end ({end:.2} s of reference time for {} replans)",
                p.at_s, args.replans
            )));
        }
    }

    // Open the log before running so that a bad path fails fast.
    let animation = match &args.mcap {
        Some(path) => {
            let mut summary = BTreeMap::new();
            summary.insert("task".into(), args.task.display().to_string());
            summary.insert("replans".into(), args.replans.to_string());
            summary.insert("horizon".into(), definition.contacts.len().to_string());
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
            // The scene's contacts are replaced by the executed ones at the end.
            let scene = SceneConfig::from_problem(planner.problem());
            Some((path.clone(), info, scene))
        }
        None => None,
    };
    if let Some((path, _, _)) = &animation {
        sbcd_mcap::check_output_path(path, args.force).map_err(log_error)?;
    }

    let cold = planner
        .solve_cold()
        .map_err(|e| planner_error(&args.task, e))?;
    eprintln!(
        "cold solve: {} after {} iterations in {:.3} ms (min constraint {:.3e}, max gap {:.2e})",
        cold.status.name(),
        cold.iterations,
        cold.solve_time_s * 1e3,
        cold.min_constraint,
        cold.max_gap
    );
    eprintln!(
        "{:>4} {:>8} {:>8} {:>8} {:>8} {:>5} {:>10} {:>20} {:>11} {:>11} {:>9}",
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

    let nominal_height = planner.reference().com_height();
    let mut x = definition.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let mut executed_states = vec![x.clone()];
    let mut executed_inputs = Vec::with_capacity(args.replans);
    let mut executed_contacts = Vec::with_capacity(args.replans);
    let mut rows = Vec::with_capacity(args.replans);
    let (mut min_height, mut max_height) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut pending_push = args.push;
    let mut fell_at = None;
    let mut model_next = DVector::zeros(x.len());
    let mut model_data = planner.problem().create_knot_data(0);
    let mut tangent_error = DVector::zeros(planner.problem().tangent_size());
    for r in 0..args.replans {
        let u = planner.input_now().clone();
        let t = StateView::new(x.as_slice()).time();
        let tau = u[input::DURATION];
        // A plan far outside its limits (after a fall) can ask for a
        // duration the plant cannot run: stop the run and report it.
        if !(tau.is_finite() && tau > 0.0) {
            eprintln!("replan {r}: the plan's first duration is {tau} s, not positive: stopping");
            break;
        }
        let push = pending_push.and_then(|p| {
            (p.at_s >= t && p.at_s < t + tau).then(|| Push {
                at: p.at_s - t,
                velocity_change: Vector3::new(p.velocity[0], p.velocity[1], 0.0),
            })
        });
        executed_contacts.push(planner.contacts().rows[0].clone());
        // A push ends the interval early: the plant runs up to it, the
        // velocity jumps, and the planner replans at once from there (the
        // interval's remainder is re-planned, not run open loop).
        let mut applied = u.clone();
        if let Some(p) = push {
            applied[input::DURATION] = p.at;
            pending_push = None;
        }
        let segment =
            plant.simulate_interval(x.as_slice(), applied.as_slice(), push, next.as_mut_slice());
        // The robot falls when its CoM leaves the band around the nominal
        // height: the run stops, and its height range is the one before.
        if !(segment.min_com_height >= nominal_height - FALL_MARGIN
            && segment.max_com_height <= nominal_height + FALL_MARGIN)
        {
            eprintln!(
                "replan {r}: the CoM height left [{:.3}, {:.3}] m during the interval from {t:.3} s: fell, stopping",
                nominal_height - FALL_MARGIN,
                nominal_height + FALL_MARGIN
            );
            fell_at = Some(t);
            break;
        }
        min_height = min_height.min(segment.min_com_height);
        max_height = max_height.max(segment.max_com_height);
        // The model's prediction over the same interval (full intervals only).
        let prediction = push.is_none().then(|| {
            let problem = planner.problem();
            problem.step(0, &x, &u, &mut model_data, &mut model_next);
            problem.difference(&model_next, &next, &mut tangent_error);
            PredictionError::of(&tangent_error)
        });
        x.copy_from(&next);
        let elapsed = applied[input::DURATION];
        executed_inputs.push(applied);
        executed_states.push(x.clone());
        let report = match planner.replan(x.as_slice(), elapsed) {
            Ok(report) => report,
            // The plant diverged (non-finite state): stop the run, report it.
            Err(PlannerError::NonFiniteState { entry, value }) => {
                eprintln!(
                    "replan {r}: the simulated state is not finite (entry {entry} = {value}): stopping"
                );
                break;
            }
            Err(e) => return Err(CliError::Other(format!("replan {r}: {e}"))),
        };
        let s = StateView::new(x.as_slice());
        eprintln!(
            "{:>4} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>5} {:>10.3} {:>20} {:>11.3e} {:>11.3e} {:>9.2e}{}",
            r,
            s.time(),
            s.com().x,
            s.com().y,
            s.com().z,
            report.iterations,
            report.latency_s * 1e3,
            report.status.name(),
            report.min_plan_constraint,
            report.min_measured_constraint,
            report.max_gap,
            match (push.is_some(), report.retried) {
                (true, true) if report.from_reference => "  pushed, retried from the reference",
                (false, true) if report.from_reference => "  retried from the reference",
                (true, true) => "  pushed, retried",
                (true, false) => "  pushed",
                (false, true) => "  retried",
                (false, false) => "",
            }
        );
        rows.push(ReplanRow {
            report,
            time_s: s.time(),
            com: s.com(),
            pushed: push.is_some(),
            prediction,
        });
    }

    if let Some((path, info, mut scene)) = animation {
        scene.contacts.rows = executed_contacts[..executed_inputs.len()].to_vec();
        let writer = AnimationWriter::create(&path, args.force, scene, &info).map_err(log_error)?;
        let summary = writer
            .write_plan(Rollout {
                states: &executed_states,
                inputs: &executed_inputs,
            })
            .map_err(log_error)?;
        eprintln!(
            "wrote {} ({} frames, {:.2} s)",
            summary.path.display(),
            summary.frames,
            summary.duration_s
        );
    }

    let mut iterations: Vec<f64> = rows.iter().map(|r| r.report.iterations as f64).collect();
    let mut latencies: Vec<f64> = rows.iter().map(|r| r.report.latency_s).collect();
    let max_latency = latencies.iter().copied().fold(0.0, f64::max);
    let median_iterations = median(&mut iterations);
    let median_latency = median(&mut latencies);
    let converged = rows
        .iter()
        .filter(|r| r.report.status.is_converged())
        .count();
    let fell = fell_at.is_some() || rows.len() < args.replans;
    let smallest = |of: fn(&ReplanReport) -> f64| {
        rows.iter()
            .map(|r| of(&r.report))
            .fold(f64::INFINITY, f64::min)
    };
    let min_constraint = smallest(|r| r.min_constraint);
    let min_plan_constraint = smallest(|r| r.min_plan_constraint);
    let min_measured_constraint = smallest(|r| r.min_measured_constraint);
    let max_gap = rows.iter().map(|r| r.report.max_gap).fold(0.0, f64::max);
    let max_prediction = rows
        .iter()
        .filter_map(|r| r.prediction)
        .reduce(|a, b| PredictionError {
            base_rad: a.base_rad.max(b.base_rad),
            com_m: a.com_m.max(b.com_m),
            com_velocity: a.com_velocity.max(b.com_velocity),
            angular_momentum: a.angular_momentum.max(b.angular_momentum),
        });
    let push_index = rows.iter().position(|r| r.pushed);
    let max_iterations_after_push = push_index.map(|i| {
        rows[i..]
            .iter()
            .map(|r| r.report.iterations)
            .max()
            .unwrap_or(0)
    });
    let start_x = definition.initial_state[point::COM];
    eprintln!(
        "{} replans: {converged} converged, median {median_iterations} iterations, median latency {:.3} ms, max {:.3} ms; CoM height in [{min_height:.4}, {max_height:.4}] m (nominal {nominal_height}); {}",
        rows.len(),
        median_latency * 1e3,
        max_latency * 1e3,
        if fell { "FELL" } else { "kept walking" }
    );

    if args.json {
        let replans: Vec<_> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "iterations": r.report.iterations,
                    "latency_s": r.report.latency_s,
                    "status": r.report.status.name(),
                    "solve_time_s": r.report.solve_time_s,
                    "time_s": r.time_s,
                    "com": [r.com.x, r.com.y, r.com.z],
                    "min_constraint": finite_or_null(r.report.min_constraint),
                    "min_plan_constraint": finite_or_null(r.report.min_plan_constraint),
                    "min_measured_constraint": finite_or_null(r.report.min_measured_constraint),
                    "max_gap": r.report.max_gap,
                    "dropped_intervals": r.report.dropped_intervals,
                    "pushed": r.pushed,
                    "retried": r.report.retried,
                    "from_reference": r.report.from_reference,
                    "prediction_error": r.prediction.map(|p| p.json()),
                })
            })
            .collect();
        let summary = serde_json::json!({
            "replans": replans,
            "median_iterations": median_iterations,
            "max_latency_s": max_latency,
            "median_latency_s": median_latency,
            "converged_replans": converged,
            "retried_replans": rows.iter().filter(|r| r.report.retried).count(),
            "cold_solve": {
                "status": cold.status.name(),
                "iterations": cold.iterations,
                "solve_time_s": cold.solve_time_s,
            },
            "com_height_range": [finite_or_null(min_height), finite_or_null(max_height)],
            "fell_at_s": fell_at,
            "push_applied": args.push.map(|_| pending_push.is_none()),
            "nominal_com_height": nominal_height,
            "fell": fell,
            "min_constraint": finite_or_null(min_constraint),
            "min_plan_constraint": finite_or_null(min_plan_constraint),
            "min_measured_constraint": finite_or_null(min_measured_constraint),
            // The plans are feasible when every row they can change is, to
            // the interior point's tolerance (its active rows end within
            // `max_violation` of 0): the boxes at knot 0 hold the measured
            // state (reported apart).
            "feasible": min_plan_constraint >= -planner.problem().solver_settings().barrier.max_violation,
            "max_gap": max_gap,
            "max_prediction_error": max_prediction.map(|p| p.json()),
            "max_iterations_after_push": max_iterations_after_push,
            "distance_x": x[point::COM] - start_x,
        });
        println!("{summary}");
    }
    if let Some(p) = pending_push
        && !fell
    {
        eprintln!(
            "the push at {} s was not applied: the run ended at {:.3} s",
            p.at_s,
            StateView::new(x.as_slice()).time()
        );
    }
    Ok(
        if converged == rows.len() && !fell && pending_push.is_none() {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(3)
        },
    )
}

/// The reference's time after `replans` intervals: how long the run lasts
/// if the plans keep the reference durations.
fn reference_run_time(planner: &Planner, replans: usize) -> f64 {
    let mut u = vec![0.0; planner.problem().layout().nu()];
    let start = StateView::new(planner.problem().definition().initial_state.as_slice()).time();
    start
        + (0..replans)
            .map(|k| {
                planner.reference().write_input(k, &mut u);
                u[input::DURATION]
            })
            .sum::<f64>()
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}
