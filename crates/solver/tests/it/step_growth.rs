//! A line search that starts at twice the last accepted step
//! (`Settings::step_growth`) reaches the same stationary point as one that
//! starts at the full step; after a step the model overrated the next one
//! is at most twice as long, and after a very successful one it is the full
//! step again (so Newton's quadratic convergence near a solution is kept).

use crate::common::{OVERFLOWING, ScalarProblem, UNREACHABLE_SINE};
use nalgebra::DVector;
use sbcd_solver::{IterationInfo, ObserverAction, Rollout, Settings, Solver, Status};

/// Accepted steps `(α, actual decrease, predicted decrease)` and the final
/// input, from `u_0`.
fn solve(problem: ScalarProblem, u0: f64, step_growth: Option<f64>) -> (Vec<(f64, f64, f64)>, f64) {
    let xs = vec![
        DVector::from_element(1, 0.0),
        DVector::from_element(1, (problem.f)(u0)),
    ];
    let us = vec![DVector::from_element(1, u0)];
    let settings = Settings {
        step_growth,
        ..Settings::default()
    };
    let mut solver = Solver::new(&problem, settings).unwrap();
    let mut steps = Vec::new();
    let mut observer = |info: &IterationInfo, _: Rollout<'_>| {
        if info.iteration > 0 && info.step > 0.0 {
            steps.push((info.step, info.actual_decrease, info.expected_decrease));
        }
        ObserverAction::Continue
    };
    let r = solver.solve(&problem, &xs, &us, &mut observer).unwrap();
    assert_eq!(r.status, Status::Converged, "{step_growth:?}");
    (steps, solver.inputs()[0][0])
}

/// Stationarity of `½(f(u) − target)² + ½·10⁻³u²`.
fn gradient(p: ScalarProblem, u: f64) -> f64 {
    ((p.f)(u) - p.target) * (p.df)(u) + 1e-3 * u
}

#[test]
fn after_an_overrated_step_the_next_is_at_most_twice_as_long() {
    let p = UNREACHABLE_SINE;
    let (_, u_one) = solve(p, 0.2, None);
    let (grown, u_grown) = solve(p, 0.2, Some(2.0));
    assert!(gradient(p, u_one).abs() < 1e-5 && gradient(p, u_grown).abs() < 1e-5);
    assert!((u_one - u_grown).abs() < 1e-4, "{u_one} against {u_grown}");
    let mut limited = 0;
    for pair in grown.windows(2) {
        let ((before, actual, predicted), (after, _, _)) = (pair[0], pair[1]);
        if actual < 0.75 * predicted {
            assert!(after <= 2.0 * before, "{before} then {after}: {grown:?}");
            limited += 1;
        }
    }
    assert!(limited > 0, "no step was overrated: {grown:?}");
}

#[test]
fn after_a_very_successful_short_step_the_full_step_is_tried() {
    // From u = 0.1 the full step overflows and 1/16 is accepted with 16
    // times the predicted decrease: the next search starts at 1, so the
    // solve ends on full Newton steps as without growth.
    let p = OVERFLOWING;
    let (grown, u) = solve(p, 0.1, Some(2.0));
    assert!(
        grown[0].0 < 0.1 && grown[0].1 >= 0.75 * grown[0].2,
        "{grown:?}"
    );
    assert!(grown[1].0 >= 1.0, "{grown:?}");
    assert!(gradient(p, u).abs() < 1e-6, "u = {u}");
}
