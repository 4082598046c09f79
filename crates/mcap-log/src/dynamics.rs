//! The few SBCD formulas the drawings need (SPEC sections 2 and 3), evaluated
//! from the flat state and input through the model crate's layout views.

use nalgebra::Vector3;
use sbcd_model::layout::{InputView, StateView};
use sbcd_model::wrench::{Aggregates, Wrench, end_wrench};

/// World-frame wrench of end `l` over an interval, with the CoM at `com` and
/// the end held at `end_position` (zero-order hold): the model's
/// `f_l = m λ_l² (p − p_l − r_l)`, `η_l = m λ_l² η̂_l`.
pub(crate) fn wrench(
    mass: f64,
    com: &Vector3<f64>,
    end_position: &Vector3<f64>,
    u: &InputView<'_>,
    l: usize,
) -> Wrench {
    end_wrench(
        mass,
        com,
        end_position,
        u.stiffness(l),
        &u.cmp_offset(l),
        &u.moment(l),
    )
}

/// The CoM closed form over one interval: everything that does not depend
/// on the time `Δ` since the interval's start.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ComInterval {
    p0: Vector3<f64>,
    v0: Vector3<f64>,
    /// CoM acceleration at the start, `a₀ = λ̄² p_k − Σ λ_l² (p_l + r_l) − g`.
    a0: Vector3<f64>,
    lambda_bar: f64,
}

impl ComInterval {
    /// The interval starting at flat state `x` under flat input `u`, with
    /// gravity magnitude `gravity` (along −z) and regulariser `epsilon`;
    /// `a₀` and `λ̄` come from the model's [`Aggregates`].
    pub fn new(x: &[f64], u: &[f64], gravity: f64, epsilon: f64) -> Self {
        let aggregates = Aggregates::new(x, u, epsilon, gravity);
        let state = StateView::new(x);
        Self {
            p0: state.com(),
            v0: state.com_velocity(),
            a0: aggregates.com_acceleration,
            lambda_bar: aggregates.stiffness,
        }
    }

    /// CoM position `Δ` seconds into the interval:
    /// `p(Δ) = p_k + (S/λ̄) v_k + ((C − 1)/λ̄²) a₀`.
    pub fn com(&self, delta: f64) -> Vector3<f64> {
        let (s_over, c_minus_one_over) = hyperbolic_terms(self.lambda_bar, delta);
        self.p0 + self.v0 * s_over + self.a0 * c_minus_one_over
    }
}

/// `(sinh(λ̄Δ)/λ̄, (cosh(λ̄Δ) − 1)/λ̄²)`, by series for small `λ̄Δ` so that
/// flight (λ̄ ≈ ε) is ballistic without cancellation.
fn hyperbolic_terms(lambda_bar: f64, delta: f64) -> (f64, f64) {
    let x = lambda_bar * delta;
    let x2 = x * x;
    if x.abs() < 0.1 {
        // Truncation error below x⁸/9! ≈ 3e-14 relative for |x| < 0.1.
        let sinhc = 1.0 + x2 / 6.0 * (1.0 + x2 / 20.0 * (1.0 + x2 / 42.0));
        let coshc = 0.5 + x2 / 24.0 * (1.0 + x2 / 30.0 * (1.0 + x2 / 56.0));
        (delta * sinhc, delta * delta * coshc)
    } else {
        (
            x.sinh() / lambda_bar,
            (x.cosh() - 1.0) / (lambda_bar * lambda_bar),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_matches_direct_form_at_the_switch() {
        let lambda = 3.0;
        for delta in [0.1 / lambda * 0.999, 0.1 / lambda * 1.001] {
            let (s, c) = hyperbolic_terms(lambda, delta);
            let x = lambda * delta;
            assert!((s - x.sinh() / lambda).abs() < 1e-14);
            assert!((c - (x.cosh() - 1.0) / (lambda * lambda)).abs() < 1e-14);
        }
        // Flight (λ̄ = ε): the ballistic terms (Δ, Δ²/2) up to O(ε²Δ²).
        let (s, c) = hyperbolic_terms(1e-6, 0.5);
        assert!((s - 0.5).abs() < 1e-12 && (c - 0.125).abs() < 1e-12);
    }
}
