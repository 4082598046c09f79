//! Guards: the closed-loop plant (RK4 of the SBCD ODE in sum form) agrees
//! with the planner's closed form over whole intervals (CoM, velocity and
//! momentum to 1e-6), its base orientation is the limit of the model's
//! sub-stepped midpoint rotation (4× the sub-steps at least halve the
//! gap), it
//! moves the ends as the model does, and a push is a jump of the CoM
//! velocity at the given time; a segment reports the base's largest tilt.

use nalgebra::{DVector, Vector3};
use sbcd_model::check::TransitionSampler;
use sbcd_model::layout::{StateView, point};
use sbcd_model::{ModelParams, RotationScheme, Sbcd, so3};
use sbcd_planner::plant::{Plant, Push, tilt};

#[test]
fn plant_matches_the_closed_form() {
    let mut sampler = TransitionSampler::new(5, 2);
    for i in 0..40 {
        let s = sampler.next_sample();
        let plant = Plant::new(s.robot, s.params.epsilon, 2, 2e-4).unwrap();
        let mut simulated = vec![0.0; s.x.len()];
        plant.simulate_interval(&s.x, &s.u, None, &mut simulated);
        let closed_form = |substeps: usize| {
            // The default (midpoint) scheme: the first-order one is not yet
            // asymptotic at 100 sub-steps on the samples that turn fastest.
            let params = ModelParams {
                rotation_substeps: substeps,
                rotation_scheme: RotationScheme::Midpoint,
                ..s.params
            };
            let model = Sbcd::new(s.robot, params, 2).unwrap();
            let mut data = model.create_data();
            let mut next = vec![0.0; s.x.len()];
            model.step(&s.x, &s.u, &mut data, &mut next);
            next
        };
        let rotation_error = |x: &[f64]| {
            so3::log(&(StateView::new(x).base() * StateView::new(&simulated).base().inverse()))
                .norm()
        };
        let (coarse, closed) = (closed_form(100), closed_form(400));
        let (e100, e400) = (rotation_error(&coarse), rotation_error(&closed));
        assert!(
            e400 <= 0.5 * e100 + 1e-9,
            "sample {i}: rotation error {e100} (100 sub-steps), {e400} (400)"
        );
        let (a, b) = (StateView::new(&closed), StateView::new(&simulated));
        let scale = |v: Vector3<f64>| v.norm().max(1.0);
        assert!(
            (a.com() - b.com()).norm() <= 1e-6 * scale(a.com()),
            "sample {i}: com"
        );
        assert!(
            (a.com_velocity() - b.com_velocity()).norm() <= 1e-6 * scale(a.com_velocity()),
            "sample {i}: velocity"
        );
        assert!(
            (a.angular_momentum() - b.angular_momentum()).norm()
                <= 1e-6 * scale(a.angular_momentum()),
            "sample {i}: momentum"
        );
        for l in 0..2 {
            assert!((a.end_position(l) - b.end_position(l)).norm() < 1e-12);
            assert!(
                so3::log(&(a.end_orientation(l) * b.end_orientation(l).inverse())).norm() < 1e-12
            );
        }
        assert!((a.time() - b.time()).abs() < 1e-12);
    }
}

#[test]
fn a_push_is_a_velocity_jump() {
    let mut sampler = TransitionSampler::new(9, 2);
    let s = sampler.next_sample();
    let plant = Plant::new(s.robot, s.params.epsilon, 2, 1e-3).unwrap();
    let dv = Vector3::new(0.0, 0.3, 0.0);
    let (mut pushed, mut shifted) = (vec![0.0; s.x.len()], vec![0.0; s.x.len()]);
    plant.simulate_interval(
        &s.x,
        &s.u,
        Some(Push {
            at: 0.0,
            velocity_change: dv,
        }),
        &mut pushed,
    );
    let mut x = DVector::from_column_slice(&s.x);
    for i in 0..3 {
        x[point::COM_VELOCITY + i] += dv[i];
    }
    plant.simulate_interval(x.as_slice(), &s.u, None, &mut shifted);
    let e = pushed
        .iter()
        .zip(&shifted)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(e < 1e-12, "push at t = 0 equals a faster start: {e}");
    // A push after the interval's end does nothing.
    let mut late = vec![0.0; s.x.len()];
    let mut plain = vec![0.0; s.x.len()];
    plant.simulate_interval(
        &s.x,
        &s.u,
        Some(Push {
            at: s.u[0] + 1.0,
            velocity_change: dv,
        }),
        &mut late,
    );
    plant.simulate_interval(&s.x, &s.u, None, &mut plain);
    assert_eq!(late, plain);
}

/// The fall test reads the segment's tilt: it is the angle of the base's z
/// axis from the vertical, and the largest over the interval covers both
/// of its ends.
#[test]
fn a_segment_reports_the_largest_base_tilt() {
    for angle in [0.0f64, 0.3, 1.2, 3.0] {
        let (c, s) = ((angle / 2.0).cos(), (angle / 2.0).sin());
        assert!(
            (tilt([c, s, 0.0, 0.0]) - angle).abs() < 1e-12,
            "about x: {angle}"
        );
        assert!(
            (tilt([c, 0.0, s, 0.0]) - angle).abs() < 1e-12,
            "about y: {angle}"
        );
        assert!(
            tilt([c, 0.0, 0.0, s]).abs() < 1e-6,
            "a yaw does not tilt: {angle}"
        );
    }
    let mut sampler = TransitionSampler::new(11, 2);
    for _ in 0..20 {
        let sample = sampler.next_sample();
        let plant = Plant::new(sample.robot, sample.params.epsilon, 2, 2e-4).unwrap();
        let mut end = vec![0.0; sample.x.len()];
        let segment = plant.simulate_interval(&sample.x, &sample.u, None, &mut end);
        let of = |x: &[f64]| {
            tilt([
                x[point::BASE],
                x[point::BASE + 1],
                x[point::BASE + 2],
                x[point::BASE + 3],
            ])
        };
        assert!(segment.max_tilt >= of(&sample.x) - 1e-12);
        assert!(segment.max_tilt >= of(&end) - 1e-9);
    }
}
