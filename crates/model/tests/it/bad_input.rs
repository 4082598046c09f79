//! Bad input at the API boundary (mass ≤ 0, inertia not symmetric positive
//! definite, non-finite parameters, ε ≤ 0, n_div = 0, non-finite state or
//! input values, quaternions far from unit, wrong lengths) returns a typed
//! error naming the field, and never panics.

use nalgebra::{Matrix3, Vector3};
use sbcd_model::{Input, ModelError, ModelParams, Robot, Sbcd, State};

fn field_of(r: Result<Sbcd, ModelError>) -> String {
    let e = r.expect_err("must be rejected");
    // The message names the field too.
    assert!(e.to_string().contains(e.field()), "{e}");
    e.field().to_string()
}

#[test]
fn bad_robots_and_parameters_are_rejected() {
    let ok = Robot::default();
    let p = ModelParams::default();
    assert!(Sbcd::new(ok, p, 2).is_ok());
    for mass in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_eq!(
            field_of(Sbcd::new(Robot { mass, ..ok }, p, 2)),
            "robot.mass"
        );
    }
    let bad_inertia = [
        Matrix3::new(0.25, 0.1, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.15), // not symmetric
        Matrix3::from_diagonal(&Vector3::new(0.25, -0.25, 0.15)),     // indefinite
        Matrix3::zeros(),
        Matrix3::from_diagonal(&Vector3::new(0.25, f64::NAN, 0.15)),
    ];
    for inertia in bad_inertia {
        let r = Sbcd::new(Robot { inertia, ..ok }, p, 2);
        assert!(matches!(r, Err(ModelError::Inertia { .. })), "{r:?}");
        assert_eq!(field_of(r), "robot.inertia");
    }
    let offset = Robot {
        momentum_offset: Vector3::new(0.0, f64::NAN, 0.0),
        ..ok
    };
    assert_eq!(
        field_of(Sbcd::new(offset, p, 2)),
        "robot.momentum_offset[1]"
    );
    assert_eq!(
        field_of(Sbcd::new(
            Robot {
                gravity: f64::NAN,
                ..ok
            },
            p,
            2
        )),
        "robot.gravity"
    );
    for epsilon in [0.0, -1e-6, f64::NAN] {
        assert_eq!(
            field_of(Sbcd::new(ok, ModelParams { epsilon, ..p }, 2)),
            "model.epsilon"
        );
    }
    let r = Sbcd::new(
        ok,
        ModelParams {
            rotation_substeps: 0,
            ..p
        },
        2,
    );
    assert_eq!(field_of(r), "model.rotation_substeps");
}

#[test]
fn bad_states_and_inputs_are_rejected() {
    let model = Sbcd::new(Robot::default(), ModelParams::default(), 2).unwrap();
    let x = State::zeros(2).to_flat();
    let u = Input::zeros(2).to_flat();
    assert!(model.validate_state(&x).is_ok());
    assert!(model.validate_input(&u).is_ok());

    let field = |r: Result<(), ModelError>| r.expect_err("must be rejected").field().to_string();
    let mut bad = x.clone();
    bad[15] = f64::NAN; // ends[0].position[1]
    assert_eq!(field(model.validate_state(&bad)), "ends[0].position[1]");
    let mut bad = x.clone();
    bad[point_of_end_orientation(1)] = 2.0; // norm √5
    let e = State::from_flat(&bad, 2).unwrap_err();
    assert!(matches!(e, ModelError::NotUnitQuaternion { .. }), "{e}");
    assert_eq!(e.field(), "ends[1].orientation");
    let mut bad = x.clone();
    bad[3] = 0.0; // base quaternion all zero
    assert_eq!(field(model.validate_state(&bad)), "base");
    let mut bad = x.clone();
    bad[4] = f64::INFINITY;
    assert_eq!(field(model.validate_state(&bad)), "base[1]");
    let mut bad = x.clone();
    bad[13] = f64::NAN;
    assert_eq!(field(model.validate_state(&bad)), "time");
    assert_eq!(field(model.validate_state(&x[..20])), "state");

    // Slightly off-unit quaternions (e.g. from a file with 5 digits) are renormalised.
    let mut near = x.clone();
    near[3] = 1.00001;
    let s = State::from_flat(&near, 2).unwrap();
    assert!((s.base.quaternion().norm() - 1.0).abs() < 1e-15);

    let mut bad = u.clone();
    bad[1 + 13 + 6] = f64::NAN; // ends[1].stiffness
    assert_eq!(field(model.validate_input(&bad)), "ends[1].stiffness");
    let mut bad = u.clone();
    bad[0] = -0.1;
    assert_eq!(field(model.validate_input(&bad)), "duration");
    let mut bad = u.clone();
    bad[1 + 10] = f64::NEG_INFINITY; // ends[0].moment[0]
    assert_eq!(field(model.validate_input(&bad)), "ends[0].moment[0]");
    assert_eq!(field(model.validate_input(&u[..5])), "input");

    // Named types validate the same way.
    let mut s = State::zeros(2);
    s.com_velocity.y = f64::NAN;
    assert_eq!(field(s.validate()), "com_velocity[1]");
    let mut i = Input::zeros(2);
    i.ends[0].cmp_offset.z = f64::NAN;
    assert_eq!(field(i.validate()), "ends[0].cmp_offset[2]");
    let mut buf = vec![0.0; 3];
    assert_eq!(field(State::zeros(2).write_to(&mut buf)), "state");
}

fn point_of_end_orientation(l: usize) -> usize {
    sbcd_model::layout::Layout::new(2).point_end(l) + sbcd_model::layout::point::END_ORIENTATION
}
