//! Guards: a solver may be called from the workers of the caller's own
//! rayon pool (solving several problems side by side), with one thread or
//! with a pool of its own, and gives bitwise the result of a solve called
//! from an ordinary thread.

use crate::common::BoxedDoubleIntegrator;
use rayon::prelude::*;
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn solves_on_a_foreign_pool_match_solves_alone() {
    let problem = BoxedDoubleIntegrator::standard();
    let (xs, us) = problem.guess(3.0);
    let bits = |threads: usize| {
        let settings = Settings {
            barrier: sbcd_solver::BarrierSettings::fixed(1e-3, 1e-4),
            threads,
            ..Settings::default()
        };
        let mut solver = Solver::new(&problem, settings).unwrap();
        let report = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
        assert_eq!(report.status, Status::Converged);
        solver
            .states()
            .iter()
            .chain(solver.inputs())
            .flat_map(|v| v.iter().map(|e| e.to_bits()))
            .collect::<Vec<u64>>()
    };
    let alone = bits(1);
    // Worker indices of the foreign pool run past the solver's thread count.
    let foreign = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap();
    for threads in [1, 2] {
        let results: Vec<Vec<u64>> =
            foreign.install(|| (0..8).into_par_iter().map(|_| bits(threads)).collect());
        for r in &results {
            assert_eq!(r, &alone, "threads = {threads}");
        }
    }
}
