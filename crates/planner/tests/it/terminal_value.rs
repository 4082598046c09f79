//! Guards: after a shift the window's terminal cost is the previous solve's
//! value function one gait period before the new terminal knot, centred at
//! the new terminal reference plus that knot's offset from its own
//! reference; the cold solve (without terminal rounds) and
//! `TerminalCost::Tracking` keep the task's terminal tracking; and with the
//! value function, steady replans from the plan's own prediction converge
//! in fewer iterations than with the tracking term.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::input;
use sbcd_planner::{Planner, PlannerSettings, TerminalCost};
use sbcd_solver::Problem;

fn planner(terminal: TerminalCost, cold_terminal_rounds: usize) -> Planner {
    let settings = PlannerSettings {
        terminal,
        cold_terminal_rounds,
        ..PlannerSettings::default()
    };
    let mut p =
        crate::common::planner(&Task::seed_walk(12), &RobotFile::seed_biped(), settings).unwrap();
    assert!(p.solve_cold().unwrap().status.is_converged());
    p
}

#[test]
fn the_terminal_cost_is_the_value_function_one_period_back() {
    let mut p = planner(TerminalCost::ValueFunction, 0);
    assert!(
        p.problem().terminal_value_center().is_none(),
        "cold: tracking"
    );
    let (horizon, period) = (p.states().len() - 1, p.reference().period());
    let src = horizon + 1 - period;
    let (old_state, old_reference) = (
        p.states()[src].clone(),
        p.problem().definition().reference_states[src].clone(),
    );
    let measured = p.states()[1].as_slice().to_vec();
    let elapsed = p.inputs()[0][input::DURATION];
    let report = p.replan(&measured, elapsed).unwrap();
    assert_eq!(report.dropped_intervals, 1);

    let problem = p.problem();
    let mut offset = DVector::zeros(problem.tangent_size());
    problem.difference(&old_reference, &old_state, &mut offset);
    let mut expected = DVector::zeros(problem.state_size());
    problem.integrate(
        &problem.definition().reference_states[horizon],
        &offset,
        &mut expected,
    );
    let center = problem.terminal_value_center().expect("a terminal value");
    assert!(
        (center - &expected).amax() < 1e-12,
        "{center} vs {expected}"
    );
}

#[test]
fn tracking_keeps_the_terminal_tracking_term() {
    let mut p = planner(TerminalCost::Tracking, 3);
    let measured = p.states()[1].as_slice().to_vec();
    let elapsed = p.inputs()[0][input::DURATION];
    p.replan(&measured, elapsed).unwrap();
    assert!(p.problem().terminal_value_center().is_none());
    // Terminal rounds belong to the value function.
    let rounds = planner(TerminalCost::ValueFunction, 3);
    assert!(rounds.problem().terminal_value_center().is_some());
}

/// Iterations of `replans` steady replans from the plan's own next state.
fn steady_iterations(terminal: TerminalCost, replans: usize) -> Vec<usize> {
    let mut p = planner(terminal, 0);
    (0..replans)
        .map(|_| {
            let measured = p.states()[1].as_slice().to_vec();
            let elapsed = p.inputs()[0][input::DURATION];
            let report = p.replan(&measured, elapsed).unwrap();
            assert!(report.status.is_converged(), "{report:?}");
            report.iterations
        })
        .collect()
}

/// On the seed walk's window (N = 24).
#[test]
fn value_function_replans_take_fewer_iterations() {
    let value = steady_iterations(TerminalCost::ValueFunction, 12);
    let tracking = steady_iterations(TerminalCost::Tracking, 12);
    let (v, t): (usize, usize) = (value.iter().sum(), tracking.iter().sum());
    assert!(2 * v < t, "{value:?} vs {tracking:?}");
    assert!(value[8..].iter().all(|&i| i <= 2), "{value:?}");
}
