//! Models with four ends (two feet, two hands) work: the flat layout has
//! 14 + 7·4 = 42 state and 1 + 13·4 = 53 input numbers, named conversions
//! round-trip, four springs holding the CoM keep it still, and F_x, F_u
//! match finite differences.

use nalgebra::Vector3;
use sbcd_model::check::check_transition_with;
use sbcd_model::layout::StateView;
use sbcd_model::{Input, ModelParams, Robot, Sbcd, State};

#[test]
fn four_end_layout_and_equilibrium() {
    let model = Sbcd::new(Robot::default(), ModelParams::default(), 4).unwrap();
    let layout = model.layout();
    assert_eq!((layout.nx(), layout.ndx(), layout.nu()), (42, 37, 53));
    let mut state = State::zeros(4);
    state.com = Vector3::new(0.0, 0.0, 0.8);
    let corners = [(0.2, 0.15), (0.2, -0.15), (-0.2, 0.15), (-0.2, -0.15)];
    for (end, (x, y)) in state.ends.iter_mut().zip(corners) {
        end.position = Vector3::new(x, y, 0.0);
    }
    let mut input = Input::zeros(4);
    input.duration = 1.5;
    for end in &mut input.ends {
        // Σ λ² (p − p_l) = g: each spring carries a quarter of the weight.
        end.stiffness = (9.81f64 / (4.0 * 0.8)).sqrt();
    }
    let (x, u) = (state.to_flat(), input.to_flat());
    assert_eq!(State::from_flat(&x, 4).unwrap(), state);
    assert_eq!(Input::from_flat(&u, 4).unwrap(), input);
    let mut data = model.create_data();
    let mut x_next = vec![0.0; layout.nx()];
    model.step(&x, &u, &mut data, &mut x_next);
    let next = StateView::new(&x_next);
    assert!((next.com() - state.com).norm() < 1e-10, "{}", next.com());
    assert!(next.com_velocity().norm() < 1e-10);
    assert!(next.angular_momentum().norm() < 1e-10);
}

#[test]
fn four_end_jacobians_match_finite_differences() {
    let report = check_transition_with(300, 44, 4);
    // F_x, F_u, and at three sub-step boundaries the CoM and the base.
    assert_eq!(
        report.blocks.len(),
        13 * 13 + 13 * 21 + 3 * (2 * 13 + 2 * 21)
    );
    assert!(report.coverage.multi_contact > 50);
    assert!(
        report.max_rel_error <= 1e-6,
        "{} {:.3e}",
        report.worst_block,
        report.max_rel_error
    );
}
