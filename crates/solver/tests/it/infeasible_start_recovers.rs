//! From a guess that violates the input box (and has dynamics gaps), the
//! solver recovers to the feasible barrier optimum.

use crate::common::{BoxedDoubleIntegrator, assert_inputs_near, dense_barrier_optimum};
use nalgebra::DVector;
use sbcd_solver::{BarrierSettings, NoObserver, Settings, Solver, Status};

#[test]
fn a_guess_violating_the_box_recovers_to_the_feasible_optimum() {
    let problem = BoxedDoubleIntegrator::standard();
    let settings = Settings {
        barrier: BarrierSettings::fixed(1e-3, 1e-4),
        decrease_tolerance: 1e-13,
        ..Settings::default()
    };
    // u = 3 violates u ≤ 1.5 at every knot; states far from the rollout leave gaps.
    let (mut xs, us) = problem.guess(3.0);
    for (k, x) in xs.iter_mut().enumerate().skip(1) {
        *x = DVector::from_column_slice(&[0.1 * k as f64, -1.0]);
    }
    let mut solver = Solver::new(&problem, settings).unwrap();
    let r = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert!(
        r.min_constraint > 0.0,
        "still violated: {}",
        r.min_constraint
    );
    assert!(r.max_gap < 1e-9);
    let expected = dense_barrier_optimum(&problem, 1e-3, settings.barrier.threshold);
    assert_inputs_near(solver.inputs(), &expected, 1e-7);
}
