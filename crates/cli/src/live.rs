//! `sbcd mpc --live` and `--real-time`: [`ClosedLoop::run_with_observer`]
//! with each replan's plan handed to a [`LiveServer`] (which also observes
//! the solves) and, in real time, each tick's outcome handed on no earlier
//! than its trajectory time on the wall clock.

use std::cell::RefCell;
use std::time::{Duration, Instant};

use sbcd_mcap::LiveServer;
use sbcd_planner::closed_loop::{ClosedLoop, RunLength, Stop, Tick};
use sbcd_solver::{NoObserver, Observer, Rollout};

use crate::error::CliError;

/// What a viewer gets to subscribe to all its panels' topics before the
/// run starts.
pub const VIEWER_SETTLE: Duration = Duration::from_millis(500);

/// Runs ticks for `length`, or until `interrupted` says so or the run
/// stops, like [`ClosedLoop::run`]; serves each plan on `live` and, with
/// `real_time`, hands each tick on once the wall clock has reached the
/// trajectory time it ends at.
pub fn run(
    closed_loop: &mut ClosedLoop,
    length: RunLength,
    live: Option<&mut LiveServer>,
    real_time: bool,
    interrupted: impl FnMut() -> bool,
    on_tick: impl FnMut(&Tick),
) -> Result<(Vec<Tick>, Option<Stop>), CliError> {
    match live {
        Some(server) => {
            publish(server, closed_loop)?;
            drive(
                closed_loop,
                length,
                server,
                real_time,
                interrupted,
                on_tick,
                publish,
            )
        }
        None => drive(
            closed_loop,
            length,
            &mut NoObserver,
            real_time,
            interrupted,
            on_tick,
            |_, _| Ok(()),
        ),
    }
}

/// The loop with `observer`, `serve` called with it after every tick.
fn drive<O: Observer>(
    closed_loop: &mut ClosedLoop,
    length: RunLength,
    observer: &mut O,
    real_time: bool,
    mut interrupted: impl FnMut() -> bool,
    mut on_tick: impl FnMut(&Tick),
    serve: impl Fn(&mut O, &ClosedLoop) -> Result<(), CliError>,
) -> Result<(Vec<Tick>, Option<Stop>), CliError> {
    let start = closed_loop.time_s();
    let wall = Instant::now();
    let failure = RefCell::new(None);
    let mut count = 0;
    let run = closed_loop.run_with_observer(
        length,
        || failure.borrow().is_some() || interrupted(),
        observer,
        |tick, closed_loop, observer| {
            if real_time {
                let due = Duration::from_secs_f64((closed_loop.time_s() - start).max(0.0));
                if let Some(wait) = due.checked_sub(wall.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            on_tick(tick);
            count += 1;
            if let Err(e) = serve(observer, closed_loop) {
                *failure.borrow_mut() = Some(e);
            }
        },
    );
    if let Some(e) = failure.into_inner() {
        return Err(e);
    }
    run.map_err(|e| CliError::Other(format!("replan {count}: {e}")))
}

/// Serves the planner's current plan.
fn publish(server: &mut LiveServer, closed_loop: &ClosedLoop) -> Result<(), CliError> {
    let planner = closed_loop.planner();
    let plan = Rollout {
        states: planner.states(),
        inputs: planner.inputs(),
    };
    server
        .publish(plan, closed_loop.contacts())
        .map_err(|e| CliError::Other(format!("--live: {e}")))
}
