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
//!
//! `−log g` has no lower bound: with a fixed weight it rewards slack without
//! limit, and rows that grow with a contact force (friction, centre of
//! pressure) then pay the optimiser for larger forces at the instants the
//! rows are checked. An optional saturation `g_s > δ` bounds the reward:
//!
//! ```text
//! B(g) = −log s + (s − 1) − ½ (s − 1)²,  s = g / g_s      δ ≤ g < g_s
//! B(g) = 0                                               g ≥ g_s
//! ```
//!
//! with the same quadratic continuation below `δ` (value, slope and
//! curvature of the middle branch at `δ`). It differs from `−log g` by a
//! term that is smooth at 0 (`−log s = −log g + log g_s`), so near a bound
//! it acts like the plain barrier; `B′ = −(s − 1)² / (s g_s) ≤ 0` and
//! `B″ = (1/s² − 1) / g_s² ≥ 0` both vanish at `g_s`, so `B` stays C²,
//! convex and non-increasing, and a row with more than `g_s` of slack costs
//! nothing. Without a saturation the barrier is SPEC's, computed as above.

/// The relaxed log barrier with threshold `δ` and an optional saturation `g_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxedLogBarrier {
    /// Below this constraint value the barrier is quadratic (δ > 0).
    pub threshold: f64,
    /// Slack beyond which a row costs nothing (`None`: SPEC's unbounded
    /// `−log g`; else `g_s > δ`, in the row's own units).
    pub saturation: Option<f64>,
}

impl RelaxedLogBarrier {
    /// SPEC's barrier with threshold `threshold` (must be positive and
    /// finite; [`crate::Settings::validate`] checks the solver's).
    pub fn new(threshold: f64) -> Self {
        Self {
            threshold,
            saturation: None,
        }
    }

    /// The barrier with threshold `threshold` and saturation `saturation`
    /// (`None`: as [`RelaxedLogBarrier::new`]; else finite and above the
    /// threshold).
    pub fn with_saturation(threshold: f64, saturation: Option<f64>) -> Self {
        Self {
            threshold,
            saturation,
        }
    }

    /// The saturated branch at `g` (`δ ≤ g`): value, slope and curvature.
    #[inline]
    fn saturated(g: f64, saturation: f64) -> (f64, f64, f64) {
        if g >= saturation {
            return (0.0, 0.0, 0.0);
        }
        let s = g / saturation;
        let e = s - 1.0;
        (
            -s.ln() + e - 0.5 * e * e,
            -e * e / (s * saturation),
            (1.0 / (s * s) - 1.0) / (saturation * saturation),
        )
    }

    /// `B(g)`.
    #[inline]
    pub fn value(&self, g: f64) -> f64 {
        let d = self.threshold;
        match self.saturation {
            None if g >= d => -g.ln(),
            None => {
                let s = (g - 2.0 * d) / d;
                0.5 * s * s - 0.5 - d.ln()
            }
            Some(gs) if g >= d => Self::saturated(g, gs).0,
            Some(gs) => {
                let (v, d1, d2) = Self::saturated(d, gs);
                let h = g - d;
                v + h * (d1 + 0.5 * h * d2)
            }
        }
    }

    /// `B′(g)`.
    #[inline]
    pub fn first_derivative(&self, g: f64) -> f64 {
        let d = self.threshold;
        match self.saturation {
            None if g >= d => -1.0 / g,
            None => (g - 2.0 * d) / (d * d),
            Some(gs) if g >= d => Self::saturated(g, gs).1,
            Some(gs) => {
                let (_, d1, d2) = Self::saturated(d, gs);
                d1 + (g - d) * d2
            }
        }
    }

    /// `B″(g)` (positive below the saturation, 0 at and above it).
    #[inline]
    pub fn second_derivative(&self, g: f64) -> f64 {
        let d = self.threshold;
        match self.saturation {
            None if g >= d => 1.0 / (g * g),
            None => 1.0 / (d * d),
            Some(gs) => Self::saturated(g.max(d), gs).2,
        }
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

    #[test]
    fn saturated_branches_meet_with_equal_value_slope_and_curvature() {
        let (d, gs) = (1e-2, 0.5);
        let b = RelaxedLogBarrier::with_saturation(d, Some(gs));
        for &(at, scale) in &[(d, 1.0 / (d * d)), (gs, 1.0)] {
            let (below, above) = (at * (1.0 - 1e-12), at * (1.0 + 1e-12));
            assert!((b.value(above) - b.value(below)).abs() < 1e-9, "at {at}");
            assert!(
                (b.first_derivative(above) - b.first_derivative(below)).abs() / scale.sqrt() < 1e-9,
                "at {at}"
            );
            assert!(
                (b.second_derivative(above) - b.second_derivative(below)).abs() / scale < 1e-9,
                "at {at}"
            );
        }
        assert_eq!(b.value(gs).to_bits(), 0.0_f64.to_bits());
        assert_eq!(b.value(10.0).to_bits(), 0.0_f64.to_bits());
    }

    #[test]
    fn saturated_derivatives_match_finite_differences_on_every_branch() {
        let b = RelaxedLogBarrier::with_saturation(0.1, Some(2.0));
        for &g in &[-0.5, 0.0, 0.05, 0.3, 1.0, 1.9, 2.5, 40.0] {
            let h = 1e-6;
            let fd1 = (b.value(g + h) - b.value(g - h)) / (2.0 * h);
            let fd2 = (b.first_derivative(g + h) - b.first_derivative(g - h)) / (2.0 * h);
            assert!(
                (fd1 - b.first_derivative(g)).abs() < 1e-5 * (1.0 + fd1.abs()),
                "g={g}: {fd1} against {}",
                b.first_derivative(g)
            );
            assert!(
                (fd2 - b.second_derivative(g)).abs() < 1e-4 * (1.0 + fd2.abs()),
                "g={g}: {fd2} against {}",
                b.second_derivative(g)
            );
        }
    }

    #[test]
    fn saturated_barrier_is_convex_non_increasing_and_bounded_below() {
        let b = RelaxedLogBarrier::with_saturation(1e-4, Some(0.3));
        let mut last = f64::INFINITY;
        for i in 0..2000 {
            let g = -0.1 + 0.0005 * f64::from(i);
            let v = b.value(g);
            assert!(v <= last && v >= 0.0, "g={g}");
            assert!(
                b.first_derivative(g) <= 0.0 && b.second_derivative(g) >= 0.0,
                "g={g}"
            );
            last = v;
        }
        // Near a bound it is SPEC's barrier plus a constant and a smooth term.
        let plain = RelaxedLogBarrier::new(1e-4);
        let offset = b.value(1e-3) - plain.value(1e-3);
        assert!((offset - (0.3_f64.ln() - 1.0 - 0.5)).abs() < 1e-2);
    }

    #[test]
    fn no_saturation_is_the_plain_barrier_to_the_bit() {
        let plain = RelaxedLogBarrier::new(1e-4);
        let none = RelaxedLogBarrier::with_saturation(1e-4, None);
        for &g in &[-1.0, 0.0, 5e-5, 1e-4, 0.3, 50.0] {
            assert_eq!(plain.value(g).to_bits(), none.value(g).to_bits());
            assert_eq!(
                plain.first_derivative(g).to_bits(),
                none.first_derivative(g).to_bits()
            );
            assert_eq!(
                plain.second_derivative(g).to_bits(),
                none.second_derivative(g).to_bits()
            );
        }
    }
}
