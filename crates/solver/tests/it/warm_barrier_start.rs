//! Guards: `Solver::solve_warm` starts the interior-point mode at its final
//! barrier weight with the multipliers it is given, and from a converged
//! solution and its own multipliers converges at once to the same optimum;
//! multipliers of the wrong shape, negative or not finite are input errors.

use crate::common::BoxedDoubleIntegrator;
use nalgebra::DVector;
use sbcd_solver::{
    IterationInfo, NoObserver, ObserverAction, Problem, Rollout, Settings, Solver, SolverError,
    Status,
};

#[test]
fn a_warm_barrier_start_from_the_optimum_converges_at_the_final_weight() {
    let problem = BoxedDoubleIntegrator::standard();
    let settings = Settings::default();
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let cold = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(cold.status, Status::Converged);
    assert!(cold.iterations > 3, "the schedule takes several stages");
    let (xs, us) = (solver.states().to_vec(), solver.inputs().to_vec());
    let z: Vec<DVector<f64>> = (0..=problem.horizon())
        .map(|k| solver.multipliers(k).clone())
        .collect();
    assert!(z.iter().any(|z| z.iter().any(|v| *v > 0.0)));

    let mut weights = Vec::new();
    let mut record = |info: &IterationInfo, _: Rollout<'_>| {
        weights.push(info.barrier_weight);
        ObserverAction::Continue
    };
    let warm = solver
        .solve_warm(&problem, &xs, &us, &z, &mut record)
        .unwrap();
    assert_eq!(warm.status, Status::Converged);
    assert!(warm.iterations <= 1, "iterations {}", warm.iterations);
    let last = settings.barrier.final_weight;
    assert!(
        weights.iter().all(|w| w.to_bits() == last.to_bits()),
        "{weights:?}"
    );
    assert!(
        (warm.cost - cold.cost).abs() < 1e-9,
        "{} vs {}",
        warm.cost,
        cold.cost
    );
    for (a, b) in solver.inputs().iter().zip(&us) {
        assert!((a - b).amax() < 1e-9);
    }

    // From the same point the whole schedule takes longer.
    let again = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert!(again.iterations > warm.iterations);
}

#[test]
fn bad_warm_multipliers_are_input_errors() {
    let problem = BoxedDoubleIntegrator::standard();
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let mut obs = NoObserver;
    let good: Vec<DVector<f64>> = (0..=problem.horizon())
        .map(|k| DVector::from_element(problem.num_constraints(k), 1e-3))
        .collect();
    let short = &good[..good.len() - 1];
    assert!(matches!(
        solver.solve_warm(&problem, &xs, &us, short, &mut obs),
        Err(SolverError::WrongLength {
            what: "multipliers",
            ..
        })
    ));
    let mut wrong = good.clone();
    wrong[0] = DVector::zeros(wrong[0].len() + 1);
    assert!(matches!(
        solver.solve_warm(&problem, &xs, &us, &wrong, &mut obs),
        Err(SolverError::WrongDimension {
            what: "multipliers",
            knot: 0,
            ..
        })
    ));
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let mut z = good.clone();
        let k = (0..z.len()).find(|&k| !z[k].is_empty()).unwrap();
        z[k][0] = bad;
        let err = solver
            .solve_warm(&problem, &xs, &us, &z, &mut obs)
            .unwrap_err();
        assert!(
            matches!(err, SolverError::InvalidMultiplier { entry: 0, .. }),
            "{bad}: {err:?}"
        );
    }
    assert!(
        solver
            .solve_warm(&problem, &xs, &us, &good, &mut obs)
            .is_ok()
    );
}
