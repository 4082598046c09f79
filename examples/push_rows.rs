//! What the replan after a lateral push violates: runs the walk's closed
//! loop at 50 Hz (`sbcd mpc TASK --rate 50 --max-iter 200 --push
//! AT,0,VY`), and for the pushed tick and `AFTER` ticks after it prints
//! the measured state's capture point against the outer CoP edge on the
//! push's side (the linear inverted pendulum, `ξ = y + v_y/ω`,
//! `ω = √(g/z)`; the feet's `cop_y` as the robot file gives them), then
//! each solve's worst violated row blocks (knot, block name, smallest
//! row) at its first and the tick's last iterate, with the durations
//! `τ_0 … τ_3` and a trace of the iterations.
//!
//! `cargo run --release --example push_rows -- AT VY [on|off] [AFTER]`
//! (the task: `$TASK`, default `data/tasks/walk.json`; docs/design.md,
//! "What the knots do not see after a push", gives the findings).

use nalgebra::{DVector, Vector3};
use sbcd::io::load::load_problem;
use sbcd::model::layout::point;
use sbcd::planner::closed_loop::{ClosedLoop, LoopSettings, Schedule, ScheduledPush};
use sbcd::planner::plant::Plant;
use sbcd::planner::{Planner, PlannerSettings};
use sbcd::solver::{IterationInfo, ObserverAction, Problem, Rollout};
use std::path::PathBuf;

/// An iterate: states and inputs.
type Iterate = (Vec<DVector<f64>>, Vec<DVector<f64>>);

/// Violated row blocks printed per iterate.
const WORST_BLOCKS: usize = 8;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let number = |i: usize, name: &str| -> f64 {
        args.get(i)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{name} must be a number"))
    };
    let (at_s, vy) = (number(1, "AT"), number(2, "VY"));
    let rows = args.get(3).is_none_or(|s| s == "on");
    let after = args.get(4).map_or(0, |_| number(4, "AFTER") as usize);
    let task_file = PathBuf::from(std::env::var("TASK").unwrap_or("data/tasks/walk.json".into()));
    let loaded = load_problem(&task_file).expect("a valid task file");
    let (task, robot) = loaded.task.expect("a task file (sbcd-task/2)");
    let definition = task.instantiate(&robot).expect("valid task");
    let reference = task.unbounded_reference(&robot).expect("valid gait");
    let settings = PlannerSettings {
        max_iterations: 200,
        interior_rows: rows,
        ..PlannerSettings::default()
    };
    let mut planner = Planner::new(definition, reference, settings).expect("valid planner");
    planner.solve_cold().expect("valid start");
    let plant = Plant::of_problem(planner.problem().definition()).expect("valid robot");
    let loop_settings = LoopSettings {
        schedule: Schedule::Rate(50.0),
        push: Some(ScheduledPush {
            at_s,
            velocity_change: Vector3::new(0.0, vy, 0.0),
        }),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, loop_settings).expect("valid loop");
    let period = 1.0 / 50.0;
    let mut printed = None;
    loop {
        let watch = printed.is_some() || closed_loop.time_s() + period >= at_s;
        let (mut starts, mut last, mut trace) = (Vec::new(), None, Vec::new());
        let mut observer = |info: &IterationInfo, r: Rollout<'_>| {
            if watch {
                let iterate: Iterate = (r.states.to_vec(), r.inputs.to_vec());
                if info.iteration == 0 {
                    starts.push(iterate.clone());
                }
                last = Some(iterate);
                trace.push(*info);
            }
            ObserverAction::Continue
        };
        let tick = match closed_loop
            .tick_with_observer(&mut observer)
            .expect("valid replan")
        {
            Ok(tick) => tick,
            Err(stop) => {
                println!("stopped: {stop}");
                break;
            }
        };
        if tick.pushed {
            printed = Some(0);
            let sides: Vec<[f64; 2]> = robot.ends.iter().map(|e| e.cop_y).collect();
            capture_margin(&starts[0].0[0], vy, &sides, robot.gravity);
        }
        let Some(count) = printed.as_mut() else {
            continue;
        };
        println!(
            "tick t = {:.3} s{}: {} iterations, {}",
            tick.time_s,
            if tick.pushed { " (pushed)" } else { "" },
            tick.replan.iterations,
            tick.replan.status.name()
        );
        for (i, iterate) in starts.iter().enumerate() {
            violations(
                closed_loop.planner(),
                iterate,
                &format!("start of solve {i}"),
            );
        }
        if let Some(iterate) = &last {
            violations(closed_loop.planner(), iterate, "last iterate");
        }
        for t in trace.iter().filter(|t| t.iteration % 50 == 0) {
            println!(
                "  iteration {:>4}: J {:.4e}, w {:.2e}, min g {:+.2e}, step {:.2e}, max gap {:.1e}",
                t.iteration, t.cost, t.barrier_weight, t.min_constraint, t.step, t.max_gap
            );
        }
        *count += 1;
        if *count > after {
            break;
        }
    }
}

/// The capture point `ξ_y` of state `x` against the outer CoP edge of the
/// foot on the push's side (end 0 for `vy < 0`, end 1 for `vy > 0`).
fn capture_margin(x: &DVector<f64>, vy: f64, cop_y: &[[f64; 2]], gravity: f64) {
    let (y, z) = (x[point::COM + 1], x[point::COM + 2]);
    let v = x[point::COM_VELOCITY + 1];
    let omega = (gravity / z).sqrt();
    let xi = y + v / omega;
    let end = usize::from(vy > 0.0);
    let foot = x[point::ENDS + point::PER_END * end + point::END_POSITION + 1];
    let margin = if vy < 0.0 {
        xi - (foot + cop_y[end][0])
    } else {
        foot + cop_y[end][1] - xi
    };
    println!(
        "measured: CoM y {y:+.4} m, v_y {v:+.4} m/s, z {z:.4} m; capture point {xi:+.4} m; \
         foot {end} at y {foot:+.4} m: margin to its outer CoP edge {:+.1} cm",
        margin * 100.0
    );
}

/// Prints the worst violated row blocks of `iterate` and its first durations.
fn violations(planner: &Planner, iterate: &Iterate, label: &str) {
    let problem = planner.problem();
    let blocks = problem.constraint_context().row_layout().blocks();
    let mut worst = Vec::new();
    let no_input = DVector::zeros(problem.input_size());
    for k in 0..=problem.horizon() {
        let rows = problem.num_constraints(k);
        let mut data = problem.create_knot_data(k);
        let mut g = DVector::zeros(rows);
        let u = iterate.1.get(k).unwrap_or(&no_input);
        problem.constraints(k, &iterate.0[k], u, &mut data, &mut g);
        for b in blocks.iter().filter(|b| b.first + b.count <= rows) {
            let least = g.rows(b.first, b.count).min();
            if least < 0.0 {
                worst.push((least, k, b.name.as_str()));
            }
        }
    }
    worst.sort_by(|a, b| a.0.total_cmp(&b.0));
    let tau: Vec<String> = iterate
        .1
        .iter()
        .take(4)
        .map(|u| format!("{:.3}", u[0]))
        .collect();
    println!(
        "  {label}: {} violated blocks; τ_0..3 = {} s",
        worst.len(),
        tau.join(", ")
    );
    for (least, k, name) in worst.iter().take(WORST_BLOCKS) {
        println!("    knot {k:>2} {name:<26} {least:+.3e}");
    }
}
