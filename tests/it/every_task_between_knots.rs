//! Guards issue 29's targets on every task of `data/tasks/`, solved with
//! the rows inside the intervals (`crate::common::solve_with_interior_rows`)
//! and checked independently, by RK4 of the model's ODE at 20 samples per
//! interval against the task's own limits: the friction cone nowhere more
//! than 1e-3 N outside; the CoP, the torsion, the kinematic box and the
//! surface extents nowhere more than 1 mm outside; no end in the air, on
//! its lifted swing path, below a surface it is over (a tread, a wall, a
//! rail; to 1e-6 m, the precision to which the complementarity penalty
//! holds a contact on its surface); the base orientation within 5e-3 rad of
//! the rotation ODE; and a task that ends standing ends with its CoM at
//! most 0.02 m/s fast.

use sbcd_io::task::{Task, TaskEnd};
use sbcd_model::layout::StateView;
use sbcd_ocp::SbcdProblem;
use sbcd_planner::interval_check::check_inside_intervals;
use sbcd_solver::Problem;

/// Samples per interval of the check.
const SAMPLES: usize = 20;

#[test]
fn every_task_holds_its_rows_between_its_knots() {
    let mut failures = Vec::new();
    for path in &crate::common::shipped_tasks() {
        let (task, robot) = Task::load(path).unwrap();
        let problem = SbcdProblem::new(task.instantiate(&robot).unwrap()).unwrap();
        let (problem, solver, iterations) =
            crate::common::solve_with_interior_rows(&task.name, problem);
        let (xs, us) = (solver.states(), solver.inputs());
        let v = check_inside_intervals(&problem, xs, us, SAMPLES).unwrap();
        let (rotation, _) = crate::base_rotation_ode::worst_rotation_error(&problem, xs, us);
        let n = problem.horizon();
        let speed = StateView::new(xs[n].as_slice()).com_velocity().norm();
        eprintln!(
            "{}: {iterations} iterations; friction {:.2e} N, CoP {:.2e} m, torsion {:.2e} m, box {:.2e} m, extent {:.2e} m, clearance {:.2e} m, rotation {rotation:.2e} rad, final speed {speed:.2e} m/s",
            task.name,
            v.friction.value,
            v.cop.value,
            v.torsion.value,
            v.kinematic_box.value,
            v.extent.value,
            -v.clearance.value,
        );
        let mut fail = |what: &str, value: f64, limit: f64| {
            if value > limit {
                failures.push(format!("{}: {what} {value:.3e} > {limit:e}", task.name));
            }
        };
        fail("friction [N]", v.friction.value, 1e-3);
        fail("CoP [m]", v.cop.value, 1e-3);
        fail("torsion [m]", v.torsion.value, 1e-3);
        fail("box [m]", v.kinematic_box.value, 1e-3);
        fail("extent [m]", v.extent.value, 1e-3);
        fail("below a surface [m]", v.clearance.value, 1e-6);
        fail("base rotation [rad]", rotation, 5e-3);
        if task.reference.end == TaskEnd::Rest {
            fail("final CoM speed [m/s]", speed, 0.02);
        }
    }
    assert!(failures.is_empty(), "outside the targets: {failures:?}");
}
