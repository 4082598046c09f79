//! The closed-form CoM position, velocity and angular momentum agree to
//! 1e-9 (relative to max(1, |value|)) with a fine RK4 integration of the
//! model's ODE in its original sum form: m p̈ = Σ f_l − m g + m ε² p and
//! L̇ = Σ (p_l − p) × f_l + η_l with f_l = m λ_l² (p − p_l − r_l).

use nalgebra::Vector3;
use sbcd_model::Sbcd;
use sbcd_model::check::TransitionSampler;
use sbcd_model::layout::{InputView, StateView};

/// One end's held contact: position p_l, stiffness λ_l, CMP offset r_l, scaled moment η̂_l.
type Contact = (Vector3<f64>, f64, Vector3<f64>, Vector3<f64>);

/// The right-hand side of the sum-form ODE for (p, v, L).
fn rhs(y: &[Vector3<f64>; 3], mass: f64, eps: f64, g: f64, ends: &[Contact]) -> [Vector3<f64>; 3] {
    let (p, v) = (y[0], y[1]);
    let mut force = Vector3::new(0.0, 0.0, -mass * g) + p * (mass * eps * eps);
    let mut torque = Vector3::zeros();
    for (pl, lambda, rl, eta_hat) in ends {
        let f = (p - pl - rl) * (mass * lambda * lambda);
        force += f;
        torque += (pl - p).cross(&f) + eta_hat * (mass * lambda * lambda);
    }
    [v, force / mass, torque]
}

fn rk4(
    y0: [Vector3<f64>; 3],
    tau: f64,
    steps: usize,
    f: impl Fn(&[Vector3<f64>; 3]) -> [Vector3<f64>; 3],
) -> [Vector3<f64>; 3] {
    let h = tau / steps as f64;
    let mut y = y0;
    let add = |y: &[Vector3<f64>; 3], k: &[Vector3<f64>; 3], s: f64| {
        [y[0] + k[0] * s, y[1] + k[1] * s, y[2] + k[2] * s]
    };
    for _ in 0..steps {
        let k1 = f(&y);
        let k2 = f(&add(&y, &k1, 0.5 * h));
        let k3 = f(&add(&y, &k2, 0.5 * h));
        let k4 = f(&add(&y, &k3, h));
        for i in 0..3 {
            y[i] += (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0);
        }
    }
    y
}

#[test]
fn closed_form_matches_rk4_of_the_sum_form_ode() {
    let mut sampler = TransitionSampler::new(11, 2);
    let mut worst = 0.0f64;
    let mut in_contact = 0;
    for _ in 0..120 {
        let s = sampler.next_sample();
        let model = Sbcd::new(s.robot, s.params, 2).unwrap();
        let (xs, us) = (StateView::new(&s.x), InputView::new(&s.u));
        let ends: Vec<_> = (0..2)
            .map(|l| {
                (
                    xs.end_position(l),
                    us.stiffness(l),
                    us.cmp_offset(l),
                    us.moment(l),
                )
            })
            .collect();
        in_contact += usize::from(ends.iter().any(|e| e.1 > 0.0));
        let tau = us.duration();
        let exact = model.centroidal_at(&s.x, &s.u, tau);
        let (m, eps, g) = (s.robot.mass, s.params.epsilon, s.robot.gravity);
        let y = rk4(
            [xs.com(), xs.com_velocity(), xs.angular_momentum()],
            tau,
            20_000,
            |y| rhs(y, m, eps, g, &ends),
        );
        for (a, b) in [
            (exact.com, y[0]),
            (exact.com_velocity, y[1]),
            (exact.angular_momentum, y[2]),
        ] {
            for i in 0..3 {
                worst = worst.max((a[i] - b[i]).abs() / b[i].abs().max(1.0));
            }
        }
        // The closed form is what step() writes.
        let mut data = model.create_data();
        let mut x_next = vec![0.0; model.layout().nx()];
        model.step(&s.x, &s.u, &mut data, &mut x_next);
        let next = StateView::new(&x_next);
        assert!((next.com() - exact.com).norm() <= 1e-15 * exact.com.norm().max(1.0));
        assert!(
            (next.angular_momentum() - exact.angular_momentum).norm()
                <= 1e-15 * exact.angular_momentum.norm().max(1.0)
        );
    }
    assert!(in_contact > 60, "{in_contact}");
    assert!(worst <= 1e-9, "worst relative error {worst:.3e}");
}
