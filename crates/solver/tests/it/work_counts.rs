//! Guards: each iteration reports the backward passes and line-search trial
//! points it ran, the report's totals are their sums, and the counts are
//! the ones the algorithm implies (the LQR's one full step: one trial; a
//! failed factorisation: one more backward pass).

use nalgebra::DMatrix;
use sbcd_solver::benchmarks::{LqrModel, LqrProblem, Unicycle};
use sbcd_solver::{IterationInfo, Observer, ObserverAction, Rollout, Settings, Solver};

/// Sums of the per-iteration counts, and the largest per-iteration ones.
#[derive(Default)]
struct Counts {
    backward_passes: usize,
    trials: usize,
    most_trials: usize,
    initial_reported_work: bool,
}

impl Observer for Counts {
    fn observe(&mut self, info: &IterationInfo, _: Rollout<'_>) -> ObserverAction {
        if info.iteration == 0 {
            self.initial_reported_work |= info.backward_passes > 0 || info.trials > 0;
        }
        self.backward_passes += info.backward_passes;
        self.trials += info.trials;
        self.most_trials = self.most_trials.max(info.trials);
        ObserverAction::Continue
    }
}

#[test]
fn an_lqr_takes_one_trial_and_one_backward_pass_per_iteration() {
    let problem = LqrProblem::benchmark(25, 27, 24);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let mut counts = Counts::default();
    let report = solver.solve(&problem, &xs, &us, &mut counts).unwrap();
    assert_eq!(report.iterations, 2);
    // The first iteration accepts the full step; the second confirms
    // convergence before any trial.
    assert_eq!(report.trials, 1);
    assert_eq!(report.backward_passes, 2);
    assert_eq!(counts.trials, report.trials);
    assert_eq!(counts.backward_passes, report.backward_passes);
    assert!(!counts.initial_reported_work);
}

#[test]
fn per_iteration_counts_sum_to_the_totals() {
    let problem = Unicycle::benchmark(200);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let mut counts = Counts::default();
    let report = solver.solve(&problem, &xs, &us, &mut counts).unwrap();
    assert_eq!(counts.trials, report.trials);
    assert_eq!(counts.backward_passes, report.backward_passes);
    assert!(report.backward_passes >= report.iterations);
    assert!(report.trials >= report.iterations - 1);
    assert!(counts.most_trials >= 1);
    // A second solve starts counting afresh.
    let again = solver
        .solve(&problem, &xs, &us, &mut Counts::default())
        .unwrap();
    assert_eq!(again.trials, report.trials);
    assert_eq!(again.backward_passes, report.backward_passes);
}

#[test]
fn a_failed_factorisation_costs_a_backward_pass() {
    // A negative input weight larger than the terminal state weight makes
    // the last knot's input Hessian indefinite: the factorisation fails at
    // ρ = 0 and is retried with growing ρ within the one iteration allowed.
    let mut model = LqrModel::benchmark(2, 2);
    model.r = -2.0 * DMatrix::identity(2, 2);
    let problem = LqrProblem::new(4, model).unwrap();
    let (xs, us) = problem.initial_guess();
    let settings = Settings {
        max_iterations: 1,
        ..Settings::default()
    };
    let mut solver = Solver::new(&problem, settings).unwrap();
    let mut counts = Counts::default();
    let report = solver.solve(&problem, &xs, &us, &mut counts).unwrap();
    assert_eq!(report.iterations, 1);
    assert!(report.backward_passes > 1, "{report:?}");
    assert_eq!(counts.backward_passes, report.backward_passes);
}
