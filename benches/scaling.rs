//! How the cost of one solver iteration scales with the horizon and the
//! thread count: for lqr (LQR(25, 27)), unicycle, still and walk at
//! N = 24, 96, 384, 768, with one and two threads, the time per iteration
//! of the whole iteration and of its linearize / backward / forward parts.
//!
//! Each measurement is a solve from the problem's initial guess capped at
//! three iterations; a part's figure is the solver's own timer for it
//! (`SolveReport::times`) divided by the iterations. Targets: t(768) /
//! t(24) ≤ 32 × 1.15 (linear in N), and with two threads the linearisation
//! at least 1.6 × faster than with one for N ≥ 96.
//!
//! `cargo bench --bench scaling` (about three minutes on two cores).

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::DVector;
use sbcd::io::task::{RobotFile, Task};
use sbcd::ocp::SbcdProblem;
use sbcd::solver::benchmarks::{LqrProblem, Unicycle};
use sbcd::solver::{IterationTimes, NoObserver, Problem, Settings, Solver};

const HORIZONS: [usize; 4] = [24, 96, 384, 768];
const ITERATIONS: usize = 3;

type Guess = (Vec<DVector<f64>>, Vec<DVector<f64>>);

/// Which figure of a solve a benchmark reports.
#[derive(Clone, Copy)]
enum Part {
    Iteration,
    Linearize,
    Backward,
    Forward,
}

impl Part {
    const ALL: [Part; 4] = [
        Part::Iteration,
        Part::Linearize,
        Part::Backward,
        Part::Forward,
    ];
    fn name(self) -> &'static str {
        match self {
            Part::Iteration => "iteration",
            Part::Linearize => "linearize",
            Part::Backward => "backward",
            Part::Forward => "forward",
        }
    }
    fn seconds(self, total: f64, times: &IterationTimes) -> f64 {
        match self {
            Part::Iteration => total,
            Part::Linearize => times.linearize_s,
            Part::Backward => times.backward_s,
            Part::Forward => times.forward_s,
        }
    }
}

fn seed_problem(walk: bool, horizon: usize) -> SbcdProblem {
    let task = if walk {
        Task::seed_walk(horizon / 2)
    } else {
        let mut t = Task::seed_still();
        t.reference.phase_count = Some(horizon);
        t
    };
    SbcdProblem::new(
        task.instantiate(&RobotFile::seed_biped())
            .expect("seed task"),
    )
    .expect("valid problem")
}

fn bench_problem<P: Problem>(
    c: &mut Criterion,
    name: &str,
    make: impl Fn(usize) -> (P, Guess, Settings),
) {
    for threads in [1, 2] {
        let mut group = c.benchmark_group(format!("scaling/{name}/threads{threads}"));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_millis(200))
            .measurement_time(Duration::from_millis(600));
        for n in HORIZONS {
            let (problem, (xs, us), settings) = make(n);
            let settings = Settings {
                threads,
                max_iterations: ITERATIONS,
                ..settings
            };
            let mut solver = Solver::new(&problem, settings).expect("valid problem");
            solver
                .solve(&problem, &xs, &us, &mut NoObserver)
                .expect("valid guess");
            for part in Part::ALL {
                group.bench_function(BenchmarkId::new(part.name(), n), |b| {
                    b.iter_custom(|repeats| {
                        let mut seconds = 0.0;
                        for _ in 0..repeats {
                            let r = solver
                                .solve(black_box(&problem), &xs, &us, &mut NoObserver)
                                .expect("valid guess");
                            let per = part.seconds(r.solve_time_s, &r.times);
                            seconds += per / r.iterations.max(1) as f64;
                        }
                        Duration::from_secs_f64(seconds)
                    })
                });
            }
        }
        group.finish();
    }
}

fn scaling(c: &mut Criterion) {
    bench_problem(c, "lqr", |n| {
        let p = LqrProblem::benchmark(25, 27, n);
        let guess = p.initial_guess();
        (p, guess, Settings::default())
    });
    bench_problem(c, "unicycle", |n| {
        let p = Unicycle::benchmark(n);
        let guess = p.initial_guess();
        (p, guess, Settings::default())
    });
    for (name, walk) in [("still", false), ("walk", true)] {
        bench_problem(c, name, |n| {
            let p = seed_problem(walk, n);
            let (guess, settings) = (p.reference_guess(), p.solver_settings());
            (p, guess, settings)
        });
    }
}

criterion_group!(benches, scaling);
criterion_main!(benches);
