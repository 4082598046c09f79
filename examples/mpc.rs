//! Closed-loop walking through the library API: a receding-horizon planner
//! (the seed's walk, N = 24, warm-started every interval) drives a simulated
//! robot (the SBCD ODE by 1 ms RK4), which is pushed sideways by 0.3 m/s
//! after 6 s. Prints one line per replan.
//!
//! `cargo run --release --example mpc [REPLANS]`

use nalgebra::{DVector, Vector3};
use sbcd::io::task::{RobotFile, Task};
use sbcd::model::layout::{StateView, input};
use sbcd::planner::plant::{Plant, Push};
use sbcd::planner::{Planner, PlannerSettings};

fn main() {
    let replans: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("REPLANS must be a number"))
        .unwrap_or(24);
    let (task, robot) = (Task::seed_walk(12), RobotFile::seed_biped());
    // The defaults: warm interior-point replans with the previous plan's
    // value function as terminal cost, up to 200 iterations, the periodic
    // tail, one retry of a failed replan with the whole barrier schedule.
    let settings = PlannerSettings::default();
    let definition = task.instantiate(&robot).expect("valid task");
    let reference = task.unbounded_reference(&robot).expect("valid gait");
    let mut planner = Planner::new(definition, reference, settings).expect("valid planner");
    let cold = planner.solve_cold().expect("valid start");
    println!(
        "cold solve: {} after {} iterations, {:.1} ms",
        cold.status,
        cold.iterations,
        cold.latency_s * 1e3
    );

    let definition = planner.problem().definition();
    let plant =
        Plant::new(definition.robot, definition.params.epsilon, 2, 1e-3).expect("valid robot");
    let push = (6.0, Vector3::new(0.0, 0.3, 0.0));
    let mut x = definition.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let mut u = DVector::zeros(planner.input_now().len());
    println!(
        "{:>3} {:>7} {:>7} {:>7} {:>7} {:>5} {:>9} {:>8} {:>10}",
        "r", "t [s]", "com x", "com y", "com z", "iter", "lat [ms]", "status", "min g"
    );
    let mut pushed = false;
    for r in 0..replans {
        u.copy_from(planner.input_now());
        let (t, tau) = (StateView::new(x.as_slice()).time(), u[input::DURATION]);
        // A push cuts the interval short and triggers an immediate replan.
        let kick = (!pushed && push.0 >= t && push.0 < t + tau).then_some(Push {
            at: push.0 - t,
            velocity_change: push.1,
        });
        if let Some(k) = kick {
            u[input::DURATION] = k.at;
            pushed = true;
        }
        plant.simulate_interval(x.as_slice(), u.as_slice(), kick, next.as_mut_slice());
        x.copy_from(&next);
        let report = match planner.replan(x.as_slice(), u[input::DURATION]) {
            Ok(report) => report,
            Err(e) => {
                println!("stopping: {e}");
                break;
            }
        };
        let s = StateView::new(x.as_slice());
        println!(
            "{:>3} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>5} {:>9.3} {:>8} {:>10.3e}{}",
            r,
            s.time(),
            s.com().x,
            s.com().y,
            s.com().z,
            report.iterations,
            report.latency_s * 1e3,
            report.status.name(),
            report.min_constraint,
            if kick.is_some() { "  <- pushed" } else { "" }
        );
    }
}
