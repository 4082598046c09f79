//! `sbcd mpc`: a closed-loop receding-horizon run on a task.
//!
//! The planner ([`sbcd_planner::Planner`]) solves the task's window
//! cold once, then, every interval, the plant
//! ([`sbcd_planner::plant::Plant`]: the SBCD ODE in its sum form by
//! 1 ms RK4, not the planner's closed form with 10 rotation sub-steps)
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
use sbcd_model::layout::{StateView, input, point};
use sbcd_planner::plant::{Plant, Push};
use sbcd_planner::{
    DEFAULT_RETRY_REGULARIZATION, Planner, PlannerError, PlannerSettings, ReplanReport, TailGuess,
};
use sbcd_solver::{ForwardPass, Rollout};

use crate::error::CliError;

/// A CoM height further than this from the reference height is a fall (m).
const FALL_MARGIN: f64 = 0.1;
/// Longest RK4 step of the plant (s).
const PLANT_STEP: f64 = 1e-3;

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

/// Arguments of `sbcd mpc`.
#[derive(Debug, Args)]
pub struct MpcArgs {
    /// A task file (`sbcd-task/1`): its horizon is the planner's window.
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
    /// Warm start of the intervals appended at the back of the window.
    #[arg(long, value_enum, default_value_t = TailArg::Periodic)]
    pub tail: TailArg,
    /// Forward pass of the warm replans (default: the problem's own).
    #[arg(long, value_enum)]
    pub forward_pass: Option<ForwardArg>,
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
            "{}: format: sbcd mpc needs a task file (\"format\": \"sbcd-task/1\"): the planner extends the task's reference generator",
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
        forward_pass: args.forward_pass.map(|f| match f {
            ForwardArg::Nonlinear => ForwardPass::Nonlinear,
            ForwardArg::MultipleShooting => ForwardPass::MultipleShooting,
        }),
        retry_regularization: (!args.no_retry).then_some(args.retry_regularization),
    };
    if let Some(ms) = args.deadline_ms
        && !(ms.is_finite() && ms > 0.0)
    {
        return Err(CliError::Input(format!(
            "--deadline-ms = {ms}: must be finite and > 0"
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
    let plant = Plant::new(
        definition.robot,
        definition.params.epsilon,
        definition.ends.len(),
        PLANT_STEP,
    )
    .map_err(|e| planner_error(&args.task, e))?;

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
        min_height = min_height.min(segment.min_com_height);
        max_height = max_height.max(segment.max_com_height);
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
    let fell = rows.len() < args.replans
        || !(min_height >= nominal_height - FALL_MARGIN
            && max_height <= nominal_height + FALL_MARGIN);
    let smallest = |of: fn(&ReplanReport) -> f64| {
        rows.iter()
            .map(|r| of(&r.report))
            .fold(f64::INFINITY, f64::min)
    };
    let min_constraint = smallest(|r| r.min_constraint);
    let min_plan_constraint = smallest(|r| r.min_plan_constraint);
    let min_measured_constraint = smallest(|r| r.min_measured_constraint);
    let max_gap = rows.iter().map(|r| r.report.max_gap).fold(0.0, f64::max);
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
            "com_height_range": [min_height, max_height],
            "nominal_com_height": nominal_height,
            "fell": fell,
            "min_constraint": finite_or_null(min_constraint),
            "min_plan_constraint": finite_or_null(min_plan_constraint),
            "min_measured_constraint": finite_or_null(min_measured_constraint),
            // The plans are feasible when every row they can change is:
            // the boxes at knot 0 hold the measured state (reported apart).
            "feasible": min_plan_constraint >= 0.0,
            "max_gap": max_gap,
            "max_iterations_after_push": max_iterations_after_push,
            "distance_x": x[point::COM] - start_x,
        });
        println!("{summary}");
    }
    Ok(if converged == rows.len() && !fell {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}

fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}
