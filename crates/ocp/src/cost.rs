//! Task-tracking and complementarity costs with gradients and Gauss-Newton
//! Hessians in tangent coordinates.
//!
//! The state error is `e = x ⊖ x^ref`. On a linear block `∂e/∂δx = I`; on an
//! orientation block `e = Log(q ⊗ q_ref⁻¹)` and a left perturbation
//! `q → Exp(δ) ⊗ q` moves it by `J_l⁻¹(e) δ` to first order, where `J_l` is
//! the left Jacobian of SO(3). The weights are the diagonal of the
//! quadratic form: the cost `½ Σ w_i e_i²` has gradient `Jᵀ (w ∘ e)` and
//! Gauss-Newton Hessian `Jᵀ diag(w) J`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::contact::{ContactSequence, Surface};
use sbcd_model::layout::{Layout, input, point, read_quat, read_vec3, tangent};
use sbcd_model::so3;

/// Gradient and Gauss-Newton Hessian accumulators of one knot.
pub struct CostDerivatives<'a> {
    /// Gradient with respect to the state tangent (added to).
    pub x: &'a mut DVector<f64>,
    /// Gradient with respect to the input (added to).
    pub u: &'a mut DVector<f64>,
    /// Hessian block `∂²/∂x²` (added to).
    pub xx: &'a mut DMatrix<f64>,
    /// Hessian block `∂²/∂u²` (added to).
    pub uu: &'a mut DMatrix<f64>,
}

/// The linear (vector-space) blocks of the state: (point offset, tangent
/// offset, length) before the ends.
const LINEAR_BLOCKS: [(usize, usize, usize); 4] = [
    (point::COM, tangent::COM, 3),
    (point::COM_VELOCITY, tangent::COM_VELOCITY, 3),
    (point::ANGULAR_MOMENTUM, tangent::ANGULAR_MOMENTUM, 3),
    (point::TIME, tangent::TIME, 1),
];

/// `½ (x ⊖ x_ref)ᵀ diag(w) (x ⊖ x_ref)`, adding its gradient and Gauss-Newton Hessian
/// into `derivatives` when given.
pub fn state_tracking(
    layout: &Layout,
    x: &[f64],
    x_ref: &[f64],
    w: &[f64],
    mut derivatives: Option<(&mut DVector<f64>, &mut DMatrix<f64>)>,
) -> f64 {
    let mut value = 0.0;
    let mut linear = |pt: usize, tg: usize, len: usize, value: &mut f64| {
        for i in 0..len {
            let e = x[pt + i] - x_ref[pt + i];
            let wi = w[tg + i];
            *value += 0.5 * wi * e * e;
            if let Some((g, h)) = derivatives.as_mut() {
                g[tg + i] += wi * e;
                h[(tg + i, tg + i)] += wi;
            }
        }
    };
    for (pt, tg, len) in LINEAR_BLOCKS {
        linear(pt, tg, len, &mut value);
    }
    for l in 0..layout.n_ends {
        let pt = layout.point_end(l) + point::END_POSITION;
        let tg = layout.tangent_end(l) + tangent::END_POSITION;
        linear(pt, tg, 3, &mut value);
    }
    let mut rotations = |pt: usize, tg: usize, value: &mut f64| {
        let q = read_quat(x, pt);
        let q_ref = read_quat(x_ref, pt);
        let e = so3::log(&(q * q_ref.inverse()));
        let w3 = Vector3::new(w[tg], w[tg + 1], w[tg + 2]);
        let weighted = w3.component_mul(&e);
        *value += 0.5 * e.dot(&weighted);
        if let Some((g, h)) = derivatives.as_mut() {
            let jacobian = so3::left_jacobian_inverse(&e);
            let grad = jacobian.transpose() * weighted;
            let hess = jacobian.transpose() * Matrix3::from_diagonal(&w3) * jacobian;
            for i in 0..3 {
                g[tg + i] += grad[i];
                for j in 0..3 {
                    h[(tg + i, tg + j)] += hess[(i, j)];
                }
            }
        }
    };
    rotations(point::BASE, tangent::BASE, &mut value);
    for l in 0..layout.n_ends {
        rotations(
            layout.point_end(l) + point::END_ORIENTATION,
            layout.tangent_end(l) + tangent::END_ORIENTATION,
            &mut value,
        );
    }
    value
}

