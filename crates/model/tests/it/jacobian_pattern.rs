//! Guards: the sparsity pattern of `F_x`, `F_u` stated in
//! `sbcd_model::pattern` is exact over the derivative check's domain
//! (flight, one and several ends in contact, λ → 0, both rotation schemes):
//! finite-difference Jacobians are zero wherever the pattern says so, the
//! hand-derived ones exactly, and every entry the pattern keeps is non-zero
//! at some sample.

use nalgebra::DMatrix;
use sbcd_model::Sbcd;
use sbcd_model::check::{TransitionSampler, fd_transition_jacobians};
use sbcd_model::layout::Layout;

/// An FD entry counts as non-zero above this, relative to max(1, its column's largest).
const ZERO: f64 = 1e-9;

fn check_pattern(n_ends: usize, samples: usize, seed: u64) {
    let layout = Layout::new(n_ends);
    let (nx, ndx, nu) = (layout.nx(), layout.ndx(), layout.nu());
    let mut sampler = TransitionSampler::new(seed, n_ends);
    let (mut fx, mut fu) = (DMatrix::zeros(ndx, ndx), DMatrix::zeros(ndx, nu));
    let (mut fx_fd, mut fu_fd) = (DMatrix::zeros(ndx, ndx), DMatrix::zeros(ndx, nu));
    let mut f0 = vec![0.0; nx];
    let (mut seen_x, mut seen_u) = (
        DMatrix::from_element(ndx, ndx, false),
        DMatrix::from_element(ndx, nu, false),
    );
    let mut pattern = None;
    for sample in 0..samples {
        let s = sampler.next_sample();
        let model = Sbcd::new(s.robot, s.params, n_ends).unwrap();
        let p = pattern.get_or_insert_with(|| model.jacobian_pattern());
        let mut data = model.create_data();
        model.step_with_jacobians(&s.x, &s.u, &mut data, &mut f0, &mut fx, &mut fu);
        fd_transition_jacobians(&model, &s.x, &s.u, &f0, &mut fx_fd, &mut fu_fd);
        for (name, analytic, fd, keep, seen) in [
            ("F_x", &fx, &fx_fd, &p.fx, &mut seen_x),
            ("F_u", &fu, &fu_fd, &p.fu, &mut seen_u),
        ] {
            for j in 0..fd.ncols() {
                let scale = fd.column(j).amax().max(1.0);
                for i in 0..fd.nrows() {
                    let nonzero = fd[(i, j)].abs() > ZERO * scale;
                    if !keep[(i, j)] {
                        assert!(
                            !nonzero && analytic[(i, j)] == 0.0,
                            "{n_ends} ends, sample {sample}: {name}[({i}, {j})] outside the \
                             pattern is {:e} (fd {:e})",
                            analytic[(i, j)],
                            fd[(i, j)]
                        );
                    }
                    seen[(i, j)] |= nonzero;
                }
            }
        }
    }
    let p = pattern.unwrap();
    assert_eq!(
        seen_x, p.fx,
        "{n_ends} ends: F_x entries the pattern keeps but no sample moved"
    );
    assert_eq!(
        seen_u, p.fu,
        "{n_ends} ends: F_u entries the pattern keeps but no sample moved"
    );
}

#[test]
fn the_pattern_is_exactly_the_finite_difference_non_zeros() {
    check_pattern(2, 200, 20261224);
    check_pattern(3, 60, 7);
}

#[test]
fn the_walks_pattern_keeps_a_fifth_of_the_entries() {
    // Two ends: 130 of 625 entries of F_x and 139 of 675 of F_u.
    let p = sbcd_model::JacobianPattern::new(Layout::new(2));
    let count = |m: &DMatrix<bool>| m.iter().filter(|&&b| b).count();
    assert_eq!((count(&p.fx), count(&p.fu)), (130, 139));
    assert_eq!(p.nonzeros(), 269);
}

/// Guards the linearisation on the pattern alone (`Sbcd::jacobians_on_pattern`,
/// which the problem's linearisation calls without zeroing): into the same
/// matrices call after call, over the derivative check's domain (flight,
/// λ → 0, both rotation schemes), the entries outside the pattern stay
/// exactly zero, and every result is bitwise `Sbcd::jacobians` into fresh
/// zeroed matrices (an entry of the pattern left unwritten would keep the
/// last sample's value).
fn check_pattern_writes(n_ends: usize, samples: usize, seed: u64) {
    let layout = Layout::new(n_ends);
    let (ndx, nu) = (layout.ndx(), layout.nu());
    let mut sampler = TransitionSampler::new(seed, n_ends);
    let (mut fx, mut fu) = (DMatrix::zeros(ndx, ndx), DMatrix::zeros(ndx, nu));
    let p = sbcd_model::JacobianPattern::new(layout);
    let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    for sample in 0..samples {
        let s = sampler.next_sample();
        let model = Sbcd::new(s.robot, s.params, n_ends).unwrap();
        let mut data = model.create_data();
        model.jacobians_on_pattern(&s.x, &s.u, &mut data, &mut fx, &mut fu);
        let (mut fx_dense, mut fu_dense) = (
            DMatrix::from_element(ndx, ndx, f64::NAN),
            DMatrix::from_element(ndx, nu, f64::NAN),
        );
        model.jacobians(
            &s.x,
            &s.u,
            &mut model.create_data(),
            &mut fx_dense,
            &mut fu_dense,
        );
        for (name, on_pattern, dense, keep) in [
            ("F_x", &fx, &fx_dense, &p.fx),
            ("F_u", &fu, &fu_dense, &p.fu),
        ] {
            assert_eq!(
                bits(on_pattern),
                bits(dense),
                "{n_ends} ends, sample {sample}: {name} on the pattern is not the dense one"
            );
            for (v, &k) in on_pattern.iter().zip(keep.iter()) {
                assert!(
                    k || *v == 0.0,
                    "{n_ends} ends, sample {sample}: {name} has {v:e} outside the pattern"
                );
            }
        }
    }
}

#[test]
fn the_linearisation_on_the_pattern_is_the_dense_one_bitwise() {
    check_pattern_writes(2, 200, 20261225);
    check_pattern_writes(4, 40, 11);
}
