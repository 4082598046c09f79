//! Guards: with the barrier saturated (`barrier.saturation`, slack beyond
//! which a row costs nothing) the seed walk converges to a feasible plan
//! that balances gravity at every interval start within 1.5 % of m g (the
//! seed's table 7) and whose CoM no longer bounces inside the intervals,
//! where SPEC's unbounded barrier pays for the bounce.

mod common;

use nalgebra::DVector;
use sbcd_model::ocp::SbcdProblem;
use sbcd_model::planner::plant::Plant;
use sbcd_model::task::Task;
use sbcd_solver::{Problem, Solver};

/// The largest distance of the CoM height from `nominal` over the whole
/// plan, inside the intervals too (each interval integrated by the RK4
/// plant from its start knot with its input).
fn largest_height_excursion(
    problem: &SbcdProblem,
    solver: &Solver<SbcdProblem>,
    nominal: f64,
) -> f64 {
    let d = problem.definition();
    let plant = Plant::new(d.robot, d.params.epsilon, 2, 1e-3).unwrap();
    let mut end = DVector::zeros(solver.states()[0].len());
    (0..problem.horizon())
        .map(|k| {
            let segment = plant.simulate_interval(
                solver.states()[k].as_slice(),
                solver.inputs()[k].as_slice(),
                None,
                end.as_mut_slice(),
            );
            (segment.min_com_height - nominal)
                .abs()
                .max((segment.max_com_height - nominal).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn saturated_barrier_walk_balances_gravity_without_bouncing() {
    let mut task = Task::seed_walk(12);
    task.barrier.saturation = Some(0.3);
    let (problem, solver) = common::solve_seed_task(&task);
    common::assert_feasible_plan(&problem, &solver);
    common::assert_force_balance(&problem, &solver, 0.015);

    let (spec_problem, spec_solver) = common::solve_seed_task(&Task::seed_walk(12));
    let bounded = largest_height_excursion(&problem, &solver, 0.72);
    let spec = largest_height_excursion(&spec_problem, &spec_solver, 0.72);
    println!("largest CoM height excursion: saturated {bounded:.4} m, SPEC's barrier {spec:.4} m");
    assert!(
        bounded < 0.01,
        "saturated: CoM height leaves 0.72 m by {bounded:.4} m"
    );
    assert!(
        bounded < 0.5 * spec,
        "saturated {bounded:.4} m against SPEC's {spec:.4} m"
    );
}
