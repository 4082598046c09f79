//! Guards of the independent check between the knots
//! (`sbcd_planner::interval_check`: RK4 of the ODE at 20 samples per
//! interval, the end included): the still task's plan holds every row
//! inside its intervals (friction within 1e-3 N, CoP, torsion and box within
//! 1 mm), and the walk's Σf_z stays within 2 % of m g inside its intervals
//! too, not only at their starts; with the rows inside the intervals on
//! (one solve with the problem's settings for them, docs/problem.md section
//! 5), the walk's plan holds every row everywhere, at J = 4.093596 (+1.05 %,
//! as IPOPT's 4.093051 for these rows with the first-order rotation, issue
//! 29), and the planner's two-phase route (the plan without these rows,
//! then with them from it, the threshold × 100) reaches the same plan.

use std::path::PathBuf;

use sbcd_io::task::Task;
use sbcd_ocp::SbcdProblem;
use sbcd_planner::interval_check::{IntervalViolations, check_inside_intervals};
use sbcd_solver::{NoObserver, Solver};

/// Samples per interval of the check.
const SAMPLES: usize = 20;

fn load(name: &str) -> SbcdProblem {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/tasks")
        .join(format!("{name}.json"));
    let (task, robot) = Task::load(&path).unwrap();
    SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap()
}

fn solve_and_check(name: &str) -> IntervalViolations {
    let problem = load(name);
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert!(report.status.is_converged(), "{name}: {}", report.status);
    check_inside_intervals(&problem, solver.states(), solver.inputs(), SAMPLES).unwrap()
}

/// The cone (N), the CoP and torsion (m) and the box (m) within 1e-3 everywhere.
fn assert_rows_hold(v: &IntervalViolations) {
    assert!(v.friction.value <= 1e-3, "friction {:?}", v.friction);
    for (what, worst) in [
        ("CoP", v.cop),
        ("torsion", v.torsion),
        ("box", v.kinematic_box),
    ] {
        assert!(worst.value <= 1e-3, "{what} {worst:?}");
    }
}

#[test]
fn still_holds_every_row_inside_its_intervals() {
    let v = solve_and_check("still");
    assert_rows_hold(&v);
    assert!(v.force_balance.value <= 1e-9, "Σf_z {:?}", v.force_balance);
}

#[test]
fn walk_force_balance_holds_inside_intervals() {
    let v = solve_and_check("walk");
    assert!(
        v.force_balance.value <= 0.02,
        "Σf_z off m g by {:?}",
        v.force_balance
    );
}

#[test]
fn walk_with_interior_rows_holds_every_row_between_its_knots() {
    let (problem, solver, _) = crate::common::solve_with_interior_rows("walk", load("walk"));
    let report = solver.last_report().expect("solved");
    assert!(
        // With the midpoint base rotation; 4.093051 with the first-order
        // one. Either is J + 1.05 % over the walk without these rows.
        (report.cost / 4.093596 - 1.0).abs() <= 1e-5,
        "J = {}",
        report.cost
    );
    let v = check_inside_intervals(&problem, solver.states(), solver.inputs(), SAMPLES).unwrap();
    assert_rows_hold(&v);
    assert!(v.force_balance.value <= 0.02, "Σf_z {:?}", v.force_balance);
}

/// The planner's route to the rows inside the intervals, two phases (the
/// walk without them, then with every row from the start and the barrier
/// threshold × 100, from that plan), reaches the one solve's optimum, every
/// row held between the knots.
#[test]
fn walk_in_two_phases_reaches_the_one_solve_optimum() {
    let mut problem = load("walk");
    let (states, inputs) = problem.reference_guess();
    let mut first = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = first
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert!(report.status.is_converged(), "{}", report.status);
    problem.set_interior_rows(true);
    let mut settings = problem.knot_row_settings();
    settings.barrier.threshold *= sbcd_planner::INTERIOR_THRESHOLD_SCALE;
    let mut solver = Solver::new(&problem, settings).unwrap();
    let report = solver
        .solve(&problem, first.states(), first.inputs(), &mut NoObserver)
        .unwrap();
    assert!(report.status.is_converged(), "{}", report.status);
    assert!(
        (report.cost / 4.093596 - 1.0).abs() <= 1e-5,
        "J = {}",
        report.cost
    );
    let v = check_inside_intervals(&problem, solver.states(), solver.inputs(), SAMPLES).unwrap();
    assert_rows_hold(&v);
}
