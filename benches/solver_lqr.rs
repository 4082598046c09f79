//! Time per solver iteration on the benchmark LQR(25, 27) at N = 24, 100,
//! 384, one thread. Each sample is a full solve from the benchmark's initial
//! guess divided by its iterations (backward passes), the convention of the
//! reference figures (Crocoddyl FDDP: 0.58, 2.87, 12.1 ms per iteration).

use std::hint::black_box;
use std::time::Instant;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sbcd::solver::benchmarks::LqrProblem;
use sbcd::solver::{NoObserver, Settings, Solver};

fn lqr_per_iteration(c: &mut Criterion) {
    let mut group = c.benchmark_group("solver_lqr_25_27_per_iteration");
    for n in [24, 100, 384] {
        let problem = LqrProblem::benchmark(25, 27, n);
        let (xs, us) = problem.initial_guess();
        let mut solver = Solver::new(&problem, Settings::default()).expect("valid problem");
        let iterations = solver
            .solve(&problem, &xs, &us, &mut NoObserver)
            .expect("valid guess")
            .iterations as u32;
        group.bench_function(BenchmarkId::from_parameter(n), |b| {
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
    group.finish();
}

criterion_group!(benches, lqr_per_iteration);
criterion_main!(benches);
