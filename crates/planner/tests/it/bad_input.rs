//! Guards: bad input to the planner (a measured state of the wrong size,
//! non-finite or with a non-unit quaternion, a negative or non-finite
//! elapsed time, a deadline ≤ 0 or other settings out of range) is a typed
//! error naming the value, and a rejected replan changes nothing.

use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::point;
use sbcd_planner::{Planner, PlannerError, PlannerSettings};

fn planner() -> Planner {
    let settings = PlannerSettings {
        max_iterations: 2,
        cold_max_iterations: Some(5),
        ..PlannerSettings::default()
    };
    crate::common::planner(&Task::seed_walk(2), &RobotFile::seed_biped(), settings).unwrap()
}

#[test]
fn bad_measured_states_are_typed_errors() {
    let mut p = planner();
    p.solve_cold().unwrap();
    let x = p.states()[1].clone();
    let before_states = p.states().to_vec();
    let before_first = p.first_interval();

    let e = p.replan(&x.as_slice()[..10], 1.0).unwrap_err();
    assert_eq!(
        e,
        PlannerError::StateSize {
            expected: 28,
            got: 10
        }
    );
    assert!(e.to_string().contains("28"), "{e}");

    let mut bad = x.clone();
    bad[point::COM_VELOCITY + 1] = f64::NAN;
    match p.replan(bad.as_slice(), 1.0).unwrap_err() {
        PlannerError::NonFiniteState { entry, value } => {
            assert_eq!(entry, point::COM_VELOCITY + 1);
            assert!(value.is_nan());
        }
        e => panic!("wrong error {e:?}"),
    }
    bad[point::COM_VELOCITY + 1] = f64::INFINITY;
    assert!(matches!(
        p.replan(bad.as_slice(), 1.0),
        Err(PlannerError::NonFiniteState { .. })
    ));

    let mut bad = x.clone();
    bad[point::BASE] = 3.0;
    let e = p.replan(bad.as_slice(), 1.0).unwrap_err();
    assert!(matches!(e, PlannerError::InvalidState(_)), "{e:?}");
    assert!(e.to_string().contains("quaternion"), "{e}");

    // An elapsed time past the window's end (the plan's durations added up).
    for elapsed in [-0.1, f64::NAN, f64::INFINITY, 1e308, 1e4] {
        let e = p.replan(x.as_slice(), elapsed).unwrap_err();
        assert!(
            matches!(e, PlannerError::InvalidElapsedTime { .. }),
            "{e:?}"
        );
    }
    // Nothing moved.
    assert_eq!(p.first_interval(), before_first);
    assert_eq!(p.states(), &before_states[..]);
}

#[test]
fn bad_settings_are_typed_errors() {
    for (deadline, field) in [
        (1e308, "deadline_s"),
        (0.0, "deadline_s"),
        (-1e-3, "deadline_s"),
        (f64::NAN, "deadline_s"),
    ] {
        let settings = PlannerSettings {
            deadline_s: Some(deadline),
            ..PlannerSettings::default()
        };
        let e = crate::common::planner(&Task::seed_walk(2), &RobotFile::seed_biped(), settings)
            .err()
            .expect("must be rejected");
        match e {
            PlannerError::InvalidSetting { field: f, .. } => assert_eq!(f, field),
            e => panic!("wrong error {e:?}"),
        }
        let mut p = planner();
        assert!(p.set_settings(settings).is_err());
        assert_eq!(
            p.settings().deadline_s,
            None,
            "a rejected setting is not kept"
        );
    }
    let zero_iterations = PlannerSettings {
        max_iterations: 0,
        ..PlannerSettings::default()
    };
    assert!(planner().set_settings(zero_iterations).is_err());
    let negative_tolerance = PlannerSettings {
        gap_tolerance: -1.0,
        ..PlannerSettings::default()
    };
    assert!(planner().set_settings(negative_tolerance).is_err());
}

#[test]
fn bad_loop_settings_name_the_value() {
    use sbcd_planner::closed_loop::{ClosedLoop, LoopSettings, RunLength, Schedule};
    use sbcd_planner::plant::Plant;
    for rate in [0.0, -50.0, f64::NAN, f64::INFINITY, 1e4 + 1.0] {
        let p = planner();
        let plant = Plant::of_problem(p.problem().definition()).unwrap();
        let settings = LoopSettings {
            schedule: Schedule::Rate(rate),
            ..LoopSettings::default()
        };
        match ClosedLoop::new(p, plant, settings).err().expect("rejected") {
            PlannerError::InvalidSetting { field, value, .. } => {
                assert_eq!(field, "rate_hz");
                assert!(value.to_bits() == rate.to_bits(), "{value} for {rate}");
            }
            e => panic!("wrong error {e:?}"),
        }
    }
    for tilt in [0.0, -1.0, f64::NAN, 3.2] {
        let settings = LoopSettings {
            fall_tilt: tilt,
            ..LoopSettings::default()
        };
        match settings.validate().expect_err("rejected") {
            PlannerError::InvalidSetting { field, value, .. } => {
                assert_eq!(field, "fall_tilt");
                assert!(value.to_bits() == tilt.to_bits(), "{value} for {tilt}");
            }
            e => panic!("wrong error {e:?}"),
        }
    }
    for length in [
        RunLength::Replans(0),
        RunLength::Replans(usize::MAX),
        RunLength::Duration(f64::NAN),
        RunLength::Duration(1e308),
        RunLength::Duration(-1.0),
    ] {
        assert!(
            length.validate(Schedule::OncePerInterval).is_err(),
            "{length:?}"
        );
    }
    // A run shorter than one tick of its rate would never replan.
    let slow = Schedule::Rate(1e-9);
    match RunLength::Duration(0.5)
        .validate(slow)
        .expect_err("rejected")
    {
        PlannerError::InvalidSetting { field, value, .. } => {
            assert_eq!((field, value), ("duration", 0.5));
        }
        e => panic!("wrong error {e:?}"),
    }
    assert!(
        RunLength::Duration(0.5)
            .validate(Schedule::Rate(2.0))
            .is_ok()
    );
    assert!(RunLength::Replans(1).validate(slow).is_ok());
}
