//! Closed-loop walking through the library API: a receding-horizon planner
//! (the seed's walk, N = 24) replans at a controller's 50 Hz, inside the
//! phases, and drives a simulated robot (the SBCD ODE by RK4), which
//! is pushed sideways by 0.3 m/s at 6 s and seen at the next tick. Prints
//! one line every 10 replans and the run's summary.
//!
//! `cargo run --release --example mpc [SECONDS]`

use nalgebra::Vector3;
use sbcd::io::task::{RobotFile, Task};
use sbcd::model::layout::point;
use sbcd::planner::closed_loop::{
    ClosedLoop, LoopSettings, LoopSummary, RunLength, Schedule, ScheduledPush,
};
use sbcd::planner::plant::Plant;
use sbcd::planner::{Planner, PlannerSettings};

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("SECONDS must be a number"))
        .unwrap_or(10.0);
    let (task, robot) = (Task::seed_walk(12), RobotFile::seed_biped());
    let definition = task.instantiate(&robot).expect("valid task");
    let reference = task.unbounded_reference(&robot).expect("valid gait");
    // The defaults: warm interior-point replans, the previous plan's value
    // function as terminal cost, retries of a failed replan.
    let mut planner =
        Planner::new(definition, reference, PlannerSettings::default()).expect("valid planner");
    let cold = planner.solve_cold().expect("valid start");
    println!(
        "cold solve: {} after {} iterations, {:.1} ms",
        cold.status,
        cold.iterations,
        cold.latency_s * 1e3
    );
    let plant = Plant::of_problem(planner.problem().definition()).expect("valid robot");
    let start_x = planner.problem().definition().initial_state[point::COM];
    let settings = LoopSettings {
        schedule: Schedule::Rate(50.0),
        push: Some(ScheduledPush {
            at_s: 6.0,
            velocity_change: Vector3::new(0.0, 0.3, 0.0),
        }),
        ..LoopSettings::default()
    };
    let mut closed_loop = ClosedLoop::new(planner, plant, settings).expect("valid loop");
    println!(
        "{:>5} {:>7} {:>7} {:>7} {:>7} {:>5} {:>9} {:>10} {:>7}",
        "r", "t [s]", "com x", "com y", "com z", "iter", "lat [ms]", "status", "phases"
    );
    let mut r = 0;
    let (ticks, stop) = closed_loop
        .run(
            RunLength::Duration(seconds),
            || false,
            |tick| {
                if r % 10 == 0 || tick.pushed {
                    println!(
                        "{:>5} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>5} {:>9.3} {:>10} {:>7}{}",
                        r,
                        tick.time_s,
                        tick.com.x,
                        tick.com.y,
                        tick.com.z,
                        tick.replan.iterations,
                        tick.replan.latency_s * 1e3,
                        tick.replan.status.name(),
                        tick.phases_finished,
                        if tick.pushed { "  <- pushed" } else { "" }
                    );
                }
                r += 1;
            },
        )
        .expect("valid replans");
    let end_x = closed_loop.state()[point::COM];
    let summary = LoopSummary::of(&ticks, start_x, end_x, stop);
    println!(
        "{} replans, {} converged; iterations median {}, p99 {}; latency median {:.2} ms; {} phases; {:.2} m walked{}",
        summary.replans,
        summary.converged,
        summary.iterations.median,
        summary.iterations.p99,
        summary.latency_s.median * 1e3,
        summary.phases_finished,
        summary.distance_x,
        stop.map_or(String::new(), |s| format!("; stopped: {s}"))
    );
}
