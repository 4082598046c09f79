//! The rotation group SO(3) on unit quaternions: `Exp`, `Log`, the skew
//! matrix and the left and right Jacobians with their inverses.
//!
//! Conventions (docs/problem.md, section 2): Hamilton quaternions, scalar first; `Exp(θ)`
//! is the unit quaternion of rotation vector `θ` (angle `|θ|` about `θ/|θ|`);
//! `Log` is its inverse with angle in `[0, π]`. With `φ = |θ|`:
//!
//! ```text
//! J_l(θ)   = I + (1 − cos φ)/φ² [θ×] + (φ − sin φ)/φ³ [θ×]²
//! J_r(θ)   = J_l(−θ)
//! J_l⁻¹(θ) = I − ½ [θ×] + (1/φ² − cos(φ/2)/(2 φ sin(φ/2))) [θ×]²
//! J_r⁻¹(θ) = J_l⁻¹(−θ)
//! ```
//!
//! so that `Exp(θ + δ) ≈ Exp(J_l(θ) δ) ⊗ Exp(θ) = Exp(θ) ⊗ Exp(J_r(θ) δ)` and
//! `Log(Exp(δ) ⊗ Exp(θ)) ≈ θ + J_l⁻¹(θ) δ`. Every coefficient switches to its
//! Taylor series for small `φ`, so nothing divides by zero at the identity.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Below this angle (rad) the Jacobian coefficients use their Taylor series
/// (three terms: truncation below 1e-17 there, while the closed forms lose
/// at most ~1e-11 relative just above it, on terms of size φ and φ²).
const SERIES_ANGLE: f64 = 1e-2;

/// The skew (cross-product) matrix `[a×]`, with `[a×] b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// `Exp(θ)`: the unit quaternion rotating by angle `|θ|` about `θ/|θ|`.
#[inline]
pub fn exp(theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    let angle_sq = theta.norm_squared();
    let angle = angle_sq.sqrt();
    let half = 0.5 * angle;
    // sin(φ/2)/φ, by series near 0 where the quotient is 0/0 (the series
    // over 1: the same value). Chosen operands of one division rather than
    // two branches, so that nothing splits the function's block: the sine
    // and the cosine then become one `sincos` call (one argument reduction
    // for both; glibc's gives the same values as `sin` and `cos`).
    let (sin_half, cos_half) = (half.sin(), half.cos());
    let small = angle < 1e-6;
    let numerator = if small {
        0.5 - angle_sq / 48.0
    } else {
        sin_half
    };
    let k = numerator / if small { 1.0 } else { angle };
    UnitQuaternion::new_unchecked(Quaternion::new(
        cos_half,
        k * theta.x,
        k * theta.y,
        k * theta.z,
    ))
}

/// `Log(q)`: the rotation vector of `q`, angle in `[0, π]` (`q` and `−q`
/// give the same result). Accurate near the identity and near `π`.
#[inline]
pub fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (mut w, mut v) = (q.w, q.imag());
    // Choose the hemisphere w ≥ 0 so that the angle is in [0, π].
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let s = v.norm();
    // angle / sin(angle/2); atan2 stays accurate near π where w → 0.
    let k = if s < 1e-8 {
        // 2 atan(s/w)/s = (2/w)(1 − s²/(3w²) + …), w ≈ 1 here.
        2.0 / w * (1.0 - s * s / (3.0 * w * w))
    } else {
        2.0 * s.atan2(w) / s
    };
    v * k
}

/// The rotation matrix of a unit quaternion (`R(q) a = q ⊗ a ⊗ q⁻¹`).
#[inline]
pub fn rotation_matrix(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    Matrix3::new(
        1.0 - 2.0 * (yy + zz),
        2.0 * (xy - wz),
        2.0 * (xz + wy),
        2.0 * (xy + wz),
        1.0 - 2.0 * (xx + zz),
        2.0 * (yz - wx),
        2.0 * (xz - wy),
        2.0 * (yz + wx),
        1.0 - 2.0 * (xx + yy),
    )
}

