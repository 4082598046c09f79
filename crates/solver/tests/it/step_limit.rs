//! Guards: `Settings::max_steps` ends a solve after that many accepted steps
//! with `Status::StepLimit` (a real-time iteration with one), an iteration
//! whose line search failed not counting; 0 is rejected.

use sbcd_solver::benchmarks::Unicycle;
use sbcd_solver::{IterationInfo, ObserverAction, Rollout, Settings, Solver, SolverError, Status};

#[test]
fn one_step_ends_the_solve() {
    let problem = Unicycle::benchmark(50);
    let (xs, us) = problem.initial_guess();
    let settings = Settings {
        max_steps: Some(1),
        ..Settings::default()
    };
    let mut solver = Solver::new(&problem, settings).unwrap();
    let mut steps = Vec::new();
    let mut record = |info: &IterationInfo, _: Rollout<'_>| {
        if info.iteration > 0 {
            steps.push(info.step);
        }
        ObserverAction::Continue
    };
    let report = solver.solve(&problem, &xs, &us, &mut record).unwrap();
    assert_eq!(report.status, Status::StepLimit);
    assert_eq!(report.iterations, steps.len());
    // Every iteration but the last found no step; the last took one.
    assert!(
        steps[..steps.len() - 1].iter().all(|&a| a == 0.0),
        "{steps:?}"
    );
    assert!(*steps.last().unwrap() > 0.0);

    let unlimited = Solver::new(&problem, Settings::default())
        .unwrap()
        .solve(&problem, &xs, &us, &mut sbcd_solver::NoObserver)
        .unwrap();
    assert_eq!(unlimited.status, Status::Converged);
    assert!(unlimited.iterations > report.iterations);
    assert!(report.cost > unlimited.cost);
}

#[test]
fn zero_steps_are_rejected() {
    let settings = Settings {
        max_steps: Some(0),
        ..Settings::default()
    };
    assert!(matches!(
        settings.validate(),
        Err(sbcd_solver::SettingsError {
            field: "max_steps",
            ..
        })
    ));
    let problem = Unicycle::benchmark(5);
    assert!(matches!(
        Solver::new(&problem, settings),
        Err(SolverError::InvalidSettings(_))
    ));
}
