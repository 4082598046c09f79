//! The line search's fraction-to-the-boundary trial
//! (`Settings::boundary_step`): after the full step is rejected, the next
//! trial is the step that keeps the rows that hold at `1 − τ` of their
//! value along the rejected trial's row changes (not a power of ½), and
//! the interior-point solve still reaches the box-constrained optimum.

use crate::common::{BoxedDoubleIntegrator, assert_inputs_near, box_constrained_optimum};
use sbcd_solver::{
    BoundaryStep, ForwardPass, IterationInfo, ObserverAction, Rollout, Settings, Solver, Status,
};

/// The accepted steps of a multiple-shooting solve of the boxed double
/// integrator from inputs `u_guess`, and the solver at its end.
fn solve(
    problem: &BoxedDoubleIntegrator,
    u_guess: f64,
    boundary_step: Option<BoundaryStep>,
) -> (Vec<f64>, Solver<BoxedDoubleIntegrator>) {
    let settings = Settings {
        boundary_step,
        forward_pass: ForwardPass::MultipleShooting,
        ..Settings::default()
    };
    let (xs, us) = problem.guess(u_guess);
    let mut solver = Solver::new(problem, settings).unwrap();
    let mut steps = Vec::new();
    let mut observer = |info: &IterationInfo, _: Rollout<'_>| {
        if info.iteration > 0 && info.step > 0.0 {
            steps.push(info.step);
        }
        ObserverAction::Continue
    };
    let r = solver.solve(problem, &xs, &us, &mut observer).unwrap();
    assert_eq!(r.status, Status::Converged, "{boundary_step:?}");
    assert!(r.min_constraint >= -1e-6, "row {}", r.min_constraint);
    (steps, solver)
}

/// Whether `alpha` is `2^-k` for some `k` (a halved step).
fn halved(alpha: f64) -> bool {
    alpha.log2().fract() == 0.0
}

#[test]
fn the_boundary_trial_replaces_a_halving_and_keeps_the_optimum() {
    let problem = BoxedDoubleIntegrator::standard();
    let expected = box_constrained_optimum(&problem);
    let (plain, _) = solve(&problem, 0.0, None);
    assert!(plain.iter().all(|&a| halved(a)), "{plain:?}");
    let rule = BoundaryStep {
        fraction: 0.99,
        largest_weight: 1.0,
    };
    let (steps, solver) = solve(&problem, 0.0, Some(rule));
    assert!(
        steps.iter().any(|&a| !halved(a) && a > 0.5 && a < 1.0),
        "no boundary trial was accepted: {steps:?}"
    );
    assert_inputs_near(solver.inputs(), &expected, 1e-6);
    // Above its largest weight the rule is off: the halvings come back.
    let off = BoundaryStep {
        largest_weight: 1e-12,
        ..rule
    };
    let (steps, _) = solve(&problem, 0.0, Some(off));
    assert_eq!(steps, plain);
}
