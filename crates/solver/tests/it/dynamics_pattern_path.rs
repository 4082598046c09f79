//! Guards: a problem that states its dynamics pattern
//! (`Problem::dynamics_pattern`, entries that may be zero at a point
//! included) solves to bitwise the same iterates as without it, where the
//! solver finds the non-zeros itself, and the flop count reads the pattern;
//! a NaN in a stored entry of `F` still ends the solve `NonFinite` (the
//! finite check reads the gathered entries alone).

use nalgebra::{DMatrix, DVector};
use sbcd_solver::benchmarks::{LqrModel, LqrProblem, riccati_flops};
use sbcd_solver::{
    DynamicsPattern, KnotDerivatives, NoObserver, Problem, Settings, Solver, SparsityPattern,
    Status,
};

/// An LQR whose `A` and `B` are mostly zero, with a pattern that also keeps
/// entries which are zero in the matrices; `F_x` entry `(7, 0)` (in the
/// pattern, zero in `A`) is NaN at the poisoned knot.
struct Patterned(LqrProblem, DynamicsPattern, Option<usize>);

impl Problem for Patterned {
    crate::common::delegate_problem!(LqrProblem; but linearize);
    fn linearize(
        &self,
        k: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &mut Self::KnotData,
        out: &mut KnotDerivatives,
    ) {
        self.0.linearize(k, x, u, d, out);
        if self.2 == Some(k) {
            out.fx[(7, 0)] = f64::NAN;
        }
    }
    fn dynamics_pattern(&self, _knot: usize) -> Option<DynamicsPattern> {
        Some(self.1.clone())
    }
}

fn bits(v: &[DVector<f64>]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| x.iter().map(|e| e.to_bits()))
        .collect()
}

#[test]
fn a_stated_pattern_gives_the_same_bits_as_the_search() {
    let (nx, nu) = (25, 27);
    // A = I plus a coupling every 7th entry of the first rows; B = [I 0]
    // plus a few entries. The pattern keeps those and a band of zeros.
    let entry = |i: usize, j: usize| ((i * 3 + j * 5) as f64 * 0.3).sin() * 0.05;
    let coupled = |i: usize, j: usize| i < 6 && (i + j).is_multiple_of(7);
    let mut model = LqrModel::benchmark(nx, nu);
    model.a = DMatrix::from_fn(nx, nx, |i, j| {
        f64::from(u8::from(i == j)) + if coupled(i, j) { entry(i, j) } else { 0.0 }
    });
    model.b += DMatrix::from_fn(nx, nu, |i, j| if coupled(i, j) { entry(j, i) } else { 0.0 });
    let keep_a = |i: usize, j: usize| i == j || coupled(i, j) || (i == 7 && j < 4);
    let keep_b = |i: usize, j: usize| i == j || coupled(i, j) || (i == 9 && j == 26);
    let pattern = DynamicsPattern {
        fx: SparsityPattern::from_fn(nx, nx, keep_a),
        fu: SparsityPattern::from_fn(nx, nu, keep_b),
    };
    let plain = LqrProblem::new(12, model).unwrap();
    let (xs, mut us) = plain.initial_guess();
    // A start off the optimum, so that the solve takes real steps.
    us.iter_mut().for_each(|u| u.as_mut_slice().fill(0.3));
    let patterned = Patterned(plain.clone(), pattern.clone(), None);
    let mut a = Solver::new(&plain, Settings::default()).unwrap();
    let mut b = Solver::new(&patterned, Settings::default()).unwrap();
    let ra = a.solve(&plain, &xs, &us, &mut NoObserver).unwrap();
    let rb = b.solve(&patterned, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(ra.iterations, rb.iterations);
    assert_eq!(ra.cost.to_bits(), rb.cost.to_bits());
    assert_eq!(bits(a.states()), bits(b.states()));
    assert_eq!(bits(a.inputs()), bits(b.inputs()));
    assert_eq!(bits(a.feedforward()), bits(b.feedforward()));
    // The flop count's non-zeros are the pattern's, more than the matrices'.
    let (fa, fb) = (
        riccati_flops(&plain, a.states(), a.inputs()),
        riccati_flops(&patterned, b.states(), b.inputs()),
    );
    assert_eq!(fa.dense.to_bits(), fb.dense.to_bits());
    assert!(fb.structural > fa.structural, "{fa:?} {fb:?}");
}

#[test]
fn a_nan_on_the_pattern_reports_its_knot() {
    let (nx, nu) = (25, 27);
    let plain = LqrProblem::new(12, LqrModel::benchmark(nx, nu)).unwrap();
    let pattern = DynamicsPattern {
        fx: SparsityPattern::from_fn(nx, nx, |i, j| i == j || (i == 7 && j == 0)),
        fu: SparsityPattern::from_fn(nx, nu, |i, j| i == j),
    };
    let poisoned = Patterned(plain.clone(), pattern, Some(5));
    let (xs, us) = plain.initial_guess();
    let mut solver = Solver::new(&poisoned, Settings::default()).unwrap();
    let result = solver.solve(&poisoned, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(result.status, Status::NonFinite { knot: 5 });
}
