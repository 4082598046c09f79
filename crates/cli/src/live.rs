//! `sbcd mpc --live` and `--real-time`: the closed loop driven tick by
//! tick, each replan's plan handed to a [`LiveServer`] and, in real time,
//! each tick's outcome handed on no earlier than its trajectory time on the
//! wall clock.
//!
//! The loop is [`ClosedLoop::run`]'s (the same run length and stop test);
//! it is driven here because `run`'s per-tick callback does not see the
//! planner's plan.

use std::time::{Duration, Instant};

use sbcd_mcap::LiveServer;
use sbcd_planner::closed_loop::{ClosedLoop, RunLength, Stop, Tick};
use sbcd_solver::Rollout;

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
    mut live: Option<&mut LiveServer>,
    real_time: bool,
    mut interrupted: impl FnMut() -> bool,
    mut on_tick: impl FnMut(&Tick),
) -> Result<(Vec<Tick>, Option<Stop>), CliError> {
    let start = closed_loop.time_s();
    let wall = Instant::now();
    let mut ticks = Vec::new();
    if let Some(server) = live.as_deref_mut() {
        publish(server, closed_loop)?;
    }
    loop {
        let done = match length {
            RunLength::Replans(n) => ticks.len() >= n,
            RunLength::Duration(s) => closed_loop.time_s() - start >= s - 1e-9,
        };
        if done || interrupted() {
            return Ok((ticks, None));
        }
        let tick = match live.as_deref_mut() {
            Some(server) => closed_loop.tick_with_observer(server),
            None => closed_loop.tick(),
        }
        .map_err(|e| CliError::Other(format!("replan {}: {e}", ticks.len())))?;
        match tick {
            Ok(tick) => {
                if real_time {
                    let due = Duration::from_secs_f64((closed_loop.time_s() - start).max(0.0));
                    if let Some(wait) = due.checked_sub(wall.elapsed()) {
                        std::thread::sleep(wait);
                    }
                }
                on_tick(&tick);
                if let Some(server) = live.as_deref_mut() {
                    publish(server, closed_loop)?;
                }
                ticks.push(tick);
            }
            Err(stop) => return Ok((ticks, Some(stop))),
        }
    }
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
