//! Shared by the solve tests: solve a seed task from its reference guess.

use sbcd_model::ocp::SbcdProblem;
use sbcd_model::task::{RobotFile, Task};
use sbcd_solver::{NoObserver, Solver};

/// Solves `task` on the seed's robot with the problem's own settings and
/// asserts that the solve converged.
pub fn solve_seed_task(task: &Task) -> (SbcdProblem, Solver<SbcdProblem>) {
    let definition = task.instantiate(&RobotFile::seed_biped()).unwrap();
    let problem = SbcdProblem::new(definition).unwrap();
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert!(
        report.status.is_converged(),
        "{}: status {:?} after {} iterations",
        task.name,
        report.status,
        report.iterations
    );
    (problem, solver)
}
