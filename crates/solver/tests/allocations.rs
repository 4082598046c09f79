//! After a first solve, a second solve with the same solver allocates
//! nothing at all (counted by an instrumented global allocator), for an
//! unconstrained benchmark and a constrained problem (also with the line
//! search's boundary trial), on one thread and on two (where the
//! knot-parallel phases run on the pool).

#[path = "it/common.rs"]
mod common;

use common::BoxedDoubleIntegrator;
use nalgebra::DVector;
use sbcd_solver::benchmarks::{LqrProblem, Unicycle};
use sbcd_solver::{
    BoundaryStep, ForwardPass, IterationInfo, NoObserver, ObserverAction, Problem, Rollout,
    Settings, Solver, Status,
};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Allocations made by a warm re-solve from `(xs, us)`.
fn warm_resolve_allocations<P: Problem>(
    problem: &P,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    settings: Settings,
) -> usize {
    let mut solver = Solver::new(problem, settings).unwrap();
    let first = solver.solve(problem, xs, us, &mut NoObserver).unwrap();
    assert_eq!(first.status, Status::Converged);
    let region = Region::new(GLOBAL);
    let again = solver.solve(problem, xs, us, &mut NoObserver).unwrap();
    let stats = region.change();
    assert_eq!(again.status, Status::Converged);
    assert!(again.iterations >= 2, "the re-solve must iterate");
    stats.allocations + stats.reallocations
}

// No test harness (`harness = false`): the allocator counts are global, and
// the harness's own thread allocates while a test runs (seen under load).
fn main() {
    warm_resolves_allocate_nothing();
    println!("warm_resolves_allocate_nothing: ok");
}

fn warm_resolves_allocate_nothing() {
    let lqr = LqrProblem::benchmark(25, 27, 24);
    let (xs, us) = lqr.initial_guess();
    assert_eq!(
        warm_resolve_allocations(&lqr, &xs, &us, Settings::default()),
        0
    );

    let unicycle = Unicycle::benchmark(50);
    let (xs, us) = unicycle.initial_guess();
    assert_eq!(
        warm_resolve_allocations(&unicycle, &xs, &us, Settings::default()),
        0
    );

    let boxed = BoxedDoubleIntegrator::standard();
    let (xs, us) = boxed.guess(3.0);
    let settings = Settings {
        barrier: sbcd_solver::BarrierSettings::fixed(1e-3, 1e-4),
        ..Settings::default()
    };
    assert_eq!(warm_resolve_allocations(&boxed, &xs, &us, settings), 0);

    // The interior-point mode with the line search's boundary trial (which
    // fires on this solve: `tests/it/boundary_step.rs`).
    let (xs_rest, us_rest) = boxed.guess(0.0);
    let boundary = Settings {
        forward_pass: ForwardPass::MultipleShooting,
        boundary_step: Some(BoundaryStep {
            fraction: 0.99,
            largest_weight: 1.0,
        }),
        ..Settings::default()
    };
    assert_eq!(
        warm_resolve_allocations(&boxed, &xs_rest, &us_rest, boundary),
        0
    );

    // Two threads: every iteration of a warm solve, counted from the
    // observer (called on whichever thread runs the solve). A solve that
    // enters the pool may allocate there (rayon's injector takes a block
    // every 63 jobs), so only the iterations are counted, over
    // enough solves (70) that the pool took some phases whichever way the
    // timings fell (a phase that runs alone is still timed on the pool
    // in one solve of 32).
    let settings = Settings {
        threads: 2,
        ..settings
    };
    let mut solver = Solver::new(&boxed, settings).unwrap();
    assert_eq!(
        solver
            .solve(&boxed, &xs, &us, &mut NoObserver)
            .unwrap()
            .status,
        Status::Converged
    );
    let (mut iterations, mut allocated) = (0, 0);
    for _ in 0..70 {
        // Counted from the observer's call on the guess onwards.
        let mut last = None;
        let mut observer = |_: &IterationInfo, _: Rollout<'_>| {
            let stats = GLOBAL.stats();
            let count = stats.allocations + stats.reallocations;
            if let Some(previous) = last {
                allocated += count - previous;
            }
            last = Some(count);
            ObserverAction::Continue
        };
        let again = solver.solve(&boxed, &xs, &us, &mut observer).unwrap();
        assert_eq!(again.status, Status::Converged);
        iterations += again.iterations;
    }
    assert!(iterations >= 140, "the re-solves must iterate");
    assert_eq!(allocated, 0);
}
