//! Guards: the hull points of `sbcd_model::hull` hold the closed form's CoM
//! path over the whole interval: for every direction `c`, `cᵀ p(s)` at any
//! `s ∈ [0, τ]` is at most the largest `cᵀ` of the start and the hull points
//! (to 1e-9 of the path's size), in stance, in flight (`λ̄ = ε`) and at
//! `λ̄ τ` from 1e-4 to 30.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_model::hull::{ComPoint, com_hull};
use sbcd_model::{Input, ModelParams, Robot, Sbcd, State};

fn r3(rng: &mut StdRng, a: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-a..a),
        rng.random_range(-a..a),
        rng.random_range(-a..a),
    )
}

/// A random two-end interval: the CoM near standing height, the ends near
/// it, a duration log-uniform in `[shortest, 3]` s, stiffnesses zero in
/// `flight` and up to 10 else.
fn random_interval(rng: &mut StdRng, flight: bool, shortest: f64) -> (State, Input) {
    let mut state = State::zeros(2);
    state.com = Vector3::new(0.0, 0.0, 0.7) + r3(rng, 0.3);
    state.com_velocity = r3(rng, 2.0);
    state.ends[0].position = r3(rng, 0.3);
    state.ends[1].position = r3(rng, 0.3);
    let mut input = Input::zeros(2);
    input.duration = (rng.random_range(shortest.ln()..3.0f64.ln())).exp();
    for end in input.ends.iter_mut() {
        end.stiffness = if flight {
            0.0
        } else {
            rng.random_range(0.0..10.0)
        };
        end.cmp_offset = r3(rng, 0.05);
    }
    (state, input)
}

#[test]
fn hull_points_hold_the_com_path() {
    let model = Sbcd::new(Robot::default(), ModelParams::default(), 2).unwrap();
    let mut rng = StdRng::seed_from_u64(29);
    for case in 0..400 {
        let (state, input) = random_interval(&mut rng, case % 4 == 0, 1e-4);
        let (x, u) = (state.to_flat(), input.to_flat());
        let aggregates = model.aggregates(&x, &u);
        let tau = input.duration;
        for pieces in [1, 2, 4] {
            let mut hull = vec![ComPoint::default(); 2 * pieces];
            com_hull(aggregates.stiffness_sq, tau, 0.0, pieces, &mut hull);
            let (p, v, a0) = (state.com, state.com_velocity, aggregates.com_acceleration);
            let mut points: Vec<Vector3<f64>> = hull.iter().map(|h| h.com(&p, &v, &a0)).collect();
            points.push(p);
            let path: Vec<Vector3<f64>> = (0..=200)
                .map(|i| model.centroidal_at(&x, &u, tau * i as f64 / 200.0).com)
                .collect();
            let size = path.iter().map(|q| (q - p).norm()).fold(0.0, f64::max);
            for _ in 0..50 {
                let c = r3(&mut rng, 1.0).normalize();
                let bound = points.iter().map(|q| c.dot(q)).fold(f64::MIN, f64::max);
                for q in &path {
                    assert!(
                        c.dot(q) <= bound + 1e-9 * size.max(1e-9),
                        "case {case}, K = {pieces}, λ̄τ = {:.3e}: path outside the hull by {:e}",
                        aggregates.stiffness * tau,
                        c.dot(q) - bound
                    );
                }
            }
            // The last point is the interval's end, the transition's own.
            let end = model.centroidal_at(&x, &u, tau).com;
            assert!((points[2 * pieces - 1] - end).norm() <= 1e-12 * (1.0 + size));
        }
    }
}

/// Guards: a remainder's hull (a replan `e` seconds into its phase, from
/// the phase's own state at `e`) lies in the phase's hull, so an input that
/// held its rows at the phase's points holds them at the remainder's (the
/// committed phases of the loop): for every direction `c`, the largest `cᵀ`
/// of the remainder's points is at most the phase's (to 1e-9 of the path's
/// size), early and late in the phase, in stance and in flight. The
/// remainder's own points still hold its path.
#[test]
fn a_remainders_hull_lies_in_its_phases() {
    let model = Sbcd::new(Robot::default(), ModelParams::default(), 2).unwrap();
    let mut rng = StdRng::seed_from_u64(2929);
    let pieces = 2;
    for case in 0..400 {
        let (state, input) = random_interval(&mut rng, case % 4 == 0, 1e-3);
        let phase = input.duration;
        let (x, u) = (state.to_flat(), input.to_flat());
        let aggregates = model.aggregates(&x, &u);
        let mut hull = vec![ComPoint::default(); 2 * pieces];
        com_hull(aggregates.stiffness_sq, phase, 0.0, pieces, &mut hull);
        let (p, v, a0) = (state.com, state.com_velocity, aggregates.com_acceleration);
        let mut outer: Vec<Vector3<f64>> = hull.iter().map(|h| h.com(&p, &v, &a0)).collect();
        outer.push(p);
        let size = outer.iter().map(|q| (q - p).norm()).fold(0.0, f64::max);

        // The remainder from the phase's state at e (the ends do not move).
        let elapsed = phase * rng.random_range(0.0..0.99);
        let at = model.centroidal_at(&x, &u, elapsed);
        let mut rest = state.clone();
        rest.com = at.com;
        rest.com_velocity = at.com_velocity;
        let mut rest_input = input.clone();
        rest_input.duration = phase - elapsed;
        let (xr, ur) = (rest.to_flat(), rest_input.to_flat());
        let rest_aggregates = model.aggregates(&xr, &ur);
        com_hull(
            rest_aggregates.stiffness_sq,
            rest_input.duration,
            elapsed,
            pieces,
            &mut hull,
        );
        let a0r = rest_aggregates.com_acceleration;
        let mut inner: Vec<Vector3<f64>> = hull
            .iter()
            .map(|h| h.com(&at.com, &at.com_velocity, &a0r))
            .collect();
        inner.push(at.com);
        let path: Vec<Vector3<f64>> = (0..=200)
            .map(|i| {
                let s = rest_input.duration * i as f64 / 200.0;
                model.centroidal_at(&xr, &ur, s).com
            })
            .collect();
        for _ in 0..50 {
            let c = r3(&mut rng, 1.0).normalize();
            let support =
                |points: &[Vector3<f64>]| points.iter().map(|q| c.dot(q)).fold(f64::MIN, f64::max);
            let (phase_bound, rest_bound) = (support(&outer), support(&inner));
            let tolerance = 1e-9 * size.max(1e-9);
            assert!(
                rest_bound <= phase_bound + tolerance,
                "case {case}, e/T = {:.3}: the remainder's hull leaves the phase's by {:e}",
                elapsed / phase,
                rest_bound - phase_bound
            );
            let path_bound = path.iter().map(|q| c.dot(q)).fold(f64::MIN, f64::max);
            assert!(
                path_bound <= rest_bound + tolerance,
                "case {case}: path outside"
            );
        }
    }
}
