//! Bad input gives typed errors naming what is wrong: wrong lengths and
//! sizes, non-finite initial state or guess, invalid settings, a problem of
//! other sizes than the solver's workspace, mirrored rows out of place.

use nalgebra::DVector;
use sbcd_solver::benchmarks::{LqrProblem, Unicycle};
use sbcd_solver::{
    BoundaryStep, MirroredRows, NoObserver, Problem, Settings, SettingsError, Solver, SolverError,
};

#[test]
fn wrong_lengths_and_sizes_are_reported() {
    let problem = Unicycle::benchmark(10);
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let (xs, us) = problem.initial_guess();
    let err = solver
        .solve(&problem, &xs[..10], &us, &mut NoObserver)
        .unwrap_err();
    assert_eq!(
        err,
        SolverError::WrongLength {
            what: "states",
            expected: 11,
            got: 10
        }
    );
    let err = solver
        .solve(&problem, &xs, &us[..9], &mut NoObserver)
        .unwrap_err();
    assert_eq!(
        err,
        SolverError::WrongLength {
            what: "inputs",
            expected: 10,
            got: 9
        }
    );
    let mut bad = us.clone();
    bad[4] = DVector::zeros(3);
    let err = solver
        .solve(&problem, &xs, &bad, &mut NoObserver)
        .unwrap_err();
    assert_eq!(
        err,
        SolverError::WrongDimension {
            what: "inputs",
            knot: 4,
            expected: 2,
            got: 3
        }
    );
    assert!(err.to_string().contains("inputs[4]"));
}

#[test]
fn non_finite_initial_state_and_guess_are_reported() {
    let problem = Unicycle::benchmark(10);
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let (mut xs, us) = problem.initial_guess();
    xs[0][1] = f64::NAN;
    match solver
        .solve(&problem, &xs, &us, &mut NoObserver)
        .unwrap_err()
    {
        SolverError::NonFiniteInput {
            what: "states",
            knot: 0,
            entry: 1,
            value,
        } => assert!(value.is_nan()),
        other => panic!("unexpected {other:?}"),
    }
    let (xs, mut us) = problem.initial_guess();
    us[7][0] = f64::INFINITY;
    let err = solver
        .solve(&problem, &xs, &us, &mut NoObserver)
        .unwrap_err();
    assert_eq!(
        err,
        SolverError::NonFiniteInput {
            what: "inputs",
            knot: 7,
            entry: 0,
            value: f64::INFINITY
        }
    );
}

