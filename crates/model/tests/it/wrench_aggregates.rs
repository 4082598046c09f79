//! The aggregates reproduce the sum form of the dynamics: m a₀ = Σ f_l −
//! m g + m ε² p, and m (a₀ × r̄ + η̄) = Σ (p_l − p) × f_l + η_l (the SBCD
//! momentum rate equals the true moment of the end wrenches about the CoM);
//! the seed's robot standing with both springs at λ² = g/(2h) carries half
//! its weight on each foot.

use nalgebra::Vector3;
use sbcd_model::check::TransitionSampler;
use sbcd_model::layout::{InputView, StateView};
use sbcd_model::wrench::{Wrench, end_wrenches};
use sbcd_model::{Aggregates, Input, State, end_wrench};

#[test]
fn aggregates_match_the_sum_form() {
    let mut sampler = TransitionSampler::new(21, 2);
    for _ in 0..1000 {
        let s = sampler.next_sample();
        let (m, eps, g) = (s.robot.mass, s.params.epsilon, s.robot.gravity);
        let agg = Aggregates::new(&s.x, &s.u, eps, g);
        let (xs, us) = (StateView::new(&s.x), InputView::new(&s.u));
        let p = xs.com();
        let mut w = [Wrench {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
        }; 2];
        end_wrenches(m, &s.x, &s.u, &mut w);
        let mut force = Vector3::new(0.0, 0.0, -m * g) + p * (m * eps * eps);
        let mut torque = Vector3::zeros();
        for l in 0..2 {
            force += w[l].force;
            torque += (xs.end_position(l) - p).cross(&w[l].force) + w[l].moment;
        }
        let scale = force.norm().max(m);
        assert!((agg.com_acceleration * m - force).norm() <= 1e-12 * scale);
        let rate = (agg.com_acceleration.cross(&agg.cmp_offset) + agg.moment) * m;
        let tscale =
            torque.norm().max(1.0) + m * agg.weighted_position.norm() * agg.cmp_offset.norm();
        assert!(
            (rate - torque).norm() <= 1e-12 * tscale,
            "{rate} vs {torque}"
        );
        let lam_sq: f64 = (0..2).map(|l| us.stiffness(l).powi(2)).sum();
        assert!((agg.stiffness_sq - lam_sq - eps * eps).abs() <= 1e-15 * agg.stiffness_sq);
        assert!(
            (agg.stiffness * agg.stiffness - agg.stiffness_sq).abs() <= 1e-14 * agg.stiffness_sq
        );
    }
}

#[test]
fn standing_still_splits_the_weight() {
    let mut state = State::zeros(2);
    state.com = Vector3::new(0.0, 0.0, 0.72);
    state.ends[0].position = Vector3::new(0.0, -0.14, 0.0);
    state.ends[1].position = Vector3::new(0.0, 0.14, 0.0);
    let lambda = (9.81f64 / (2.0 * 0.72)).sqrt();
    let mut input = Input::zeros(2);
    input.duration = 1.0;
    input.ends.iter_mut().for_each(|e| e.stiffness = lambda);
    for l in 0..2 {
        let w = end_wrench(
            10.0,
            &state.com,
            &state.ends[l].position,
            lambda,
            &Vector3::zeros(),
            &Vector3::zeros(),
        );
        assert!((w.force.z - 49.05).abs() < 1e-10, "{}", w.force);
        // Force line through the CoM: f_y = ±49.05 · 0.14 / 0.72.
        assert!((w.force.y.abs() - 49.05 * 0.14 / 0.72).abs() < 1e-10);
    }
    let agg = Aggregates::new(&state.to_flat(), &input.to_flat(), 1e-6, 9.81);
    assert!(agg.com_acceleration.norm() < 1e-10);
}
