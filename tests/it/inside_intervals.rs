//! Guards of the independent check between the knots
//! (`sbcd_planner::interval_check`: RK4 of the ODE at 20 samples per
//! interval, the end included): the still task's plan holds every row
//! inside its intervals (friction within 1e-3 N, CoP, torsion and box within
//! 1 mm), and the walk's Σf_z stays within 2 % of m g inside its intervals
//! too, not only at their starts; with the rows inside the intervals on
//! (solved again from the plan, the barrier threshold × 100, as
//! docs/problem.md section 5 measures), the walk's plan holds every row
//! everywhere, at J = 4.093596 (+1.05 %, as IPOPT's 4.093051 for these rows
//! with the first-order rotation, issue 29), and one solve with these rows
//! late reaches the same plan.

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

/// One solve from the reference guess with the rows inside the intervals
/// late (in at the second barrier stage, their threshold × 100 shrinking as
/// `w^1.2`; docs/problem.md, "One solve, the rows late") reaches the
/// two-phase solve's optimum, every row held between the knots, in fewer
/// iterations than the two solves' 18 + 28 (measured: 30).
#[test]
fn walk_with_the_rows_late_reaches_the_two_phase_optimum_in_one_solve() {
    let mut problem = load("walk");
    problem.set_interior_rows(true);
    let mut settings = problem.solver_settings();
    settings.barrier.late_rows_stage = 1;
    settings.barrier.late_rows_threshold_scale = 100.0;
    settings.barrier.late_rows_threshold_exponent = 1.2;
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, settings).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert!(report.status.is_converged(), "{}", report.status);
    assert!(
        report.iterations < 18 + 28,
        "{} iterations",
        report.iterations
    );
    assert!(
        (report.cost / 4.093596 - 1.0).abs() <= 1e-5,
        "J = {}",
        report.cost
    );
    let v = check_inside_intervals(&problem, solver.states(), solver.inputs(), SAMPLES).unwrap();
    assert_rows_hold(&v);
}
