//! Time per solver iteration on the unicycle benchmark, N = 200, one
//! thread: a full solve from the benchmark's initial guess divided by its
//! iterations (reference: Crocoddyl FDDP 0.107 ms per iteration).

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use sbcd::solver::benchmarks::Unicycle;
use sbcd::solver::{NoObserver, Settings, Solver};

fn unicycle_per_iteration(c: &mut Criterion) {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).expect("valid problem");
    let iterations = solver
        .solve(&problem, &xs, &us, &mut NoObserver)
        .expect("valid guess")
        .iterations as u32;
    c.bench_function("solver_unicycle_200_per_iteration", |b| {
        b.iter_custom(|repeats| {
            let start = Instant::now();
            for _ in 0..repeats {
                black_box(
                    solver
                        .solve(black_box(&problem), &xs, &us, &mut NoObserver)
                        .expect("valid guess"),
                );
            }
            start.elapsed() / iterations
        })
    });
}

criterion_group!(benches, unicycle_per_iteration);
criterion_main!(benches);
