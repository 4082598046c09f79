//! A few points whose convex hull holds the CoM's whole path over an
//! interval (docs/problem.md, section 5), and their derivatives.
//!
//! Inside an interval the closed form gives `p(s) = p + s₁(s) v + c₂(s) a₀`
//! and `v(s) = C(s) v + s₁(s) a₀` (section 4). In the basis
//! `(cosh λ̄(s − s_m), sinh λ̄(s − s_m))` about the midpoint `s_m` of a
//! piece `[s_a, s_b]` of half-width `h = λ̄ (s_b − s_a)/2` the path is
//! `c + a cosh + b sinh`: a planar hyperbola arc (a parabola in flight, a
//! segment when `a ∥ b`). In its own axes the piece is `(cosh u, sinh u)`,
//! `|u| ≤ h`, a convex arc between its chord and its end tangents, which
//! meet at `(1/cosh h, 0)`; back in space, at
//!
//! ```text
//! T = p(s_a) + (tanh(λ̄ (s_b − s_a)/2) / λ̄) v(s_a)
//! ```
//!
//! So `p(s) ∈ conv{p(s_a), T, p(s_b)}` for every `s` in the piece (a linear
//! map takes a hull to the hull of the images), in flight too:
//! `tanh(λ̄Δ/2)/λ̄ → Δ/2` as `λ̄ → 0`, and `T` is then the quadratic Bézier
//! control point of the parabola. With the interval cut into `K` equal
//! pieces, the points are `T_0, p(τ/K), T_1, p(2τ/K), …, T_{K−1}, p(τ)`
//! (the start `p(0)` is the state's own). Each is `p + α v + β a₀` with `α`,
//! `β` functions of `λ̄²` and `τ` alone, which is what [`ComPoint`] holds.
//!
//! A remainder (a replan `e > 0` seconds into its phase, `τ` what is left)
//! is cut where its phase is: the phase `[0, e + τ]` into `K` equal pieces,
//! clipped to what is left, so piece `i` runs over
//!
//! ```text
//! [b_i, b_{i+1}],   b_i = max(0, σ_i (e + τ) − e),   σ_i = i/K   (remainder time)
//! ```
//!
//! (the pieces already run shrink to the start, where their points are the
//! start's own). Each piece is then an arc of one of the phase's pieces, and
//! the triangle of a sub-arc lies in the triangle of the arc (the end
//! tangents of a convex arc meet outside those of any sub-arc's chord), so
//! the remainder's points lie in the hull of the phase's: an input that held
//! its rows at the phase's points holds them at the remainder's, which
//! pieces cut afresh at `τ/K` did not (their tangent points leave the
//! phase's hull). The boundaries are continuous in `τ` (a kink where
//! `b_i` leaves 0), and `e = 0` gives `b_i = σ_i τ` bit for bit.

use nalgebra::Vector3;

use crate::transition::{Hyperbolic, HyperbolicValues};

/// A CoM inside an interval as `p + α v + β a₀`, with the partials of `α`
/// and `β` with respect to `λ̄²` and `τ`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ComPoint {
    /// `α` (s).
    pub alpha: f64,
    /// `β` (s²).
    pub beta: f64,
    /// `∂α/∂λ̄²`.
    pub alpha_ls: f64,
    /// `∂β/∂λ̄²`.
    pub beta_ls: f64,
    /// `∂α/∂τ`.
    pub alpha_tau: f64,
    /// `∂β/∂τ`.
    pub beta_tau: f64,
}

impl ComPoint {
    /// The point `p + α v + β a₀` for a start `p`, `v` and acceleration `a₀`.
    #[inline]
    pub fn com(&self, p: &Vector3<f64>, v: &Vector3<f64>, a0: &Vector3<f64>) -> Vector3<f64> {
        p + v * self.alpha + a0 * self.beta
    }
}

