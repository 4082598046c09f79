//! Guards: the full dual step of warm replans shortens the receding
//! horizon's start-up, not what a replan converges to. A walk driven
//! through the plant, replanned with and without it, converges in every
//! replan to the same plans (to the stopping tolerance), and the first
//! replans, whose steps an active centre-of-pressure row cuts short, take
//! fewer iterations in all.

use nalgebra::DVector;
use sbcd_model::layout::input;
use sbcd_planner::plant::Plant;
use sbcd_planner::{Planner, PlannerSettings};

fn planner(full_dual_step: bool) -> Planner {
    crate::common::cold_walk_planner(PlannerSettings {
        full_dual_step,
        ..PlannerSettings::default()
    })
}

#[test]
fn the_full_dual_step_saves_start_up_iterations_and_keeps_the_plans() {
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
    // Measured (first-order rotation, before the phase clock): 3, 5, 2, 3,
    // 2, 3, … against 3, 6, 2, 5, 2, 6, … iterations (33 against 43 in
    // all), the plans 8.8e-5 apart. With the midpoint rotation and the
    // phase clock the plans are 3.4e-4 apart: both planners are fed the
    // full-step plan's τ_0, so the other one's next phase has already run
    // the two plans' difference in τ_0 (about 1e-4 s) when it replans.
    let pairs = iterations_full.iter().zip(&iterations_damped);
    assert!(
        pairs.clone().all(|(f, d)| f <= d),
        "{iterations_full:?} against {iterations_damped:?}"
    );
    let total = |v: &[usize]| v.iter().sum::<usize>();
    assert!(
        total(&iterations_full) + 5 <= total(&iterations_damped),
        "{iterations_full:?} against {iterations_damped:?}"
    );
    assert!(
        largest_difference < 1e-3,
        "the plans differ by {largest_difference:e}"
    );
}
