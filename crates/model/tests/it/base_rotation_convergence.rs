//! The sub-stepped base rotation converges to the RK4 solution of the
//! rotation ODE q̇ = ½ ω(q, L(t)) ⊗ q, ω = R I⁻¹ (Rᵀ L(t) − L̂), as n_div
//! grows, at the order of its scheme: from n_div = 10 on, the error falls
//! about tenfold per tenfold n_div with the first-order scheme and about
//! a hundredfold with the midpoint scheme.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use sbcd_model::layout::StateView;
use sbcd_model::so3;
use sbcd_model::{Input, ModelParams, Robot, RotationScheme, Sbcd, State};

fn omega(robot: &Robot, q: &UnitQuaternion<f64>, l: &Vector3<f64>) -> Vector3<f64> {
    let r = so3::rotation_matrix(q);
    r * robot.inertia.try_inverse().unwrap() * (r.transpose() * l - robot.momentum_offset)
}

#[test]
fn base_rotation_converges_to_rk4_as_substeps_grow() {
    let robot = Robot {
        mass: 10.0,
        inertia: Matrix3::new(0.25, 0.02, -0.01, 0.02, 0.2, 0.03, -0.01, 0.03, 0.15),
        momentum_offset: Vector3::new(0.05, -0.02, 0.1),
        gravity: 9.81,
    };
    let mut state = State::zeros(2);
    state.com = Vector3::new(0.05, -0.03, 0.72);
    state.base = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
    state.com_velocity = Vector3::new(0.4, 0.1, -0.05);
    state.angular_momentum = Vector3::new(0.05, -0.08, 0.1);
    state.ends[0].position = Vector3::new(0.0, -0.14, 0.0);
    state.ends[1].position = Vector3::new(0.1, 0.14, 0.0);
    let mut input = Input::zeros(2);
    input.duration = 0.8;
    input.ends[0].stiffness = 3.0;
    input.ends[1].stiffness = 2.0;
    input.ends[0].cmp_offset = Vector3::new(0.01, 0.005, 0.0);
    input.ends[1].cmp_offset = Vector3::new(-0.005, 0.01, 0.0);
    input.ends[0].moment = Vector3::new(0.001, -0.002, 0.003);
    let (x, u) = (state.to_flat(), input.to_flat());

    // Reference: RK4 on the quaternion with L(t) from the closed form.
    let model = Sbcd::new(robot, ModelParams::default(), 2).unwrap();
    let l_at = |t: f64| model.centroidal_at(&x, &u, t).angular_momentum;
    // L must actually change over the interval for this test to mean anything.
    assert!(
        (l_at(0.8) - l_at(0.0)).norm() > 0.05,
        "{}",
        (l_at(0.8) - l_at(0.0)).norm()
    );
    let qdot = |q: &Quaternion<f64>, t: f64| {
        let w = omega(&robot, &UnitQuaternion::new_normalize(*q), &l_at(t));
        Quaternion::from_parts(0.0, w) * q * 0.5
    };
    let steps = 20_000;
    let h = input.duration / steps as f64;
    let mut q = *state.base.quaternion();
    for k in 0..steps {
        let t = k as f64 * h;
        let k1 = qdot(&q, t);
        let k2 = qdot(&(q + k1 * (0.5 * h)), t + 0.5 * h);
        let k3 = qdot(&(q + k2 * (0.5 * h)), t + 0.5 * h);
        let k4 = qdot(&(q + k3 * h), t + h);
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    let q_ref = UnitQuaternion::new_normalize(q);

    for (scheme, order) in [
        (RotationScheme::FirstOrder, 1),
        (RotationScheme::Midpoint, 2),
    ] {
        let mut errors = Vec::new();
        for n_div in [1, 10, 100, 1000] {
            let params = ModelParams {
                rotation_substeps: n_div,
                rotation_scheme: scheme,
                ..ModelParams::default()
            };
            let model = Sbcd::new(robot, params, 2).unwrap();
            let mut data = model.create_data();
            let mut x_next = vec![0.0; x.len()];
            model.step(&x, &u, &mut data, &mut x_next);
            let q_model = StateView::new(&x_next).base();
            errors.push(so3::log(&(q_model * q_ref.inverse())).norm());
        }
        eprintln!("{scheme:?}: orientation error vs n_div 1, 10, 100, 1000: {errors:?}");
        for w in errors.windows(2) {
            assert!(
                w[1] < w[0],
                "{scheme:?}: errors {errors:?} do not fall with n_div"
            );
        }
        // Asymptotically of its order: tenfold n_div, 10^order less error
        // (n_div = 1 is not yet asymptotic: it samples L only near the start).
        let expected = 10f64.powi(order);
        for w in errors[1..].windows(2) {
            let ratio = w[0] / w[1];
            assert!(
                (0.5 * expected..2.0 * expected).contains(&ratio),
                "{scheme:?}: errors {errors:?}: ratio {ratio}"
            );
        }
        assert!(errors[3] < 2e-3, "{scheme:?}: {errors:?}");
    }
}
