//! A double integrator whose input box is active at the optimum: the fixed
//! barrier reaches the relaxed-barrier problem's own optimum (a dense Newton
//! method on the inputs), and the interior-point mode the constrained
//! optimum (an active-set method), with the box satisfied, whether the
//! multipliers take the damped or the full dual step.

use crate::common::{
    BoxedDoubleIntegrator, assert_inputs_near, box_constrained_optimum, dense_barrier_optimum,
};
use sbcd_solver::{BarrierSettings, NoObserver, Settings, Solver, Status};

#[test]
fn boxed_double_integrator_reaches_the_barrier_optimum_with_the_box_active() {
    let problem = BoxedDoubleIntegrator::standard();
    let weight = 1e-3;
    let settings = Settings {
        barrier: BarrierSettings::fixed(weight, 1e-4),
        decrease_tolerance: 1e-13,
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);

    let expected = dense_barrier_optimum(&problem, weight, settings.barrier.threshold);
    assert_inputs_near(solver.inputs(), &expected, 1e-7);
    // Satisfied, and active: the first inputs sit within 1e-2 of the bound.
    assert!(
        r.min_constraint > 0.0,
        "min constraint {}",
        r.min_constraint
    );
    assert!(
        r.min_constraint < 1e-2,
        "box not active: min constraint {}",
        r.min_constraint
    );
    assert!((solver.inputs()[0][0] - problem.u_max).abs() < 1e-2);
}

#[test]
fn interior_point_reaches_the_constrained_optimum() {
    for full_dual_step in [false, true] {
        interior_point_reaches_the_constrained_optimum_with(full_dual_step);
    }
}

fn interior_point_reaches_the_constrained_optimum_with(full_dual_step: bool) {
    let problem = BoxedDoubleIntegrator::standard();
    let settings = Settings {
        full_dual_step,
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert_eq!(
        r.barrier_weight.to_bits(),
        settings.barrier.final_weight.to_bits()
    );
    assert!(r.min_constraint >= -1e-6, "row {}", r.min_constraint);
    let expected = box_constrained_optimum(&problem);
    assert!(
        expected
            .iter()
            .any(|u| (u.abs() - problem.u_max).abs() < 1e-12),
        "the box must be active at the optimum"
    );
    assert_inputs_near(solver.inputs(), &expected, 1e-6);
    // J excludes the barrier in this mode, and is within the barrier's
    // duality gap (rows × final weight) of the optimum's.
    let j = problem.input_cost(&expected);
    let rows = 2.0 * problem.horizon as f64;
    assert!(
        (r.cost - j).abs() <= rows * settings.barrier.final_weight,
        "J {} vs {j}",
        r.cost
    );
    assert_eq!(r.cost.to_bits(), r.problem_cost.to_bits());
}
