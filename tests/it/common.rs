//! Shared by the solve tests: solve a seed task from its reference guess,
//! and check a plan's feasibility and a walk's force balance.

#![allow(dead_code)] // each test file uses its share

use std::path::PathBuf;

use sbcd_io::task::{RobotFile, Task};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{NoObserver, Problem, Solver};

/// The task files shipped in `data/tasks/`, sorted (at least the 12 scenes).
pub fn shipped_tasks() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/tasks");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    paths.sort();
    assert!(
        paths.len() >= 12,
        "{} tasks in {}",
        paths.len(),
        dir.display()
    );
    paths
}

/// Solves `task` on `robot` with the problem's own settings from its
/// reference guess and asserts that the solve converged.
pub fn solve_task(task: &Task, robot: &RobotFile) -> (SbcdProblem, Solver<SbcdProblem>) {
    let problem = SbcdProblem::new(task.instantiate(robot).unwrap()).unwrap();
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

/// Solves `problem` with the rows inside the intervals on: one solve from
/// the reference guess with the problem's own settings, the recipe
/// `SbcdProblem::solver_settings` gives these rows (docs/problem.md,
/// section 5); asserts that it converged and returns its iterations.
pub fn solve_with_interior_rows(
    name: &str,
    mut problem: SbcdProblem,
) -> (SbcdProblem, Solver<SbcdProblem>, usize) {
    problem.set_interior_rows(true);
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert!(
        report.status.is_converged(),
        "{name}, rows inside the intervals: status {:?} after {} iterations",
        report.status,
        report.iterations
    );
    (problem, solver, report.iterations)
}

/// Solves `task` on the seed's robot with the problem's own settings and
/// asserts that the solve converged.
pub fn solve_seed_task(task: &Task) -> (SbcdProblem, Solver<SbcdProblem>) {
    solve_task(task, &RobotFile::seed_biped())
}

/// Asserts the seed's table 7 force balance at every interval start: Σf_z,
/// and a single stance foot's f_z, within `tolerance` (relative) of m g.
pub fn assert_force_balance(problem: &SbcdProblem, solver: &Solver<SbcdProblem>, tolerance: f64) {
    let definition = problem.definition();
    let weight = definition.robot.mass * definition.robot.gravity;
    let contacts = &definition.contacts;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    for (k, ends) in figures.wrenches.iter().enumerate() {
        let total: f64 = ends.iter().map(|w| w.force.z).sum();
        assert!(
            (total / weight - 1.0).abs() <= tolerance,
            "interval {k}: Σf_z = {total:.3} N"
        );
        let stance: Vec<usize> = (0..2).filter(|&l| contacts.in_contact(k, l)).collect();
        if let [l] = stance[..] {
            let f = ends[l].force.z;
            assert!(
                (f / weight - 1.0).abs() <= tolerance,
                "interval {k}: stance foot {l} f_z = {f:.3} N"
            );
        }
    }
}

/// Asserts that a solved plan is gap-free (≤ 1e-9), that its swing feet
/// carry no force (< 1e-3 N) and that every active constraint row is at
/// least −1e-6 (the interior-point tolerance).
pub fn assert_feasible_plan(problem: &SbcdProblem, solver: &Solver<SbcdProblem>) {
    let contacts = &problem.definition().contacts;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    assert!(figures.max_gap <= 1e-9, "max gap {:e}", figures.max_gap);
    for (k, ends) in figures.wrenches.iter().enumerate() {
        for (l, end) in ends.iter().enumerate() {
            if !contacts.in_contact(k, l) {
                assert!(
                    end.force.norm() < 1e-3,
                    "interval {k}: swing foot {l} carries {:e} N",
                    end.force.norm()
                );
            }
        }
    }
    let mut rows = nalgebra::DVector::zeros(problem.num_constraints(0));
    let mut data = problem.create_knot_data(0);
    for k in 0..problem.horizon() {
        problem.constraints(
            k,
            &solver.states()[k],
            &solver.inputs()[k],
            &mut data,
            &mut rows,
        );
        for r in 0..rows.len() {
            if problem.constraint_row_active(k, r) {
                assert!(rows[r] >= -1e-6, "interval {k}, row {r}: g = {:e}", rows[r]);
            }
        }
    }
}
