//! integrate and difference are mutual inverses on the whole SBCD state
//! (x0 ⊕ (x1 ⊖ x0) = x1, (x0 ⊕ dx) ⊖ x0 = dx for rotations below π), their
//! Jacobians match finite differences, and the Jacobians are consistent:
//! ∂(x⊕dx)/∂dx · ∂(x1⊖x0)/∂x1 = I and ∂(x1⊖x0)/∂x0 = −∂(x1⊖x0)/∂x1 · ∂(x⊕dx)/∂x.

use nalgebra::{DMatrix, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_model::check::{TransitionSampler, check_manifold};
use sbcd_model::layout::{Layout, StateView};
use sbcd_model::manifold;

fn random_tangent(rng: &mut StdRng, layout: &Layout) -> Vec<f64> {
    let mut dx: Vec<f64> = (0..layout.ndx())
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    for (name, o, _) in layout.tangent_fields() {
        if name == "base" || name.ends_with("orientation") {
            let v = Vector3::new(dx[o], dx[o + 1], dx[o + 2]);
            let v = v * (rng.random_range(0.0..3.1) / v.norm());
            dx[o..o + 3].copy_from_slice(v.as_slice());
        }
    }
    dx
}

#[test]
fn integrate_and_difference_are_inverses() {
    let layout = Layout::new(2);
    let mut rng = StdRng::seed_from_u64(3);
    let mut sampler = TransitionSampler::new(3, 2);
    let (nx, ndx) = (layout.nx(), layout.ndx());
    let (mut x1, mut back, mut d) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; ndx]);
    for _ in 0..2000 {
        let x0 = sampler.next_sample().x;
        let dx = random_tangent(&mut rng, &layout);
        manifold::integrate(&layout, &x0, &dx, &mut x1);
        manifold::difference(&layout, &x0, &x1, &mut d);
        for i in 0..ndx {
            assert!(
                (d[i] - dx[i]).abs() <= 1e-11,
                "dx[{i}]: {} vs {}",
                d[i],
                dx[i]
            );
        }
        manifold::integrate(&layout, &x0, &d, &mut back);
        let (a, b) = (StateView::new(&back), StateView::new(&x1));
        assert!(a.base().angle_to(&b.base()) <= 1e-12);
        assert!((a.com() - b.com()).norm() <= 1e-12);
        for l in 0..2 {
            assert!(a.end_orientation(l).angle_to(&b.end_orientation(l)) <= 1e-12);
        }
    }
}

#[test]
fn manifold_jacobians_match_finite_differences() {
    let report = check_manifold(500, 17);
    assert_eq!(report.samples, 500);
    assert!(
        report.max_rel_error <= 1e-8,
        "{} {:.3e}",
        report.worst_block,
        report.max_rel_error
    );
}

#[test]
fn manifold_jacobians_are_mutually_consistent() {
    let layout = Layout::new(2);
    let ndx = layout.ndx();
    let mut rng = StdRng::seed_from_u64(9);
    let mut sampler = TransitionSampler::new(9, 2);
    let z = || DMatrix::<f64>::zeros(ndx, ndx);
    let (mut jx, mut jdx, mut j0, mut j1) = (z(), z(), z(), z());
    let mut x1 = vec![0.0; layout.nx()];
    for _ in 0..500 {
        let x0 = sampler.next_sample().x;
        let dx = random_tangent(&mut rng, &layout);
        manifold::integrate(&layout, &x0, &dx, &mut x1);
        manifold::integrate_jacobians(&layout, &dx, &mut jx, &mut jdx);
        manifold::difference_jacobians(&layout, &x0, &x1, &mut j0, &mut j1);
        let eye = DMatrix::<f64>::identity(ndx, ndx);
        assert!((&jdx * &j1 - &eye).amax() <= 1e-9);
        assert!((&j1 * &jdx - &eye).amax() <= 1e-9);
        assert!((&j0 + &j1 * &jx).amax() <= 1e-9);
        let mut only = z();
        manifold::difference_jacobian_x1(&layout, &x0, &x1, &mut only);
        assert!((&only - &j1).amax() <= 1e-15);
    }
}
