//! Guards: with the chord stopping test, a solve with rows (the boxed
//! double integrator, interior point) stops at the iterate the confirming
//! backward pass would have accepted, one backward pass sooner, and still
//! reaches the constrained optimum.

use crate::common::{BoxedDoubleIntegrator, assert_inputs_near, box_constrained_optimum};
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn the_chord_test_ends_a_solve_one_backward_pass_sooner() {
    let problem = BoxedDoubleIntegrator::standard();
    let (xs, us) = problem.guess(0.0);
    let solve = |chord_stopping_test| {
        let settings = Settings {
            chord_stopping_test,
            ..Settings::default()
        };
        let mut solver = Solver::new(&problem, settings).unwrap();
        let report = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
        (report, solver.inputs().to_vec())
    };
    let (exact, exact_inputs) = solve(false);
    let (chord, chord_inputs) = solve(true);
    for r in [&exact, &chord] {
        assert_eq!(r.status, Status::Converged);
    }
    assert_eq!(chord.iterations, exact.iterations);
    assert_eq!(chord.backward_passes + 1, exact.backward_passes);
    assert!(chord.last.expected_decrease.abs() <= Settings::default().decrease_tolerance);
    for (a, b) in chord_inputs.iter().zip(&exact_inputs) {
        assert_eq!(a, b, "the same iterate");
    }
    assert_inputs_near(&chord_inputs, &box_constrained_optimum(&problem), 1e-6);
}
