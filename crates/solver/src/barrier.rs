//! The relaxed log barrier that turns a constraint `g ≥ 0` into a cost.
//!
//! With threshold `δ > 0` (SPEC section 4):
//!
//! ```text
//! B(g) = −log g                              g ≥ δ
//! B(g) = ½ ((g − 2δ)/δ)² − ½ − log δ         g < δ
//! ```
//!
//! The quadratic branch matches value, slope and curvature of `−log` at
//! `g = δ`, so `B` is C² with `B″ > 0` everywhere: a violated constraint
//! (`g ≤ 0`) still has a finite cost and a restoring gradient, which lets the
//! solver start from infeasible guesses. The solver adds `w_b Σ_i B(g_i)` to
//! the cost and Gauss-Newton terms `w_b B′ ∇g` and `w_b B″ ∇g ∇gᵀ` to its
//! derivatives (the term `B′ ∇²g` is dropped, as in every Gauss-Newton
//! treatment of a composite cost).

/// The relaxed log barrier with threshold `δ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxedLogBarrier {
    /// Below this constraint value the barrier is quadratic (δ > 0).
    pub threshold: f64,
}

impl RelaxedLogBarrier {
    /// A barrier with threshold `threshold` (must be positive and finite;
    /// [`crate::Settings::validate`] checks the solver's).
    pub fn new(threshold: f64) -> Self {
        Self { threshold }
    }

    /// `B(g)`.
    #[inline]
    pub fn value(&self, g: f64) -> f64 {
        let d = self.threshold;
        if g >= d {
            -g.ln()
        } else {
            let s = (g - 2.0 * d) / d;
            0.5 * s * s - 0.5 - d.ln()
        }
    }

    /// `B′(g)`.
    #[inline]
    pub fn first_derivative(&self, g: f64) -> f64 {
        let d = self.threshold;
        if g >= d {
            -1.0 / g
        } else {
            (g - 2.0 * d) / (d * d)
        }
    }

    /// `B″(g)` (always positive).
    #[inline]
    pub fn second_derivative(&self, g: f64) -> f64 {
        let d = self.threshold;
        if g >= d { 1.0 / (g * g) } else { 1.0 / (d * d) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branches_meet_with_equal_value_slope_and_curvature() {
        let b = RelaxedLogBarrier::new(1e-4);
        let d = 1e-4;
        let below = d * (1.0 - 1e-12);
        assert!((b.value(d) - b.value(below)).abs() < 1e-9);
        assert!((b.first_derivative(d) - b.first_derivative(below)).abs() / 1e4 < 1e-9);
        assert!((b.second_derivative(d) - b.second_derivative(below)).abs() / 1e8 < 1e-9);
    }

    #[test]
    fn derivatives_match_finite_differences_on_both_branches() {
        let b = RelaxedLogBarrier::new(0.1);
        for &g in &[-0.5, 0.0, 0.05, 0.3, 2.0] {
            let h = 1e-6;
            let fd1 = (b.value(g + h) - b.value(g - h)) / (2.0 * h);
            let fd2 = (b.first_derivative(g + h) - b.first_derivative(g - h)) / (2.0 * h);
            assert!(
                (fd1 - b.first_derivative(g)).abs() < 1e-5 * (1.0 + fd1.abs()),
                "g={g}"
            );
            assert!(
                (fd2 - b.second_derivative(g)).abs() < 1e-4 * (1.0 + fd2.abs()),
                "g={g}"
            );
        }
    }

    #[test]
    fn violated_constraints_keep_a_restoring_gradient() {
        let b = RelaxedLogBarrier::new(1e-4);
        assert!(b.value(-1.0).is_finite());
        assert!(b.first_derivative(-1.0) < 0.0);
        assert!(b.second_derivative(-1.0) > 0.0);
    }
}
