//! Guards: the full dual step of warm replans shortens the replan after a
//! push, not what a replan converges to. A walk driven through the plant
//! and pushed sideways, replanned with and without it, converges in every
//! replan to the same plans (to the stopping tolerance), and the replan
//! that sees the push, whose steps active rows cut short, takes fewer
//! iterations.

use nalgebra::DVector;
use sbcd_model::layout::{input, point};
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings};

/// The replan whose measured state is pushed, and the push (m/s, sideways).
const PUSHED_AT: usize = 4;
const PUSH: f64 = 0.3;

fn planner(full_dual_step: bool) -> Planner {
    crate::common::cold_walk_planner(PlannerSettings {
        full_dual_step,
        ..PlannerSettings::default()
    })
}

#[test]
fn the_full_dual_step_saves_iterations_after_a_push_and_keeps_the_plans() {
    let (mut full, mut damped) = (planner(true), planner(false));
    let d = full.problem().definition();
    let plant = Plant::new(d.robot, d.params.epsilon, d.ends.len(), 1e-3).unwrap();
    let mut x = d.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let (mut iterations_full, mut iterations_damped) = (Vec::new(), Vec::new());
    let mut largest_difference: f64 = 0.0;
    for r in 0..12 {
        let u = full.input_now().clone();
        plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        x.copy_from(&next);
        if r == PUSHED_AT {
            x[point::COM_VELOCITY + 1] += PUSH;
        }
        for (planner, iterations) in [
            (&mut full, &mut iterations_full),
            (&mut damped, &mut iterations_damped),
        ] {
            let report = planner.replan(x.as_slice(), u[input::DURATION]).unwrap();
            assert!(report.status.is_converged(), "replan {r}: {report:?}");
            iterations.push(report.iterations);
        }
        let inputs = full.inputs().iter().zip(damped.inputs());
        let states = full.states().iter().zip(damped.states());
        for (a, b) in inputs.chain(states) {
            largest_difference = largest_difference.max((a - b).amax());
        }
    }
    // Measured (first-order rotation, before the phase clock, no push): 3,
    // 5, 2, 3, 2, 3, … against 3, 6, 2, 5, 2, 6, … iterations: the start-up's
    // steps were cut short by the centre-of-pressure rows of the periodic
    // tail's first interval, whose kept state did not go with its rebuilt
    // input. With the tail's inputs paired with its states the start-up
    // takes 3, 3, 2, 2, … either way, and the push is where the full dual
    // step saves: 3, 3, 2, 2, 26, 7, 2, … against 3, 3, 2, 2, 46, 7, 2, …,
    // the plans 1.2e-4 apart (both planners are fed the full-step plan's
    // τ_0, so the other one's next phase has already run the two plans'
    // difference in τ_0 when it replans).
    let pairs = iterations_full.iter().zip(&iterations_damped);
    assert!(
        pairs.clone().all(|(f, d)| f <= d),
        "{iterations_full:?} against {iterations_damped:?}"
    );
    let total = |v: &[usize]| v.iter().sum::<usize>();
    assert!(
        total(&iterations_full) + 10 <= total(&iterations_damped),
        "{iterations_full:?} against {iterations_damped:?}"
    );
    assert!(
        largest_difference < 1e-3,
        "the plans differ by {largest_difference:e}"
    );
}