/// The `2 pieces` hull points of an interval of duration `tau`, `elapsed`
/// seconds into its phase (0: an interval's start), with aggregate
/// stiffness squared `lambda_sq` (see the module docs), into `out` (length
/// `2 pieces`).
///
/// # Panics
/// If `out.len() != 2 pieces`.
pub fn com_hull(lambda_sq: f64, tau: f64, elapsed: f64, pieces: usize, out: &mut [ComPoint]) {
    assert_eq!(out.len(), 2 * pieces, "two hull points per piece");
    for i in 0..pieces {
        let piece = Piece::new(i, pieces, tau, elapsed);
        let (s_a, ds_a, ds_b) = (piece.start, piece.start_tau, piece.end_tau);
        let a = Hyperbolic::new(lambda_sq, s_a);
        let b = Hyperbolic::new(lambda_sq, piece.end);
        // t = tanh(λ̄Δ/2)/λ̄ = s₁(Δ/2)/C(Δ/2); ∂t/∂Δ = 1/(2C²) (cosh² − sinh² = 1).
        let length_tau = piece.length_tau;
        let half = Hyperbolic::new(lambda_sq, 0.5 * piece.length);
        let t = half.s1 / half.c;
        let t_ls = (half.ds1_dls * half.c - half.s1 * half.dc_dls) / (half.c * half.c);
        let t_tau = 0.5 * length_tau / (half.c * half.c);
        // ∂/∂τ of the functions at s_a(τ): ∂s₁/∂s = C, ∂c₂/∂s = s₁, ∂C/∂s = λ̄² s₁.
        let (s1_tau, c2_tau, c_tau) = (ds_a * a.c, ds_a * a.s1, ds_a * lambda_sq * a.s1);
        out[2 * i] = ComPoint {
            alpha: a.s1 + t * a.c,
            beta: a.c2 + t * a.s1,
            alpha_ls: a.ds1_dls + t_ls * a.c + t * a.dc_dls,
            beta_ls: a.dc2_dls + t_ls * a.s1 + t * a.ds1_dls,
            alpha_tau: s1_tau + t_tau * a.c + t * c_tau,
            beta_tau: c2_tau + t_tau * a.s1 + t * s1_tau,
        };
        out[2 * i + 1] = ComPoint {
            alpha: b.s1,
            beta: b.c2,
            alpha_ls: b.ds1_dls,
            beta_ls: b.dc2_dls,
            alpha_tau: ds_b * b.c,
            beta_tau: ds_b * b.s1,
        };
    }
}

/// [`com_hull`]'s points without their partials (left zero), bitwise the
/// same `α` and `β`: what a line search's trial point reads.
///
/// # Panics
/// If `out.len() != 2 pieces`.
pub fn com_hull_values(
    lambda_sq: f64,
    tau: f64,
    elapsed: f64,
    pieces: usize,
    out: &mut [ComPoint],
) {
    assert_eq!(out.len(), 2 * pieces, "two hull points per piece");
    for i in 0..pieces {
        let piece = Piece::new(i, pieces, tau, elapsed);
        let a = HyperbolicValues::new(lambda_sq, piece.start);
        let b = HyperbolicValues::new(lambda_sq, piece.end);
        let half = HyperbolicValues::new(lambda_sq, 0.5 * piece.length);
        let t = half.s1 / half.c;
        out[2 * i] = ComPoint {
            alpha: a.s1 + t * a.c,
            beta: a.c2 + t * a.s1,
            ..ComPoint::default()
        };
        out[2 * i + 1] = ComPoint {
            alpha: b.s1,
            beta: b.c2,
            ..ComPoint::default()
        };
    }
}

/// Piece `i` of `pieces` of an interval of duration `tau`, `elapsed`
/// seconds into its phase: its boundaries, its length (`τ/K` at `e = 0`)
/// and their derivatives in `τ`.
struct Piece {
    start: f64,
    start_tau: f64,
    end: f64,
    end_tau: f64,
    length: f64,
    length_tau: f64,
}

impl Piece {
    #[inline]
    fn new(i: usize, pieces: usize, tau: f64, elapsed: f64) -> Self {
        let width = 1.0 / pieces as f64;
        let (start, start_tau) = boundary(i as f64 * width, tau, elapsed);
        let (end, end_tau) = boundary((i + 1) as f64 * width, tau, elapsed);
        let (length, length_tau) = if elapsed == 0.0 {
            (width * tau, width)
        } else {
            (end - start, end_tau - start_tau)
        };
        Self {
            start,
            start_tau,
            end,
            end_tau,
            length,
            length_tau,
        }
    }
}

/// The piece boundary at fraction `sigma` of the phase, in the remainder's
/// time, and its derivative in `tau`: `max(0, σ (e + τ) − e)` (`σ τ` at
/// `e = 0`, bit for bit; the end `σ = 1` is `τ` itself).
#[inline]
fn boundary(sigma: f64, tau: f64, elapsed: f64) -> (f64, f64) {
    if elapsed == 0.0 || sigma >= 1.0 {
        return (sigma * tau, sigma);
    }
    let s = sigma * (elapsed + tau) - elapsed;
    if s > 0.0 { (s, sigma) } else { (0.0, 0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trial points' hull ([`com_hull_values`]) has the bits of the
    /// linearisation's ([`com_hull`]) `α` and `β`: in flight, on both sides
    /// of the series' threshold, at the interval's start and in remainders,
    /// with pieces already run.
    #[test]
    fn the_values_are_the_hulls_bits() {
        let mut full = [ComPoint::default(); 6];
        let mut values = [ComPoint::default(); 6];
        for lambda_sq in [1e-8, 0.3, 4.0, 90.0, 2500.0] {
            for tau in [1e-3, 0.08, 0.4, 1.2] {
                for elapsed in [0.0, 0.05, 0.9] {
                    com_hull(lambda_sq, tau, elapsed, 3, &mut full);
                    com_hull_values(lambda_sq, tau, elapsed, 3, &mut values);
                    for (f, v) in full.iter().zip(&values) {
                        assert_eq!(f.alpha.to_bits(), v.alpha.to_bits());
                        assert_eq!(f.beta.to_bits(), v.beta.to_bits());
                    }
                }
            }
        }
    }
}
