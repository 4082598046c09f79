//! In flight (every λ_l = 0) the transition is ballistic: p and v follow
//! p + v τ − ½ g τ² ẑ and v − g τ ẑ to 1e-12 relative, plus only the model's
//! own ε² term (λ̄² = ε², a₀ = ε² p − g: a deviation below
//! ε² τ (1 + τ) (|p| + τ|v| + g τ²), ~4e-11 at τ = 3 s with ε = 1e-6, nothing with
//! ε = 1e-9), and L is bitwise constant.

use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_model::layout::StateView;
use sbcd_model::{Input, ModelParams, Robot, Sbcd, State};

#[test]
fn flight_is_ballistic() {
    let mut rng = StdRng::seed_from_u64(5);
    for (n_div, epsilon) in [(1, 1e-6), (10, 1e-6), (10, 1e-9)] {
        let params = ModelParams {
            rotation_substeps: n_div,
            epsilon,
            ..ModelParams::default()
        };
        let model = Sbcd::new(Robot::default(), params, 2).unwrap();
        let mut data = model.create_data();
        for _ in 0..500 {
            let tau = (rng.random_range((1e-4f64).ln()..3.0f64.ln())).exp();
            let mut r3 = |a: f64| {
                Vector3::new(
                    rng.random_range(-a..a),
                    rng.random_range(-a..a),
                    rng.random_range(-a..a),
                )
            };
            let mut state = State::zeros(2);
            state.com = r3(1.0);
            state.com_velocity = r3(3.0);
            state.angular_momentum = r3(1.0);
            state.ends[0].position = r3(1.0);
            state.ends[1].position = r3(1.0);
            let mut input = Input::zeros(2);
            input.duration = tau;
            for end in &mut input.ends {
                // Offsets and moments must not matter when λ = 0.
                end.cmp_offset = r3(0.2);
                end.moment = r3(0.2);
            }
            let (x, u) = (state.to_flat(), input.to_flat());
            let mut x_next = vec![0.0; x.len()];
            model.step(&x, &u, &mut data, &mut x_next);
            let next = StateView::new(&x_next);
            let g = Vector3::new(0.0, 0.0, 9.81);
            let p = state.com + state.com_velocity * tau - g * (0.5 * tau * tau);
            let v = state.com_velocity - g * tau;
            let model_term = epsilon
                * epsilon
                * tau
                * (1.0 + tau)
                * (state.com.norm() + tau * state.com_velocity.norm() + 9.81 * tau * tau);
            assert!(
                (next.com() - p).norm() <= 1e-12 * p.norm().max(1.0) + model_term,
                "p {} vs {p}",
                next.com()
            );
            assert!(
                (next.com_velocity() - v).norm() <= 1e-12 * v.norm().max(1.0) + model_term,
                "v {} vs {v}",
                next.com_velocity()
            );
            let l = next.angular_momentum();
            for i in 0..3 {
                assert_eq!(
                    l[i].to_bits(),
                    state.angular_momentum[i].to_bits(),
                    "L changed in flight"
                );
            }
        }
    }
}
