//! Guards: with `TailGuess::Periodic` a replan that drops an interval warm-
//! starts the knots it rebuilds (the appended one and the last `P − 1` kept
//! ones), each state with the input of its own interval, from the plan one
//! gait period earlier, moved along by the reference's stride, with the
//! time consistent; every other knot and its input is the shifted plan; and
//! a replan inside an interval keeps the plan unchanged but for what is
//! left of the first interval's duration.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{input, point};
use sbcd_planner::{Planner, PlannerSettings, TailGuess};
use sbcd_solver::{IterationInfo, ObserverAction, Rollout};

const PERIOD: usize = 4;

/// The warm start the solver receives (the iterate at the first solve's
/// iteration 0; a retry's, which the cap of one iteration brings, is not it).
#[derive(Default)]
struct FirstIterate {
    states: Vec<DVector<f64>>,
    inputs: Vec<DVector<f64>>,
}

impl sbcd_solver::Observer for FirstIterate {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        if info.iteration == 0 && self.states.is_empty() {
            self.states = rollout.states.to_vec();
            self.inputs = rollout.inputs.to_vec();
        }
        ObserverAction::Continue
    }
}

fn solved_planner() -> Planner {
    let (task, robot) = (Task::seed_walk(6), RobotFile::seed_biped());
    let settings = PlannerSettings {
        tail: TailGuess::Periodic,
        max_iterations: 1,
        ..PlannerSettings::default()
    };
    let mut planner = crate::common::planner(&task, &robot, settings).unwrap();
    assert_eq!(planner.reference().period(), PERIOD);
    planner.solve_cold().unwrap();
    planner
}

fn com(x: &DVector<f64>) -> [f64; 3] {
    [x[point::COM], x[point::COM + 1], x[point::COM + 2]]
}

#[test]
fn rebuilt_knots_repeat_the_plan_one_period_earlier() {
    let mut planner = solved_planner();
    let horizon = planner.states().len() - 1;
    let (old_states, old_inputs) = (planner.states().to_vec(), planner.inputs().to_vec());
    let elapsed = old_inputs[0][input::DURATION];
    let measured = old_states[1].clone();
    let mut first = FirstIterate::default();
    planner
        .replan_with_observer(measured.as_slice(), elapsed, &mut first)
        .unwrap();
    let (states, inputs) = (&first.states, &first.inputs);
    let reference = planner.problem().definition();
    let rebuilt_from = horizon - PERIOD + 1;
    for k in 1..rebuilt_from {
        assert_eq!(states[k], old_states[k + 1], "kept state {k}");
        assert_eq!(inputs[k], old_inputs[k + 1], "kept input {k}");
    }
    for k in rebuilt_from..=horizon {
        let (now, before) = (&states[k], &states[k - PERIOD]);
        let (ref_now, ref_before) = (
            &reference.reference_states[k],
            &reference.reference_states[k - PERIOD],
        );
        for axis in 0..3 {
            let stride = ref_now[point::COM + axis] - ref_before[point::COM + axis];
            let moved = now[point::COM + axis] - before[point::COM + axis];
            assert!(
                (moved - stride).abs() < 1e-12,
                "knot {k}: CoM {:?} vs {:?}, stride {stride}",
                com(now),
                com(before)
            );
        }
        let stride_x = ref_now[point::COM] - ref_before[point::COM];
        assert!(stride_x > 0.3, "knot {k}: the walk moves on ({stride_x})");
        if k < horizon {
            let expected_input = &inputs[k - PERIOD] + &reference.reference_inputs[k]
                - &reference.reference_inputs[k - PERIOD];
            assert!((&inputs[k] - expected_input).amax() < 1e-12, "input {k}");
        }
        let t = states[k - 1][point::TIME] + inputs[k - 1][input::DURATION];
        assert!((now[point::TIME] - t).abs() < 1e-12, "knot {k}: time");
    }
}

#[test]
fn a_replan_inside_an_interval_keeps_the_plan() {
    let mut planner = solved_planner();
    let (old_states, old_inputs) = (planner.states().to_vec(), planner.inputs().to_vec());
    let elapsed = 0.5 * old_inputs[0][input::DURATION];
    let mut first = FirstIterate::default();
    planner
        .replan_with_observer(old_states[0].as_slice(), elapsed, &mut first)
        .unwrap();
    assert_eq!(planner.first_interval(), 0, "nothing dropped");
    assert_eq!(first.states[1..], old_states[1..]);
    assert_eq!(first.inputs[1..], old_inputs[1..]);
    // The first interval keeps what is left of its duration (the CoM has
    // not moved, so neither have its CMP offsets).
    let mut left = old_inputs[0].clone();
    left[input::DURATION] -= elapsed;
    assert_eq!(first.inputs[0], left);
}
