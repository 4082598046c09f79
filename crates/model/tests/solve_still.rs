//! Guards: the solved still task reproduces the seed's table 4: each foot
//! carries half the weight, the total balances gravity, the robot stays at
//! rest (SPEC section 7).

mod common;

use sbcd_model::layout::StateView;
use sbcd_model::task::Task;

#[test]
fn still_task_splits_the_weight_between_the_feet() {
    let (problem, solver) = common::solve_seed_task(&Task::seed_still());

    let weight = 10.0 * 9.81;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    assert!(figures.max_gap <= 1e-9, "max gap {:e}", figures.max_gap);
    assert!(figures.min_constraint > 0.0);
    for (k, ends) in figures.wrenches.iter().enumerate() {
        for (l, w) in ends.iter().enumerate() {
            let share = w.force.z / (weight / 2.0) - 1.0;
            assert!(
                share.abs() <= 0.005,
                "interval {k}, foot {l}: f_z = {:.4} N",
                w.force.z
            );
        }
        let total: f64 = ends.iter().map(|w| w.force.z).sum();
        assert!(
            (total / weight - 1.0).abs() <= 0.005,
            "interval {k}: Σf_z = {total:.4} N"
        );
    }
    for (k, x) in solver.states().iter().enumerate() {
        let x = StateView::new(x.as_slice());
        assert!(
            x.com_velocity().norm() < 1e-3,
            "knot {k}: |v| = {:e}",
            x.com_velocity().norm()
        );
        assert!(
            x.angular_momentum().norm() < 1e-3,
            "knot {k}: |L| = {:e}",
            x.angular_momentum().norm()
        );
    }
}
