//! Guards: the solved still task is the constrained optimum of the seed's
//! table 4: each foot carries half the weight along a force line through
//! the CoM, (0, ±9.54, 49.05) N per foot within 0.05 N, and the robot stays
//! at rest.

use crate::common;
use sbcd_io::task::Task;
use sbcd_model::layout::StateView;

#[test]
fn still_task_splits_the_weight_between_the_feet() {
    let (problem, solver) = common::solve_seed_task(&Task::seed_still());
    let half_weight = 10.0 * 9.81 / 2.0;
    // The force line of each foot passes through the CoM: f_y / f_z = 0.14 / 0.72.
    let lateral = half_weight * 0.14 / 0.72;
    let figures = problem.evaluate(solver.states(), solver.inputs());
    assert!(figures.max_gap <= 1e-9, "max gap {:e}", figures.max_gap);
    assert!(figures.min_constraint >= -1e-6);
    for (k, ends) in figures.wrenches.iter().enumerate() {
        // The right foot (y = −0.14) pushes towards +y, the left towards −y.
        for (l, expected) in [
            (0, [0.0, lateral, half_weight]),
            (1, [0.0, -lateral, half_weight]),
        ] {
            let f = ends[l].force;
            for i in 0..3 {
                assert!(
                    (f[i] - expected[i]).abs() <= 0.05,
                    "interval {k}, foot {l}: f = {:?} N, expected {expected:?}",
                    f.as_slice()
                );
            }
        }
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
