//! Guards: `Solver::value_function` is the last backward pass's quadratic
//! model of the cost-to-go about the states it linearised at: on an LQR
//! (where the model is exact) the optimal cost from a perturbed initial
//! state is `J + V_x·δ + ½ δᵀ V_xx δ` at knot 0, and at the terminal knot
//! the model is the terminal cost's own gradient and Hessian.

use nalgebra::DVector;
use sbcd_solver::benchmarks::LqrProblem;
use sbcd_solver::{NoObserver, Settings, Solver, Status};

#[test]
fn the_lqr_value_function_predicts_the_optimal_cost_from_a_perturbed_start() {
    let problem = LqrProblem::benchmark(6, 4, 12);
    let (xs, us) = problem.initial_guess();
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let base = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(base.status, Status::Converged);
    let (gradient, hessian, point) = {
        let v = solver.value_function(0);
        (v.gradient.clone(), v.hessian.clone(), v.point.clone())
    };
    assert_eq!(point, xs[0], "the model is about the fixed initial state");

    let delta = DVector::from_fn(6, |i, _| {
        0.1 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 }
    });
    let mut moved = xs.clone();
    moved[0] = &xs[0] + &delta;
    let perturbed = solver
        .solve(&problem, &moved, &us, &mut NoObserver)
        .unwrap();
    assert_eq!(perturbed.status, Status::Converged);
    let predicted = base.cost + gradient.dot(&delta) + 0.5 * delta.dot(&(&hessian * &delta));
    assert!(
        (perturbed.cost - predicted).abs() < 1e-8 * (1.0 + perturbed.cost.abs()),
        "{} vs {predicted}",
        perturbed.cost
    );

    // At the terminal knot: ½ xᵀQx + qᵀx about x_N, so V_x = Q x_N + q and V_xx = Q.
    let n = 12;
    let x_n = solver.states()[n].clone();
    let v = solver.value_function(n);
    assert_eq!(*v.point, x_n);
    let model = problem.model();
    assert!((v.gradient - (&model.q * &x_n + &model.q_lin)).amax() < 1e-12);
    assert!((v.hessian - &model.q).amax() < 1e-12);
}
