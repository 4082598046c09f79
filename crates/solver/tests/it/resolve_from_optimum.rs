//! Re-solving from the optimum (the MPC warm start) takes at most one
//! iteration, for an unconstrained and a constrained problem, with the same
//! solver reused.

use crate::common::BoxedDoubleIntegrator;
use sbcd_solver::benchmarks::Unicycle;
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn unicycle_resolve_from_its_optimum_takes_one_iteration() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let first = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(first.status, Status::Converged);
    let (xs, us) = (solver.states().to_vec(), solver.inputs().to_vec());
    let again = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(again.status, Status::Converged);
    assert!(again.iterations <= 1, "iterations {}", again.iterations);
    assert!((again.cost - first.cost).abs() < 1e-9);
}

#[test]
fn boxed_problem_resolve_from_its_optimum_takes_one_iteration() {
    let problem = BoxedDoubleIntegrator::standard();
    let settings = Settings {
        barrier: sbcd_solver::BarrierSettings::fixed(1e-3, 1e-4),
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    assert_eq!(
        solver
            .solve(&problem, &xs, &us, &mut NoObserver)
            .unwrap()
            .status,
        Status::Converged
    );
    let (xs, us) = (solver.states().to_vec(), solver.inputs().to_vec());
    let again = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(again.status, Status::Converged);
    assert!(again.iterations <= 1, "iterations {}", again.iterations);
}
