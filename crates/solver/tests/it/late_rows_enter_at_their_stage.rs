//! Late rows are inactive placeholders before their barrier stage and
//! ordinary rows from it on: the iterates before it ignore them, and the
//! solve still reaches the constrained optimum with them; entering at the
//! first stage with their threshold unscaled changes nothing, bit for bit.

use crate::common::{BoxedDoubleIntegrator, assert_inputs_near, box_constrained_optimum};
use sbcd_solver::{
    BarrierSettings, IterationInfo, NoObserver, Observer, ObserverAction, Rollout, Settings,
    Solver, Status,
};

/// Per iteration: the barrier weight, the largest input, the smallest
/// lower bound `u_max + u` of the rollout and the smallest row the solver counted.
struct Record {
    u_max: f64,
    seen: Vec<[f64; 4]>,
}

impl Observer for Record {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        let inputs = rollout.inputs.iter().map(|u| u[0]);
        let largest = inputs.clone().fold(f64::MIN, f64::max);
        let lower = inputs.map(|u| self.u_max + u).fold(f64::MAX, f64::min);
        self.seen
            .push([info.barrier_weight, largest, lower, info.min_constraint]);
        ObserverAction::Continue
    }
}

#[test]
fn late_rows_are_placeholders_before_their_stage_and_hold_at_the_end() {
    let problem = BoxedDoubleIntegrator {
        late_upper_bounds: true,
        ..BoxedDoubleIntegrator::standard()
    };
    let settings = Settings {
        barrier: BarrierSettings {
            late_rows_stage: 2,
            ..BarrierSettings::default()
        },
        max_iterations: 300,
        ..Settings::default()
    };
    let (xs, us) = problem.guess(0.0);
    let mut solver = Solver::new(&problem, settings).unwrap();
    let mut record = Record {
        u_max: problem.u_max,
        seen: Vec::new(),
    };
    let r = solver.solve(&problem, &xs, &us, &mut record).unwrap();
    assert_eq!(r.status, Status::Converged);
    assert_inputs_near(solver.inputs(), &box_constrained_optimum(&problem), 1e-5);
    // The first two stages (weights 1e-2, 1e-3): the inputs leave the upper
    // bounds, as the unconstrained optimum does, and the smallest row
    // counted is the smallest lower bound.
    let before: Vec<_> = record.seen.iter().filter(|s| s[0] >= 1e-3).collect();
    assert!(before.iter().any(|s| s[1] > problem.u_max + 1.0));
    assert!(before.iter().all(|s| s[3].to_bits() == s[2].to_bits()));
    // From the third on they count, and at the end they are active.
    let entered = record.seen.iter().find(|s| s[0] < 1e-3).unwrap();
    assert!(
        entered[3] < 0.0,
        "violated upper bounds entering: {entered:?}"
    );
    assert!(r.min_constraint > -1e-6 && r.min_constraint < 1e-3);
    assert!(solver.multipliers(0)[0] > 0.0);
}

#[test]
fn late_rows_entering_at_the_first_stage_unscaled_change_nothing() {
    let plain = BoxedDoubleIntegrator::standard();
    let late = BoxedDoubleIntegrator {
        late_upper_bounds: true,
        ..plain
    };
    let (xs, us) = plain.guess(0.0);
    let mut a = Solver::new(&plain, Settings::default()).unwrap();
    let ra = a.solve(&plain, &xs, &us, &mut NoObserver).unwrap();
    let mut b = Solver::new(&late, Settings::default()).unwrap();
    let rb = b.solve(&late, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(ra.iterations, rb.iterations);
    for (ua, ub) in a.inputs().iter().zip(b.inputs()) {
        assert_eq!(ua[0].to_bits(), ub[0].to_bits());
    }
}