#[test]
fn invalid_settings_name_the_field_and_value() {
    let problem = Unicycle::benchmark(10);
    let err = Solver::new(
        &problem,
        Settings {
            armijo: 1.5,
            ..Settings::default()
        },
    )
    .err()
    .unwrap();
    assert_eq!(
        err,
        SolverError::InvalidSettings(SettingsError {
            field: "armijo",
            value: 1.5,
            requirement: "in (0, 1)"
        })
    );
    let err = Settings {
        regularization_factor: 0.5,
        ..Settings::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!(err.field, "regularization_factor");
    let err = Settings {
        threads: 0,
        ..Settings::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!(err.field, "threads");
    let err = Settings {
        barrier: sbcd_solver::BarrierSettings {
            threshold: -1.0,
            ..Default::default()
        },
        ..Settings::default()
    }
    .validate()
    .unwrap_err();
    assert_eq!((err.field, err.value), ("barrier.threshold", -1.0));
    assert!(err.to_string().contains("barrier.threshold"));
    for threshold_exponent in [0.5, f64::INFINITY, f64::NAN] {
        let err = Settings {
            barrier: sbcd_solver::BarrierSettings {
                threshold_exponent,
                ..Default::default()
            },
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(
            err.field, "barrier.threshold_exponent",
            "{threshold_exponent}"
        );
    }
    for late_rows_threshold_scale in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        let err = Settings {
            barrier: sbcd_solver::BarrierSettings {
                late_rows_threshold_scale,
                ..Default::default()
            },
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, "barrier.late_rows_threshold_scale");
    }
    for late_rows_threshold_exponent in [0.5, f64::INFINITY, f64::NAN] {
        let err = Settings {
            barrier: sbcd_solver::BarrierSettings {
                late_rows_threshold_exponent,
                ..Default::default()
            },
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, "barrier.late_rows_threshold_exponent");
    }
    for final_weight in [0.0, 1.0, f64::INFINITY, f64::NAN] {
        let err = Settings {
            barrier: sbcd_solver::BarrierSettings {
                final_weight,
                ..Default::default()
            },
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, "barrier.final_weight", "{final_weight}");
    }
    for growth in [1.0, 0.5, f64::INFINITY, f64::NAN] {
        let err = Settings {
            step_growth: Some(growth),
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, "step_growth", "{growth}");
    }
    let bad_boundary = [
        (0.0, 1.0, "boundary_step.fraction"),
        (1.0, 1.0, "boundary_step.fraction"),
        (f64::NAN, 1.0, "boundary_step.fraction"),
        (0.99, 0.0, "boundary_step.largest_weight"),
        (0.99, f64::INFINITY, "boundary_step.largest_weight"),
    ];
    for (fraction, largest_weight, field) in bad_boundary {
        let err = Settings {
            boundary_step: Some(BoundaryStep {
                fraction,
                largest_weight,
            }),
            ..Settings::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, field, "{fraction}, {largest_weight}");
    }
    assert!(
        Settings {
            step_growth: Some(2.0),
            ..Settings::default()
        }
        .validate()
        .is_ok()
    );
    assert!(Settings::default().validate().is_ok());
}

#[test]
fn a_problem_of_other_sizes_is_rejected() {
    let problem = LqrProblem::benchmark(3, 2, 10);
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let longer = LqrProblem::benchmark(3, 2, 12);
    let (xs, us) = longer.initial_guess();
    let err = solver
        .solve(&longer, &xs, &us, &mut NoObserver)
        .unwrap_err();
    assert_eq!(
        err,
        SolverError::ProblemMismatch {
            what: "horizon",
            expected: 10,
            got: 12
        }
    );
    let wider = LqrProblem::benchmark(3, 4, 10);
    let (xs, us) = wider.initial_guess();
    let err = solver.solve(&wider, &xs, &us, &mut NoObserver).unwrap_err();
    assert_eq!(
        err,
        SolverError::ProblemMismatch {
            what: "input_size",
            expected: 2,
            got: 4
        }
    );
}

#[test]
fn an_empty_horizon_is_rejected() {
    let problem = LqrProblem::benchmark(3, 2, 0);
    let err = Solver::new(&problem, Settings::default()).err().unwrap();
    assert!(matches!(
        err,
        SolverError::InvalidProblem {
            what: "horizon",
            value: 0,
            ..
        }
    ));
}

/// The boxed double integrator (rows `u_max − u`, `u_max + u`: a mirrored
/// pair) declaring `pair` as its mirrored rows at every running knot.
struct DeclaredPair(
    crate::common::BoxedDoubleIntegrator,
    sbcd_solver::MirroredRows,
);

impl Problem for DeclaredPair {
    crate::common::delegate_problem!(crate::common::BoxedDoubleIntegrator);
    fn mirrored_rows(&self, knot: usize) -> &[MirroredRows] {
        if knot < self.0.horizon {
            std::slice::from_ref(&self.1)
        } else {
            &[]
        }
    }
}

#[test]
fn mirrored_rows_past_the_rows_or_empty_are_refused() {
    let boxed = crate::common::BoxedDoubleIntegrator::standard();
    let pair = |first, count| DeclaredPair(boxed, MirroredRows { first, count });
    assert!(Solver::new(&pair(0, 1), Settings::default()).is_ok());
    for (first, count) in [(1, 1), (0, 2), (0, 0)] {
        let problem = pair(first, count);
        assert_eq!(problem.num_constraints(0), 2);
        match Solver::new(&problem, Settings::default()) {
            Err(SolverError::InvalidProblem { what, value, .. }) => {
                assert_eq!((what, value), ("mirrored_rows", first));
            }
            other => panic!("({first}, {count}): {:?}", other.err()),
        }
    }
}
