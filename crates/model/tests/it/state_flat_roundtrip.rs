//! Named states and inputs convert to the flat layout and back
//! unchanged, with every field at the offset layout.rs names.

use nalgebra::{UnitQuaternion, Vector3};
use sbcd_model::layout::{InputView, StateView};
use sbcd_model::{EndInput, EndState, Input, State};

#[test]
fn state_and_input_roundtrip_through_flat_vectors() {
    for n in [0, 1, 2, 4] {
        let state = State {
            com: Vector3::new(0.1, 0.2, 0.7),
            base: UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            com_velocity: Vector3::new(1.0, 2.0, 3.0),
            angular_momentum: Vector3::new(-1.0, 0.5, 0.25),
            time: 4.5,
            ends: (0..n)
                .map(|l| EndState {
                    position: Vector3::new(l as f64, -1.0, 0.5),
                    orientation: UnitQuaternion::from_euler_angles(0.0, 0.1 * l as f64, -0.2),
                })
                .collect(),
        };
        let x = state.to_flat();
        assert_eq!(x.len(), 14 + 7 * n);
        let back = State::from_flat(&x, n).unwrap();
        assert!((back.base.coords - state.base.coords).norm() < 1e-15);
        assert_eq!(back.com, state.com);
        assert_eq!(back.ends.len(), n);
        let view = StateView::new(&x);
        assert_eq!(view.com_velocity(), state.com_velocity);
        assert_eq!(view.angular_momentum(), state.angular_momentum);
        for l in 0..n {
            assert_eq!(view.end_position(l), state.ends[l].position);
            assert!(view.end_orientation(l).angle_to(&state.ends[l].orientation) < 1e-15);
        }

        let input = Input {
            duration: 0.7,
            ends: (0..n)
                .map(|l| EndInput {
                    velocity: Vector3::new(0.1, l as f64, 0.0),
                    angular_velocity: Vector3::new(0.0, 0.2, l as f64),
                    stiffness: 3.0 + l as f64,
                    cmp_offset: Vector3::new(0.01, -0.02, 0.0),
                    moment: Vector3::new(0.001, 0.0, -0.003 * l as f64),
                })
                .collect(),
        };
        let u = input.to_flat();
        assert_eq!(u.len(), 1 + 13 * n);
        assert_eq!(Input::from_flat(&u, n).unwrap(), input);
        let view = InputView::new(&u);
        for l in 0..n {
            assert_eq!(
                view.stiffness(l).to_bits(),
                input.ends[l].stiffness.to_bits()
            );
            assert_eq!(view.moment(l), input.ends[l].moment);
            assert_eq!(view.end_angular_velocity(l), input.ends[l].angular_velocity);
        }
    }
}
