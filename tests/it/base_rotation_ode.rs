//! Guards: in every task of `data/tasks/`, solved cold, the plan's base
//! orientation stays within 5e-3 rad of the rotation ODE
//! `q̇ = ½ (0, ω) ⊗ q`, `ω = R I⁻¹ (Rᵀ L − L̂)` at every rotation sub-step
//! boundary of every interval (the interval's end included). The ODE is
//! integrated independently, by the planner's plant (RK4 in fine steps),
//! from each knot of the plan under the plan's input.

use sbcd_io::task::Task;
use sbcd_model::layout::StateView;
use sbcd_model::so3;
use sbcd_ocp::SbcdProblem;
use sbcd_planner::plant::Plant;
use sbcd_solver::Problem;

/// The largest distance (rad) allowed between the plan and the ODE.
const TOLERANCE: f64 = 5e-3;

/// The worst distance (rad) over the intervals' sub-step boundaries of a
/// solved plan, and the interval where it is.
pub(crate) fn worst_rotation_error(
    problem: &SbcdProblem,
    xs: &[nalgebra::DVector<f64>],
    us: &[nalgebra::DVector<f64>],
) -> (f64, usize) {
    let model = problem.model();
    let plant = Plant::of_problem(problem.definition()).unwrap();
    let mut data = model.create_data();
    let nx = problem.layout().nx();
    let (mut next, mut simulated) = (vec![0.0; nx], vec![0.0; nx]);
    let mut worst = (0.0, 0);
    for k in 0..problem.horizon() {
        let (x, u) = (xs[k].as_slice(), us[k].as_slice());
        model.step(x, u, &mut data, &mut next);
        let boundaries = data.substep_orientations();
        let n = boundaries.len() - 1;
        let mut partial = u.to_vec();
        for (i, planned) in boundaries.iter().enumerate().skip(1) {
            // The same held inputs for a shorter time: the state i/n into the interval.
            partial[0] = u[0] * i as f64 / n as f64;
            plant.simulate_interval(x, &partial, None, &mut simulated);
            let ode = StateView::new(&simulated).base();
            let error = so3::log(&(planned * ode.inverse())).norm();
            if error > worst.0 {
                worst = (error, k);
            }
        }
    }
    worst
}

#[test]
fn every_task_follows_the_rotation_ode() {
    let mut failures = Vec::new();
    for path in &crate::common::shipped_tasks() {
        let (task, robot) = Task::load(path).unwrap();
        let (problem, solver) = crate::common::solve_task(&task, &robot);
        let (error, k) = worst_rotation_error(&problem, solver.states(), solver.inputs());
        eprintln!(
            "{}: worst base-rotation error {error:.2e} rad (interval {k})",
            task.name
        );
        if error > TOLERANCE {
            failures.push(format!("{}: {error:.2e} rad in interval {k}", task.name));
        }
    }
    assert!(failures.is_empty(), "off the rotation ODE: {failures:?}");
}
