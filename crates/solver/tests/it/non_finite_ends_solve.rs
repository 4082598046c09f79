//! A NaN produced by the problem at the initial guess or at an accepted
//! iterate ends the solve with `NonFinite { knot }` (never `Converged`),
//! while a non-finite trial step only shrinks the line search.

use crate::common::OVERFLOWING;
use nalgebra::DVector;
use sbcd_solver::benchmarks::{LqrKnotData, LqrProblem};
use sbcd_solver::{
    IterationInfo, KnotDerivatives, NoObserver, ObserverAction, Problem, Rollout, Settings, Solver,
    Status,
};

/// The benchmark LQR, poisoned at one knot: `cost` or `linearize` returns NaN there.
struct Poisoned {
    inner: LqrProblem,
    knot: usize,
    in_cost: bool,
}

impl Problem for Poisoned {
    type KnotData = LqrKnotData;
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn state_size(&self) -> usize {
        self.inner.state_size()
    }
    fn tangent_size(&self) -> usize {
        self.inner.tangent_size()
    }
    fn input_size(&self) -> usize {
        self.inner.input_size()
    }
    fn num_constraints(&self, knot: usize) -> usize {
        self.inner.num_constraints(knot)
    }
    fn create_knot_data(&self, knot: usize) -> LqrKnotData {
        self.inner.create_knot_data(knot)
    }
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        self.inner.integrate(x, dx, out)
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        self.inner.difference(x0, x1, out)
    }
    fn step(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut LqrKnotData,
        xn: &mut DVector<f64>,
    ) {
        self.inner.step(k, x, u, d, xn)
    }
    fn cost(&self, k: usize, x: &DVector<f64>, u: &DVector<f64>, d: &mut LqrKnotData) -> f64 {
        if self.in_cost && k == self.knot {
            f64::NAN
        } else {
            self.inner.cost(k, x, u, d)
        }
    }
    fn constraints(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut LqrKnotData,
        g: &mut DVector<f64>,
    ) {
        self.inner.constraints(k, x, u, d, g)
    }
    fn linearize(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut LqrKnotData,
        out: &mut KnotDerivatives,
    ) {
        self.inner.linearize(k, x, u, d, out);
        if !self.in_cost && k == self.knot {
            out.cost_x[0] = f64::NAN;
        }
    }
}

fn solve(problem: &Poisoned) -> Status {
    let (xs, us) = problem.inner.initial_guess();
    let mut solver = Solver::new(problem, Settings::default()).unwrap();
    solver
        .solve(problem, &xs, &us, &mut NoObserver)
        .unwrap()
        .status
}

#[test]
fn nan_cost_at_the_initial_guess_reports_its_knot() {
    let problem = Poisoned {
        inner: LqrProblem::benchmark(3, 2, 8),
        knot: 3,
        in_cost: true,
    };
    assert_eq!(solve(&problem), Status::NonFinite { knot: 3 });
}

#[test]
fn nan_derivative_reports_its_knot() {
    let problem = Poisoned {
        inner: LqrProblem::benchmark(3, 2, 8),
        knot: 5,
        in_cost: false,
    };
    assert_eq!(solve(&problem), Status::NonFinite { knot: 5 });
    let terminal = Poisoned {
        inner: LqrProblem::benchmark(3, 2, 8),
        knot: 8,
        in_cost: false,
    };
    assert_eq!(solve(&terminal), Status::NonFinite { knot: 8 });
}

#[test]
fn a_non_finite_trial_step_is_rejected_and_the_solve_converges() {
    let problem = OVERFLOWING;
    let xs = vec![
        DVector::from_element(1, 0.0),
        DVector::from_element(1, 1e-3),
    ];
    let us = vec![DVector::from_element(1, 0.1)];
    let mut solver = Solver::new(&problem, Settings::default()).unwrap();
    let mut first_step = None;
    let mut observer = |info: &IterationInfo, _: Rollout<'_>| {
        if info.iteration == 1 {
            first_step = Some(info.step);
        }
        ObserverAction::Continue
    };
    let r = solver.solve(&problem, &xs, &us, &mut observer).unwrap();
    assert_eq!(r.status, Status::Converged);
    let step = first_step.unwrap();
    assert!(step > 0.0 && step < 0.1, "first step {step}");
    // Stationarity of ½(u³ − 1)² + ½·10⁻³u²: 3u²(u³ − 1) + 10⁻³u = 0.
    let u = solver.inputs()[0][0];
    assert!(
        (3.0 * u * u * (u.powi(3) - 1.0) + 1e-3 * u).abs() < 1e-6,
        "u = {u}"
    );
}
