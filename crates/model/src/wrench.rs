//! Per-end wrenches and the aggregates of the stiffness parametrisation
//! (docs/problem.md, section 3).
//!
//! ```text
//! f_l = m λ_l² (p − p_l − r_l)          η_l = m λ_l² η̂_l
//! λ̄² = Σ λ_l² + ε²                      λ̄² r̄ = Σ λ_l² r_l
//! P  = Σ λ_l² p_l + g   (= λ̄² p̄)
//! η̄ = P × r̄ + Σ λ_l² (η̂_l − p_l × r_l)
//! a₀ = Σ λ_l² (p − p_l − r_l) + ε² p − g   (= λ̄² p − P − λ̄² r̄, the CoM acceleration)
//! ```
//!
//! `a₀` is formed from the differences `p − p_l − r_l`, never through `p̄`,
//! which is ~1e13 m in flight with `ε = 1e-6`.

use nalgebra::{Matrix3, Vector3};

use crate::layout::{InputView, StateView};

/// Force and moment of one end (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Force `f_l` (N).
    pub force: Vector3<f64>,
    /// Moment `η_l` (N m).
    pub moment: Vector3<f64>,
}

/// The wrench of one end: `f_l = m λ_l² (p − p_l − r_l)`, `η_l = m λ_l² η̂_l`.
///
/// `com` is `p`, `end_position` is `p_l` (held over the interval: this is
/// the wrench at the interval's start, docs/problem.md, section 5).
#[inline]
pub fn end_wrench(
    mass: f64,
    com: &Vector3<f64>,
    end_position: &Vector3<f64>,
    stiffness: f64,
    cmp_offset: &Vector3<f64>,
    moment: &Vector3<f64>,
) -> Wrench {
    let k = mass * stiffness * stiffness;
    Wrench {
        force: (com - end_position - cmp_offset) * k,
        moment: moment * k,
    }
}

/// Derivatives of [`end_wrench`] (every other partial is zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchJacobians {
    /// `∂f/∂p = m λ² I` (so `∂f/∂p_l = ∂f/∂r_l = −m λ² I`); stored as the scalar `m λ²`.
    pub force_position_gain: f64,
    /// `∂f/∂λ = 2 m λ (p − p_l − r_l)`.
    pub force_stiffness: Vector3<f64>,
    /// `∂η/∂η̂ = m λ² I`; stored as the scalar `m λ²`.
    pub moment_gain: f64,
    /// `∂η/∂λ = 2 m λ η̂`.
    pub moment_stiffness: Vector3<f64>,
}

/// The partial derivatives of [`end_wrench`].
#[inline]
pub fn end_wrench_jacobians(
    mass: f64,
    com: &Vector3<f64>,
    end_position: &Vector3<f64>,
    stiffness: f64,
    cmp_offset: &Vector3<f64>,
    moment: &Vector3<f64>,
) -> WrenchJacobians {
    let gain = mass * stiffness * stiffness;
    WrenchJacobians {
        force_position_gain: gain,
        force_stiffness: (com - end_position - cmp_offset) * (2.0 * mass * stiffness),
        moment_gain: gain,
        moment_stiffness: moment * (2.0 * mass * stiffness),
    }
}

/// The wrenches of every end at a flat state `x` and input `u`, into `out`
/// (one per end; `out.len()` must equal the number of ends).
pub fn end_wrenches(mass: f64, x: &[f64], u: &[f64], out: &mut [Wrench]) {
    let (xs, us) = (StateView::new(x), InputView::new(u));
    let p = xs.com();
    for (l, w) in out.iter_mut().enumerate() {
        *w = end_wrench(
            mass,
            &p,
            &xs.end_position(l),
            us.stiffness(l),
            &us.cmp_offset(l),
            &us.moment(l),
        );
    }
}

/// The aggregates of docs/problem.md, section 3 over one interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aggregates {
    /// `λ̄² = Σ λ_l² + ε²` (s⁻²).
    pub stiffness_sq: f64,
    /// `λ̄` (s⁻¹).
    pub stiffness: f64,
    /// `r̄ = Σ λ_l² r_l / λ̄²` (m).
    pub cmp_offset: Vector3<f64>,
    /// `η̄ = P × r̄ + Σ λ_l² (η̂_l − p_l × r_l)` (m²/s²).
    pub moment: Vector3<f64>,
    /// `a₀`, the CoM acceleration at the interval's start (m/s²).
    pub com_acceleration: Vector3<f64>,
    /// `P = Σ λ_l² p_l + g` (= `λ̄² p̄`, m/s²).
    pub weighted_position: Vector3<f64>,
}

impl Aggregates {
    /// The aggregates at a flat state `x` and input `u` (any number of ends).
    pub fn new(x: &[f64], u: &[f64], epsilon: f64, gravity: f64) -> Self {
        let (xs, us) = (StateView::new(x), InputView::new(u));
        let p = xs.com();
        let g = Vector3::new(0.0, 0.0, gravity);
        let mut stiffness_sq = epsilon * epsilon;
        let mut weighted_position = g;
        let mut weighted_cmp = Vector3::zeros();
        let mut local_moment = Vector3::zeros();
        let mut com_acceleration = p * (epsilon * epsilon) - g;
        for l in 0..us.n_ends() {
            let lambda_sq = us.stiffness(l) * us.stiffness(l);
            let (pl, rl) = (xs.end_position(l), us.cmp_offset(l));
            stiffness_sq += lambda_sq;
            weighted_position += pl * lambda_sq;
            weighted_cmp += rl * lambda_sq;
            local_moment += (us.moment(l) - pl.cross(&rl)) * lambda_sq;
            com_acceleration += (p - pl - rl) * lambda_sq;
        }
        let cmp_offset = weighted_cmp / stiffness_sq;
        Self {
            stiffness_sq,
            stiffness: stiffness_sq.sqrt(),
            cmp_offset,
            moment: weighted_position.cross(&cmp_offset) + local_moment,
            com_acceleration,
            weighted_position,
        }
    }

    /// `∂η̄/∂r_l = (λ_l²/λ̄²) [P×] − λ_l² [p_l×]` for an end with stiffness
    /// squared `lambda_sq` at `end_position`.
    pub fn moment_cmp_jacobian(&self, lambda_sq: f64, end_position: &Vector3<f64>) -> Matrix3<f64> {
        crate::so3::skew(
            &(self.weighted_position * (lambda_sq / self.stiffness_sq) - end_position * lambda_sq),
        )
    }
}
