//! Guards: the chord stopping test changes what a replan costs, not what it
//! returns. A walk driven through the plant, replanned with and without
//! it, converges in the same iterations to the same plans (to 1e-7: the
//! next window's terminal value then comes from the chord's value
//! gradient and the previous `V_xx`), and the chord test saves the
//! backward pass that confirms convergence in nearly every replan.

use nalgebra::DVector;
use sbcd_model::layout::input;
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings};
use sbcd_solver::{IterationInfo, ObserverAction, Rollout};

fn planner(chord_stopping_test: bool) -> Planner {
    crate::common::cold_walk_planner(PlannerSettings {
        chord_stopping_test,
        ..PlannerSettings::default()
    })
}

/// Replans from `x` after `elapsed`; returns the report's iterations and
/// the backward passes the solve ran.
fn replan(planner: &mut Planner, x: &DVector<f64>, elapsed: f64) -> (usize, usize) {
    let mut backward_passes = 0;
    let mut count = |info: &IterationInfo, _: Rollout<'_>| {
        backward_passes += info.backward_passes;
        ObserverAction::Continue
    };
    let report = planner
        .replan_with_observer(x.as_slice(), elapsed, &mut count)
        .unwrap();
    assert!(report.status.is_converged(), "{report:?}");
    (report.iterations, backward_passes)
}

#[test]
fn the_chord_test_saves_the_confirming_backward_pass() {
    let (mut chord, mut exact) = (planner(true), planner(false));
    let d = chord.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, d.ends.len(), 1e-3).unwrap();
    let mut x = d.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let mut saved = 0;
    for r in 0..12 {
        let u = chord.input_now().clone();
        plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        x.copy_from(&next);
        let (iterations_chord, b_chord) = replan(&mut chord, &x, u[input::DURATION]);
        let (iterations_exact, b_exact) = replan(&mut exact, &x, u[input::DURATION]);
        assert_eq!(iterations_chord, iterations_exact, "replan {r}");
        let inputs = chord.inputs().iter().zip(exact.inputs());
        let states = chord.states().iter().zip(exact.states());
        for (a, b) in inputs.chain(states) {
            assert!((a - b).amax() < 1e-7, "replan {r}: the plans differ");
        }
        assert!(b_chord <= b_exact, "replan {r}");
        saved += usize::from(b_chord + 1 == b_exact);
    }
    // Measured: 11 of the 12 (in one, the chord estimate stayed above the
    // tolerance and the replan's own backward pass confirmed it).
    assert!(saved >= 10, "{saved} of 12 replans saved a backward pass");
}
