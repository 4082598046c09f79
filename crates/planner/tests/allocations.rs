//! Guards: once running, a warm replan (shift, warm start, multipliers,
//! terminal value, solve, retry) and a simulated plant interval allocate
//! nothing on the heap (one thread), counted by an instrumented global
//! allocator: standing still in closed loop with every tail guess, and
//! walking (contact rows shifting) with the plan's own next state as the
//! measurement, with each replan barrier (warm interior point, the whole
//! schedule, fixed), each terminal cost, and in real-time-iteration mode,
//! with the rows inside the intervals too (their retries from the reference
//! solve in two phases); and the closed loop at a controller's rate,
//! ticking inside the phases and across their ends, with and without them.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::input;
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings, ReplanBarrier, TailGuess, TerminalCost};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Allocations and iterations of replans 2…5 (the first two may still grow
/// buffers).
fn counted_replans(task: &Task, settings: PlannerSettings, use_plant: bool) -> (usize, usize) {
    let robot = RobotFile::seed_biped();
    let definition = task.instantiate(&robot).unwrap();
    let reference = task.unbounded_reference(&robot).unwrap();
    let mut planner = Planner::new(definition, reference, settings).unwrap();
    planner.solve_cold().unwrap();
    let d = planner.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, 2, 1e-3).unwrap();
    let mut x = d.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let mut u = DVector::zeros(planner.input_now().len());
    let (mut allocations, mut iterations) = (0, 0);
    for r in 0..6 {
        let region = (r >= 2).then(|| Region::new(GLOBAL));
        u.copy_from(planner.input_now());
        if use_plant {
            plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        } else {
            next.copy_from(&planner.states()[1]);
        }
        x.copy_from(&next);
        let report = planner.replan(x.as_slice(), u[input::DURATION]).unwrap();
        if let Some(region) = region {
            let stats = region.change();
            allocations += stats.allocations + stats.reallocations;
            iterations += report.iterations;
            assert!(report.dropped_intervals >= 1, "{report:?}");
        }
    }
    (allocations, iterations)
}

// No test harness (`harness = false`): the allocator counts are global, and
// the harness's own thread allocates while a test runs (seen under load).
fn main() {
    warm_replans_allocate_nothing();
    println!("warm_replans_allocate_nothing: ok");
    the_loop_at_rate_allocates_nothing();
    println!("the_loop_at_rate_allocates_nothing: ok");
}

fn the_loop_at_rate_allocates_nothing() {
    use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, Schedule};
    for (real_time_iteration, interior_rows) in
        [(false, false), (true, false), (false, true), (true, true)]
    {
        let settings = PlannerSettings {
            real_time_iteration,
            barrier: ReplanBarrier::default_for(real_time_iteration),
            interior_rows,
            ..PlannerSettings::default()
        };
        let (task, robot) = (Task::seed_walk(2), RobotFile::seed_biped());
        let definition = task.instantiate(&robot).unwrap();
        let reference = task.unbounded_reference(&robot).unwrap();
        let mut planner = Planner::new(definition, reference, settings).unwrap();
        planner.solve_cold().unwrap();
        let plant = Plant::of_problem(planner.problem().definition()).unwrap();
        let loop_settings = LoopSettings {
            schedule: Schedule::Rate(50.0),
            ..LoopSettings::default()
        };
        let mut closed_loop = ClosedLoop::new(planner, plant, loop_settings).unwrap();
        // 90 ticks (1.8 s): past the first phase's end.
        let (mut allocations, mut iterations, mut finished) = (0, 0, 0);
        for tick in 0..90 {
            let region = (tick >= 2).then(|| Region::new(GLOBAL));
            let report = closed_loop.tick().unwrap().expect("walking");
            if let Some(region) = region {
                let stats = region.change();
                allocations += stats.allocations + stats.reallocations;
                iterations += report.replan.iterations;
            }
            finished = report.phases_finished;
        }
        assert!(iterations >= 88, "the counted ticks must iterate");
        assert!(finished >= 1, "the ticks must cross a phase's end");
        assert_eq!(
            allocations, 0,
            "real-time {real_time_iteration}, rows inside the intervals {interior_rows}: allocations in 88 ticks at 50 Hz"
        );
    }
}

fn warm_replans_allocate_nothing() {
    for tail in [
        TailGuess::Periodic,
        TailGuess::Reference,
        TailGuess::Rollout,
    ] {
        let settings = PlannerSettings {
            max_iterations: 3000,
            decrease_tolerance: 1e-9,
            tail,
            ..PlannerSettings::default()
        };
        let (allocations, iterations) = counted_replans(&Task::seed_still(), settings, true);
        assert!(iterations >= 4, "the counted replans must iterate");
        assert_eq!(
            allocations, 0,
            "still, {tail:?}: allocations in 4 warm replans"
        );
    }
    let fixed = ReplanBarrier::Fixed {
        weight: 1e-5,
        threshold: 1e-7,
    };
    let warm = ReplanBarrier::WarmInteriorPoint;
    for (barrier, terminal, real_time_iteration, interior_rows) in [
        (warm, TerminalCost::ValueFunction, false, false),
        (
            ReplanBarrier::Schedule,
            TerminalCost::Tracking,
            false,
            false,
        ),
        (fixed, TerminalCost::ValueFunction, false, false),
        (fixed, TerminalCost::ValueFunction, true, false),
        (warm, TerminalCost::ValueFunction, false, true),
    ] {
        let settings = PlannerSettings {
            max_iterations: 3,
            deadline_s: Some(10.0),
            barrier,
            terminal,
            real_time_iteration,
            interior_rows,
            ..PlannerSettings::default()
        };
        let (allocations, iterations) = counted_replans(&Task::seed_walk(2), settings, false);
        assert!(iterations >= 4, "the counted replans must iterate");
        assert_eq!(
            allocations, 0,
            "walk, {barrier:?}, {terminal:?}, real-time {real_time_iteration}, rows inside the intervals {interior_rows}: allocations in 4 warm replans"
        );
    }
}
