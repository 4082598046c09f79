//! The lifted swing path (docs/problem.md, section 4).
//!
//! A swing is an end's time in the air between its lift-off at knot `a` and
//! its touchdown at knot `b > a`. The model moves a swinging end along
//! straight lines (`p_l + s v_l` inside each interval); the path the plan
//! uses lifts that line along world z by a parabola of peak height `H`
//! ([`crate::ModelParams::swing_height`]) over the whole swing:
//!
//! ```text
//! p̃_l(s) = p_l + s v_l + h e_z,   h = 4 H σ (1 − σ),
//! σ = (k − a + s/τ_k)/(b − a)   inside interval k of the swing, s ∈ [0, τ_k]
//! ```
//!
//! `σ` counts the swing's intervals, each as one part, and runs linearly in
//! time inside each: it depends on the interval's own `τ_k` only (through
//! `s/τ_k`), so a row on the path is a row of one interval's `(x_k, u_k)`
//! (the problem is stage-wise). `h` is zero at lift-off and touchdown, so
//! the lifted path meets the plan's end positions at both contacts, and it
//! is continuous across the knots a swing spans. At a fixed fraction `s/τ_k`
//! the lift is a constant.

use nalgebra::Vector3;

/// One interval of a swing: the swing's fraction `σ` at the interval's
/// start and end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingInterval {
    /// `σ` at the interval's start, `(k − a)/(b − a)`.
    pub from: f64,
    /// `σ` at its end, `(k + 1 − a)/(b − a)`.
    pub to: f64,
}

impl SwingInterval {
    /// Interval `k` of the swing from knot `a` to knot `b` (`a ≤ k < b`).
    pub fn of_knots(a: usize, b: usize, k: usize) -> Self {
        let parts = (b - a) as f64;
        Self {
            from: (k - a) as f64 / parts,
            to: (k + 1 - a) as f64 / parts,
        }
    }

    /// The swing's fraction `σ` at the fraction `r = s/τ` of the interval
    /// (clamped to `[0, 1]`).
    #[inline]
    pub fn fraction(&self, r: f64) -> f64 {
        let r = r.clamp(0.0, 1.0);
        self.from + (self.to - self.from) * r
    }

    /// The lift `h = 4 H σ (1 − σ)` above the straight path (m) at the
    /// fraction `r = s/τ` of the interval, for a peak height `height`.
    #[inline]
    pub fn lift(&self, height: f64, r: f64) -> f64 {
        let sigma = self.fraction(r);
        4.0 * height * sigma * (1.0 - sigma)
    }

    /// The lifted position `p̃_l` of an end whose straight (planned)
    /// position at the fraction `r` of the interval is `straight`.
    #[inline]
    pub fn position(&self, height: f64, straight: &Vector3<f64>, r: f64) -> Vector3<f64> {
        straight + Vector3::new(0.0, 0.0, self.lift(height, r))
    }
}