/// `½ (u − u_ref)ᵀ diag(w) (u − u_ref)`, adding its gradient and Hessian when
/// given; `elapsed` seconds of the interval ran before it (the phase clock),
/// so the duration's error is `elapsed + τ − τ_ref`.
pub fn input_tracking(
    u: &[f64],
    u_ref: &[f64],
    w: &[f64],
    elapsed: f64,
    derivatives: Option<(&mut DVector<f64>, &mut DMatrix<f64>)>,
) -> f64 {
    // The duration entry tracks the whole phase, `elapsed + τ`.
    let error = |i: usize| u[i] - u_ref[i] + if i == input::DURATION { elapsed } else { 0.0 };
    let mut value = 0.0;
    match derivatives {
        Some((g, h)) => {
            for i in 0..u.len() {
                let e = error(i);
                value += 0.5 * w[i] * e * e;
                g[i] += w[i] * e;
                h[(i, i)] += w[i];
            }
        }
        None => {
            for i in 0..u.len() {
                let e = error(i);
                value += 0.5 * w[i] * e * e;
            }
        }
    }
    value
}

/// The contact-complementarity term of a problem: its contacts, surfaces
/// and weight `w_c`.
#[derive(Clone, Copy)]
pub struct Complementarity<'a> {
    /// The flat layout.
    pub layout: &'a Layout,
    /// Contact state per interval and end.
    pub contacts: &'a ContactSequence,
    /// The surfaces the contacts name.
    pub surfaces: &'a [Surface],
    /// `w_c` (the term is scaled by `w_c²`).
    pub weight: f64,
}

/// The contact-complementarity cost of interval `interval` (no ½): an end
/// on surface `i` is pulled onto its plane and held still; an end in the
/// air has its stiffness driven to zero.
pub fn complementarity(
    term: Complementarity<'_>,
    interval: usize,
    x: &[f64],
    u: &[f64],
    mut derivatives: Option<CostDerivatives<'_>>,
) -> f64 {
    let Complementarity {
        layout,
        contacts,
        surfaces,
        weight,
    } = term;
    let w2 = weight * weight;
    let mut value = 0.0;
    for l in 0..layout.n_ends {
        let iu = layout.input_end(l);
        match contacts.surface(interval, l) {
            Some(surface_index) => {
                let surface = &surfaces[surface_index];
                let tg = layout.tangent_end(l) + tangent::END_POSITION;
                let end_position = read_vec3(x, layout.point_end(l) + point::END_POSITION);
                let distance = surface.distance(&end_position);
                value += w2 * distance * distance;
                // Linear and angular end velocity: six consecutive inputs.
                let velocities = iu + input::VELOCITY;
                for i in 0..6 {
                    value += w2 * u[velocities + i] * u[velocities + i];
                }
                if let Some(d) = derivatives.as_mut() {
                    let n = surface.normal;
                    for i in 0..3 {
                        d.x[tg + i] += 2.0 * w2 * distance * n[i];
                        for j in 0..3 {
                            d.xx[(tg + i, tg + j)] += 2.0 * w2 * n[i] * n[j];
                        }
                    }
                    for i in 0..6 {
                        d.u[velocities + i] += 2.0 * w2 * u[velocities + i];
                        d.uu[(velocities + i, velocities + i)] += 2.0 * w2;
                    }
                }
            }
            None => {
                let s = iu + input::STIFFNESS;
                value += w2 * u[s] * u[s];
                if let Some(d) = derivatives.as_mut() {
                    d.u[s] += 2.0 * w2 * u[s];
                    d.uu[(s, s)] += 2.0 * w2;
                }
            }
        }
    }
    value
}

