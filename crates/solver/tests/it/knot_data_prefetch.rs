//! Guards: the solver asks a problem to prefetch its knot data
//! (`Problem::prefetch_knot_data`) only on horizons whose per-knot blocks
//! outgrow the cache, and a hint changes no value: the solve is bitwise the
//! one of the same problem without it.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::DVector;
use sbcd_solver::benchmarks::{LqrModel, LqrProblem};
use sbcd_solver::{NoObserver, Problem, Settings, Solver};

/// An LQR that counts the hints it is given, and prefetches its own scratch.
struct Hinted(LqrProblem, AtomicUsize);

impl Problem for Hinted {
    crate::common::delegate_problem!(LqrProblem);
    fn prefetch_knot_data(&self, _knot: usize, data: &Self::KnotData) {
        self.1.fetch_add(1, Ordering::Relaxed);
        sbcd_solver::prefetch(std::slice::from_ref(data));
    }
}

fn bits(v: &[DVector<f64>]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| x.iter().map(|e| e.to_bits()))
        .collect()
}

/// Solves the LQR benchmark of `n` knots plain and hinted; returns the hints given.
fn hints_and_same_bits(n: usize) -> usize {
    let plain = LqrProblem::new(n, LqrModel::benchmark(25, 27)).unwrap();
    let (xs, mut us) = plain.initial_guess();
    us.iter_mut().for_each(|u| u.as_mut_slice().fill(0.3));
    let hinted = Hinted(plain.clone(), AtomicUsize::new(0));
    let mut a = Solver::new(&plain, Settings::default()).unwrap();
    let mut b = Solver::new(&hinted, Settings::default()).unwrap();
    let ra = a.solve(&plain, &xs, &us, &mut NoObserver).unwrap();
    let rb = b.solve(&hinted, &xs, &us, &mut NoObserver).unwrap();
    assert_eq!(ra.iterations, rb.iterations);
    assert_eq!(ra.cost.to_bits(), rb.cost.to_bits());
    assert_eq!(bits(a.states()), bits(b.states()));
    assert_eq!(bits(a.inputs()), bits(b.inputs()));
    hinted.1.load(Ordering::Relaxed)
}

#[test]
fn knot_data_is_prefetched_on_long_horizons_only_and_changes_nothing() {
    // 25 states, 27 inputs: about 48 kB of blocks per knot, so 12 knots stay
    // below the 8 MiB gate and 200 knots exceed it.
    assert_eq!(hints_and_same_bits(12), 0);
    assert!(hints_and_same_bits(200) >= 200);
}
