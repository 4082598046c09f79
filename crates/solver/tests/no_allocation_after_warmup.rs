//! After a first solve, a second solve with the same solver allocates
//! nothing at all (counted by an instrumented global allocator), for an
//! unconstrained benchmark and a constrained problem, on one thread.

mod common;

use common::BoxedDoubleIntegrator;
use nalgebra::DVector;
use sbcd_solver::benchmarks::{LqrProblem, Unicycle};
use sbcd_solver::{NoObserver, Problem, Settings, Solver, Status};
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

// One test function: the allocator counts are global, and parallel test
// threads would see each other's allocations.
#[test]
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
        barrier_weight: 1e-3,
        ..Settings::default()
    };
    assert_eq!(warm_resolve_allocations(&boxed, &xs, &us, settings), 0);
}
