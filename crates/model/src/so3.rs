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

/// Below this angle (rad) the inverse Jacobians' coefficient uses its Taylor
/// series (three terms: truncation below 1e-17 there, while the closed form
/// loses at most ~1e-11 relative just above it, on terms of size φ and φ²).
const INVERSE_SERIES_ANGLE: f64 = 1e-2;

/// The skew (cross-product) matrix `[a×]`, with `[a×] b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Below this angle `φ` (rad), `Exp` takes `sin(φ/2)/φ` and `cos(φ/2)`,
/// and `J_l`, `J_r` their coefficients, from Taylor polynomials
/// ([`half_angle_series`]): at `φ/2 = 1/32` the first term left out is
/// below 3e-23 of the value, far under an ulp (1.1e-16), and the
/// polynomials are within 1 ulp of libm's `sin`, `cos`.
const SERIES_ANGLE: f64 = 1.0 / 16.0;

/// `1/n!` for `n = 0 … 20`, each the one before divided by `n` (the
/// series here and the transition's hyperbolic functions read it).
pub(crate) const INV_FACTORIAL: [f64; 21] = {
    let mut t = [1.0; 21];
    let mut n = 1;
    while n < 21 {
        t[n] = t[n - 1] / n as f64;
        n += 1;
    }
    t
};

/// `(sin h / 2h, cos h)` for `h = φ/2`, `φ² = angle_sq ≤ (1/16)²`, by the
/// Taylor polynomials of `sin h / h`, `cos h` in `x = h²` to `h⁸` (Horner's
/// scheme, no division, no square root). They are taken in `φ²` with the
/// coefficients scaled by powers of two (and the sine's by ½): every step
/// is then the `x` form's scaled by a power of two, so bitwise the same,
/// with two products fewer on the way to `Exp`'s result.
#[inline]
fn half_angle_series(angle_sq: f64) -> (f64, f64) {
    let s = angle_sq;
    let half_sinc = 0.5
        + s * (-1.0 / 6.0 / 8.0
            + s * (1.0 / 120.0 / 32.0
                + s * (-1.0 / 5040.0 / 128.0 + s * (1.0 / 362_880.0 / 512.0))));
    let cos = 1.0
        + s * (-0.5 / 4.0
            + s * (1.0 / 24.0 / 16.0 + s * (-1.0 / 720.0 / 64.0 + s * (1.0 / 40_320.0 / 256.0))));
    (half_sinc, cos)
}

/// `Exp(θ)`: the unit quaternion rotating by angle `|θ|` about `θ/|θ|`.
#[inline]
pub fn exp(theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    let angle_sq = theta.norm_squared();
    // k = sin(φ/2)/φ: by series below the bound (the rotation sub-steps'
    // angles, far below it), else from one `sincos` (the sine and the
    // cosine of one argument in one block become one call).
    let (k, cos_half) = if angle_sq < SERIES_ANGLE * SERIES_ANGLE {
        half_angle_series(angle_sq)
    } else {
        let angle = angle_sq.sqrt();
        let half = 0.5 * angle;
        (half.sin() / angle, half.cos())
    };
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

/// The coefficients `((1 − cos φ)/φ², (φ − sin φ)/φ³)` of `J_l`: below
/// [`SERIES_ANGLE`] by their Taylor polynomials to `φ⁸` (the first term
/// left out below 4e-21 of the value there; the rotation sub-steps' angles
/// are below it), else the closed forms (which lose at most ~1e-13
/// relative just above it: ~ε/φ²).
#[inline]
fn jacobian_coefficients(angle_sq: f64) -> (f64, f64) {
    if angle_sq < SERIES_ANGLE * SERIES_ANGLE {
        let x = angle_sq;
        const F: [f64; 21] = INV_FACTORIAL;
        (
            F[2] + x * (-F[4] + x * (F[6] + x * (-F[8] + x * F[10]))),
            F[3] + x * (-F[5] + x * (F[7] + x * (-F[9] + x * F[11]))),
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
    if angle_sq < INVERSE_SERIES_ANGLE * INVERSE_SERIES_ANGLE {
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

#[cfg(test)]
mod tests {
    //! Guards the small-angle branches: `Exp`'s sine and cosine agree with
    //! libm's within 1 ulp over the whole range they take, and `J_l`'s
    //! coefficients meet their closed forms at the bound.

    use super::*;

    #[test]
    fn the_half_angle_series_is_within_an_ulp_of_libm() {
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let h_max = 0.5 * SERIES_ANGLE;
        let n = 200_000;
        for i in 0..n {
            // Evenly spread over (0, h_max], then log-spaced down to 1e-17 h_max.
            let t = (i as f64 + 0.5) / n as f64;
            for h in [h_max * t, h_max * (-40.0 * t).exp()] {
                let (half_sinc, cos) = half_angle_series(4.0 * (h * h));
                assert!(ulps((2.0 * h) * half_sinc, h.sin()) <= 1, "sin at {h:e}");
                assert!(ulps(cos, h.cos()) <= 1, "cos at {h:e}");
            }
        }
    }

    #[test]
    fn the_series_in_the_angle_is_bitwise_that_in_the_half_angle() {
        // The polynomials in `x = h²` that the scaled coefficients stand for.
        let in_half_angle = |x: f64| {
            let sinc = 1.0
                + x * (-1.0 / 6.0
                    + x * (1.0 / 120.0 + x * (-1.0 / 5040.0 + x * (1.0 / 362_880.0))));
            let cos =
                1.0 + x * (-0.5 + x * (1.0 / 24.0 + x * (-1.0 / 720.0 + x * (1.0 / 40_320.0))));
            (0.5 * sinc, cos)
        };
        let n = 200_000;
        for i in 0..n {
            let t = (i as f64 + 0.5) / n as f64;
            for angle in [SERIES_ANGLE * t, SERIES_ANGLE * (-700.0 * t).exp()] {
                let angle_sq = angle * angle;
                let (k, cos) = half_angle_series(angle_sq);
                let (k_half, cos_half) = in_half_angle(0.25 * angle_sq);
                assert_eq!(k.to_bits(), k_half.to_bits(), "sin(φ/2)/φ at {angle:e}");
                assert_eq!(cos.to_bits(), cos_half.to_bits(), "cos(φ/2) at {angle:e}");
            }
        }
    }

    #[test]
    fn the_jacobian_series_meets_the_closed_forms_at_the_bound() {
        let closed = |angle: f64| {
            let a2 = angle * angle;
            (
                (1.0 - angle.cos()) / a2,
                (angle - angle.sin()) / (a2 * angle),
            )
        };
        for angle in [SERIES_ANGLE * (1.0 - 1e-9), SERIES_ANGLE * 0.999] {
            let (a, b) = jacobian_coefficients(angle * angle);
            let (ca, cb) = closed(angle);
            // The closed forms' own error there: ~ε/φ² relative.
            assert!((a - ca).abs() <= 1e-13 * ca, "(1 − cos φ)/φ² at {angle}");
            assert!((b - cb).abs() <= 1e-12 * cb, "(φ − sin φ)/φ³ at {angle}");
        }
    }
}
