//! The SBCD state manifold: `x ⊕ dx`, `x1 ⊖ x0` and their Jacobians.
//!
//! Vector parts (CoM, velocities, momentum, time, end positions) are
//! Euclidean. Each orientation uses world-frame (left) perturbations
//! (docs/problem.md, section 2):
//!
//! ```text
//! q ⊕ δθ  = Exp(δθ) ⊗ q              ∂/∂q = R(Exp(δθ)),  ∂/∂δθ = J_l(δθ)
//! q1 ⊖ q0 = e = Log(q1 ⊗ q0⁻¹)       ∂/∂q1 = J_l⁻¹(e),   ∂/∂q0 = −J_r⁻¹(e)
//! ```
//!
//! The Jacobians are block diagonal: identity on vector parts, one 3×3 block
//! per orientation. Functions work on slices and write into caller buffers;
//! `out` may not alias an input.

use nalgebra::{DMatrix, Matrix3};

use crate::layout::{Layout, point, read_quat, tangent, write_quat};
use crate::so3;

/// Offsets `(point, tangent)` of every orientation: the base, then each end.
fn orientations(layout: &Layout) -> impl Iterator<Item = (usize, usize)> {
    std::iter::once((point::BASE, tangent::BASE)).chain((0..layout.n_ends).map(move |l| {
        (
            layout.point_end(l) + point::END_ORIENTATION,
            layout.tangent_end(l) + tangent::END_ORIENTATION,
        )
    }))
}

/// Offsets `(point, tangent, length)` of every Euclidean run.
fn vector_runs(layout: &Layout) -> impl Iterator<Item = (usize, usize, usize)> {
    // p; v, L, t; then each end's position.
    [
        (point::COM, tangent::COM, 3),
        (point::COM_VELOCITY, tangent::COM_VELOCITY, 7),
    ]
    .into_iter()
    .chain((0..layout.n_ends).map(move |l| {
        (
            layout.point_end(l) + point::END_POSITION,
            layout.tangent_end(l) + tangent::END_POSITION,
            3,
        )
    }))
}

fn read_tangent3(dx: &[f64], o: usize) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(dx[o], dx[o + 1], dx[o + 2])
}

/// `m = s I` through the slice (nalgebra's element iterator is slow).
fn set_scaled_identity(m: &mut DMatrix<f64>, s: f64) {
    m.as_mut_slice().fill(0.0);
    for i in 0..m.nrows().min(m.ncols()) {
        m[(i, i)] = s;
    }
}

fn write_block(m: &mut DMatrix<f64>, r: usize, c: usize, b: &Matrix3<f64>) {
    m.fixed_view_mut::<3, 3>(r, c).copy_from(b);
}

/// `out = x ⊕ dx` (`x`, `out`: points of size `nx`; `dx`: tangent of size `ndx`).
pub fn integrate(layout: &Layout, x: &[f64], dx: &[f64], out: &mut [f64]) {
    debug_assert_eq!(x.len(), layout.nx());
    debug_assert_eq!(dx.len(), layout.ndx());
    debug_assert_eq!(out.len(), layout.nx());
    for (po, to, n) in vector_runs(layout) {
        for i in 0..n {
            out[po + i] = x[po + i] + dx[to + i];
        }
    }
    for (po, to) in orientations(layout) {
        let q = so3::exp(&read_tangent3(dx, to)) * read_quat(x, po);
        write_quat(out, po, &q);
    }
}

/// `out = x1 ⊖ x0`, the tangent at `x0` with `x0 ⊕ out = x1`.
pub fn difference(layout: &Layout, x0: &[f64], x1: &[f64], out: &mut [f64]) {
    debug_assert_eq!(x0.len(), layout.nx());
    debug_assert_eq!(x1.len(), layout.nx());
    debug_assert_eq!(out.len(), layout.ndx());
    for (po, to, n) in vector_runs(layout) {
        for i in 0..n {
            out[to + i] = x1[po + i] - x0[po + i];
        }
    }
    for (po, to) in orientations(layout) {
        let e = so3::log(&(read_quat(x1, po) * read_quat(x0, po).inverse()));
        out[to..to + 3].copy_from_slice(e.as_slice());
    }
}

/// Jacobians of `x ⊕ dx`: `jx = ∂(x ⊕ dx)/∂x`, `jdx = ∂(x ⊕ dx)/∂dx`
/// (both `ndx × ndx`, overwritten).
pub fn integrate_jacobians(
    layout: &Layout,
    dx: &[f64],
    jx: &mut DMatrix<f64>,
    jdx: &mut DMatrix<f64>,
) {
    set_scaled_identity(jx, 1.0);
    set_scaled_identity(jdx, 1.0);
    for (_, to) in orientations(layout) {
        let d = read_tangent3(dx, to);
        write_block(jx, to, to, &so3::rotation_matrix(&so3::exp(&d)));
        write_block(jdx, to, to, &so3::left_jacobian(&d));
    }
}

/// Jacobians of `x1 ⊖ x0`: `j0 = ∂(x1 ⊖ x0)/∂x0`, `j1 = ∂(x1 ⊖ x0)/∂x1`
/// (both `ndx × ndx`, overwritten).
pub fn difference_jacobians(
    layout: &Layout,
    x0: &[f64],
    x1: &[f64],
    j0: &mut DMatrix<f64>,
    j1: &mut DMatrix<f64>,
) {
    set_scaled_identity(j0, -1.0);
    set_scaled_identity(j1, 1.0);
    for (po, to) in orientations(layout) {
        let e = so3::log(&(read_quat(x1, po) * read_quat(x0, po).inverse()));
        write_block(j0, to, to, &(-so3::right_jacobian_inverse(&e)));
        write_block(j1, to, to, &so3::left_jacobian_inverse(&e));
    }
}

/// `∂(x1 ⊖ x0)/∂x1` only, the Jacobian a tracking cost `½ (x ⊖ x_ref)ᵀ W (x ⊖ x_ref)`
/// needs; block diagonal, written into `j1` (`ndx × ndx`, overwritten).
pub fn difference_jacobian_x1(layout: &Layout, x0: &[f64], x1: &[f64], j1: &mut DMatrix<f64>) {
    set_scaled_identity(j1, 1.0);
    for (po, to) in orientations(layout) {
        let e = so3::log(&(read_quat(x1, po) * read_quat(x0, po).inverse()));
        write_block(j1, to, to, &so3::left_jacobian_inverse(&e));
    }
}
