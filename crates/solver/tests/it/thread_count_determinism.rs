//! Results are bitwise identical with 1 and 2 threads (knot-parallel
//! linearisation and evaluation, sequential reductions).

use crate::common::BoxedDoubleIntegrator;
use nalgebra::DVector;
use sbcd_solver::benchmarks::Unicycle;
use sbcd_solver::{NoObserver, Problem, Settings, SolveReport, Solver};

fn bits(v: &[DVector<f64>]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| x.iter().map(|e| e.to_bits()))
        .collect()
}

fn run<P: Problem>(
    problem: &P,
    xs: &[DVector<f64>],
    us: &[DVector<f64>],
    settings: Settings,
    threads: usize,
) -> (SolveReport, Vec<u64>, Vec<u64>) {
    let mut solver = Solver::new(
        problem,
        Settings {
            threads,
            ..settings
        },
    )
    .unwrap();
    let r = solver.solve(problem, xs, us, &mut NoObserver).unwrap();
    (r, bits(solver.states()), bits(solver.inputs()))
}

#[test]
fn unicycle_is_bitwise_identical_on_one_and_two_threads() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let (r1, x1, u1) = run(&problem, &xs, &us, Settings::default(), 1);
    let (r2, x2, u2) = run(&problem, &xs, &us, Settings::default(), 2);
    assert_eq!(r1.iterations, r2.iterations);
    assert_eq!(r1.cost.to_bits(), r2.cost.to_bits());
    assert_eq!(x1, x2);
    assert_eq!(u1, u2);
}

#[test]
fn constrained_problem_is_bitwise_identical_on_one_and_two_threads() {
    let problem = BoxedDoubleIntegrator::standard();
    let (xs, us) = problem.guess(3.0);
    let settings = Settings {
        barrier: sbcd_solver::BarrierSettings::fixed(1e-3, 1e-4),
        ..Settings::default()
    };
    let (r1, x1, u1) = run(&problem, &xs, &us, settings, 1);
    let (r2, x2, u2) = run(&problem, &xs, &us, settings, 2);
    assert_eq!(r1.iterations, r2.iterations);
    assert_eq!(r1.cost.to_bits(), r2.cost.to_bits());
    assert_eq!(r1.min_constraint.to_bits(), r2.min_constraint.to_bits());
    assert_eq!(x1, x2);
    assert_eq!(u1, u2);
}
