//! Guards: a replan's constraint figures split every row of the horizon in
//! two, the rows the plan can change and the kinematic boxes at knot 0,
//! which the measured state fixes: the smaller of the two is the solver's
//! smallest row, and the measured figure is the boxes of the measured state
//! whatever the input.

use nalgebra::DVector;
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::input;
use sbcd_ocp::constraint;
use sbcd_planner::PlannerSettings;
use sbcd_planner::plant::Plant;
use sbcd_solver::Problem;

#[test]
fn plan_and_measured_rows_cover_the_horizon() {
    let (task, robot) = (Task::seed_walk(12), RobotFile::seed_biped());
    let mut planner = crate::common::planner(&task, &robot, PlannerSettings::default()).unwrap();
    let cold = planner.solve_cold().unwrap();
    // Bitwise: the same rows at the same point.
    assert_eq!(
        cold.min_constraint.to_bits(),
        cold.min_plan_constraint
            .min(cold.min_measured_constraint)
            .to_bits()
    );
    let definition = planner.problem().definition().clone();
    let plant = Plant::new(
        definition.robot,
        definition.params.epsilon,
        definition.ends.len(),
        1e-3,
    )
    .unwrap();
    let mut x = definition.initial_state.clone();
    let mut next = DVector::zeros(x.len());
    let mut saw_a_violated_box = false;
    for replan in 0..4 {
        let u = planner.input_now().clone();
        plant.simulate_interval(x.as_slice(), u.as_slice(), None, next.as_mut_slice());
        x.copy_from(&next);
        if replan == 1 {
            // A base rolled by 0.8 rad puts the feet outside their boxes.
            let base = sbcd_model::layout::read_quat(x.as_slice(), sbcd_model::layout::point::BASE);
            let turned = nalgebra::UnitQuaternion::from_euler_angles(0.8, 0.0, 0.0) * base;
            let at = sbcd_model::layout::point::BASE;
            x.as_mut_slice()[at..at + 4].copy_from_slice(&[turned.w, turned.i, turned.j, turned.k]);
        }
        let report = planner.replan(x.as_slice(), u[input::DURATION]).unwrap();
        // Every row is in one of the two groups.
        assert_eq!(
            report.min_constraint.to_bits(),
            report
                .min_plan_constraint
                .min(report.min_measured_constraint)
                .to_bits(),
            "{report:?}"
        );
        // The measured figure is the boxes of the measured state, with any input.
        let problem = planner.problem();
        let mut data = problem.create_knot_data(0);
        let mut g = DVector::zeros(problem.num_constraints(0));
        let zero_input = DVector::zeros(problem.input_size());
        problem.constraints(0, &x, &zero_input, &mut data, &mut g);
        let boxes = (0..definition.ends.len())
            .flat_map(|l| {
                let first = constraint::end_row(l) + constraint::BOX;
                first..first + 6
            })
            .map(|i| g[i])
            .fold(f64::INFINITY, f64::min);
        assert_eq!(report.min_measured_constraint.to_bits(), boxes.to_bits());
        saw_a_violated_box |= report.min_measured_constraint < 0.0;
    }
    // The rolled base starts a replan outside a box, so the split is exercised.
    assert!(saw_a_violated_box);
}