/// The coefficients `((1 − cos φ)/φ², (φ − sin φ)/φ³)` of `J_l`.
#[inline]
fn jacobian_coefficients(angle_sq: f64) -> (f64, f64) {
    if angle_sq < SERIES_ANGLE * SERIES_ANGLE {
        let a2 = angle_sq;
        (
            0.5 - a2 / 24.0 + a2 * a2 / 720.0,
            1.0 / 6.0 - a2 / 120.0 + a2 * a2 / 5040.0,
        )
    } else {
        let angle = angle_sq.sqrt();
        (
            (1.0 - angle.cos()) / angle_sq,
            (angle - angle.sin()) / (angle_sq * angle),
        )
    }
}

/// The coefficient `1/φ² − cos(φ/2)/(2 φ sin(φ/2))` of `J_l⁻¹`
/// (finite at `φ = π`, singular at `φ = 2π`, where `J_l` is).
#[inline]
fn inverse_coefficient(angle_sq: f64) -> f64 {
    if angle_sq < SERIES_ANGLE * SERIES_ANGLE {
        let a2 = angle_sq;
        1.0 / 12.0 + a2 / 720.0 + a2 * a2 / 30240.0
    } else {
        let angle = angle_sq.sqrt();
        let half = 0.5 * angle;
        1.0 / angle_sq - half.cos() / (2.0 * angle * half.sin())
    }
}

/// `I + a [θ×] + b [θ×]²`, using `[θ×]² = θθᵀ − |θ|² I`.
#[inline]
fn series_matrix(theta: &Vector3<f64>, a: f64, b: f64) -> Matrix3<f64> {
    let s = skew(theta);
    let mut m = theta * theta.transpose() * b;
    let d = 1.0 - b * theta.norm_squared();
    m[(0, 0)] += d;
    m[(1, 1)] += d;
    m[(2, 2)] += d;
    m + s * a
}

/// The left Jacobian `J_l(θ)`: `Exp(θ + δ) ≈ Exp(J_l(θ) δ) ⊗ Exp(θ)`.
#[inline]
pub fn left_jacobian(theta: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jacobian_coefficients(theta.norm_squared());
    series_matrix(theta, a, b)
}

/// The right Jacobian `J_r(θ) = J_l(−θ)`: `Exp(θ + δ) ≈ Exp(θ) ⊗ Exp(J_r(θ) δ)`.
#[inline]
pub fn right_jacobian(theta: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jacobian_coefficients(theta.norm_squared());
    series_matrix(theta, -a, b)
}

/// The inverse left Jacobian: `Log(Exp(δ) ⊗ Exp(θ)) ≈ θ + J_l⁻¹(θ) δ`.
#[inline]
pub fn left_jacobian_inverse(theta: &Vector3<f64>) -> Matrix3<f64> {
    series_matrix(theta, -0.5, inverse_coefficient(theta.norm_squared()))
}

/// The inverse right Jacobian: `Log(Exp(θ) ⊗ Exp(δ)) ≈ θ + J_r⁻¹(θ) δ`.
#[inline]
pub fn right_jacobian_inverse(theta: &Vector3<f64>) -> Matrix3<f64> {
    series_matrix(theta, 0.5, inverse_coefficient(theta.norm_squared()))
}

/// The orientation error `e = Log(q ⊗ q_ref⁻¹)` (that is `q ⊖ q_ref`) and its
/// Jacobian with respect to a world-frame perturbation of `q`:
/// `∂ Log(Exp(δ) ⊗ q ⊗ q_ref⁻¹)/∂δ` at `δ = 0`, which is `J_l⁻¹(e)`.
///
/// This is what an orientation tracking cost `½ eᵀ W e` needs: gradient
/// `J_l⁻¹(e)ᵀ W e`, Gauss-Newton Hessian `J_l⁻¹(e)ᵀ W J_l⁻¹(e)`.
#[inline]
pub fn orientation_error(
    q: &UnitQuaternion<f64>,
    q_ref: &UnitQuaternion<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let e = log(&(q * q_ref.inverse()));
    (e, left_jacobian_inverse(&e))
}