/// The blocks of the error Jacobian `∂e/∂δx` (block diagonal): `(tangent
/// offset, length, orientation's point offset)`, the orientation blocks
/// being `J_l⁻¹(e)` and the others 1×1 identities.
fn error_blocks(layout: &Layout) -> impl Iterator<Item = (usize, usize, Option<usize>)> + Clone {
    let linear = LINEAR_BLOCKS
        .into_iter()
        .map(|(_, tg, len)| (tg, len))
        .chain((0..layout.n_ends).map(|l| (layout.tangent_end(l) + tangent::END_POSITION, 3)))
        .flat_map(|(tg, len)| (tg..tg + len).map(|i| (i, 1, None)));
    let rotations =
        std::iter::once((tangent::BASE, point::BASE)).chain((0..layout.n_ends).map(|l| {
            (
                layout.tangent_end(l) + tangent::END_ORIENTATION,
                layout.point_end(l) + point::END_ORIENTATION,
            )
        }));
    linear.chain(rotations.map(|(tg, pt)| (tg, 3, Some(pt))))
}

/// The Jacobian block of `e` at `(tangent offset, length, orientation)`.
fn error_block_jacobian(e: &[f64], tg: usize, rotation: Option<usize>) -> Matrix3<f64> {
    match rotation {
        Some(_) => so3::left_jacobian_inverse(&Vector3::new(e[tg], e[tg + 1], e[tg + 2])),
        None => Matrix3::identity(),
    }
}

/// A quadratic model of a cost-to-go, `gᵀe + ½ eᵀ H e` with
/// `e = x ⊖ center` (`g`: `ndx`, `H`: `ndx × ndx` symmetric), adding its
/// gradient `Jᵀ (g + H e)` and Gauss-Newton Hessian `Jᵀ H J` (`J = ∂e/∂δx`,
/// `J_l⁻¹(e)` on orientation blocks) into `derivatives` when given. `error`
/// (`ndx`) is scratch and ends holding `e`.
pub fn quadratic_value(
    layout: &Layout,
    x: &[f64],
    center: &[f64],
    gradient: &[f64],
    hessian: &DMatrix<f64>,
    error: &mut [f64],
    derivatives: Option<(&mut DVector<f64>, &mut DMatrix<f64>)>,
) -> f64 {
    let ndx = layout.ndx();
    sbcd_model::manifold::difference(layout, center, x, error);
    let e = &*error;
    // (g + H e)_i, the gradient with respect to e.
    let slope = |i: usize| gradient[i] + (0..ndx).map(|j| hessian[(i, j)] * e[j]).sum::<f64>();
    let value: f64 = (0..ndx)
        .map(|i| e[i] * (gradient[i] + 0.5 * (0..ndx).map(|j| hessian[(i, j)] * e[j]).sum::<f64>()))
        .sum();
    let Some((g, h)) = derivatives else {
        return value;
    };
    let blocks = error_blocks(layout);
    for (ta, na, ra) in blocks.clone() {
        let ja = error_block_jacobian(e, ta, ra);
        for a in 0..na {
            g[ta + a] += (0..na).map(|i| ja[(i, a)] * slope(ta + i)).sum::<f64>();
        }
        for (tb, nb, rb) in blocks.clone() {
            let jb = error_block_jacobian(e, tb, rb);
            for a in 0..na {
                for b in 0..nb {
                    let mut s = 0.0;
                    for i in 0..na {
                        for j in 0..nb {
                            s += ja[(i, a)] * hessian[(ta + i, tb + j)] * jb[(j, b)];
                        }
                    }
                    h[(ta + a, tb + b)] += s;
                }
            }
        }
    }
    value
}
