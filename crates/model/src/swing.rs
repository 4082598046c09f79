//! The lifted swing path (docs/problem.md, section 4).
//!
//! A swing is an end's time in the air between a lift-off at `t_a` and a
//! touchdown at `t_b > t_a`. The model moves a swinging end along straight
//! lines (`p_l + Δ v_l` inside each interval); the path the plan uses lifts
//! that line along world z by a parabola of peak height `H`
//! ([`crate::ModelParams::swing_height`]) at mid-swing:
//!
//! ```text
//! p̃_l(t) = p_l(t) + h(t) e_z,   h(t) = 4 H σ (1 − σ),   σ = (t − t_a)/(t_b − t_a) ∈ [0, 1]
//! ```
//!
//! `h` is zero at lift-off and touchdown, so the lifted path meets the
//! plan's end positions at both contacts, and it is continuous across the
//! intervals a swing spans (`σ` runs over the whole swing, not per interval).

use nalgebra::Vector3;

/// One swing of one end: lift-off and touchdown times (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Swing {
    /// When the end leaves its surface (`t_a`).
    pub lift_off: f64,
    /// When it lands again (`t_b`).
    pub touchdown: f64,
}

impl Swing {
    /// The fraction `σ ∈ [0, 1]` of the swing done at time `t` (clamped;
    /// 0 for a swing without duration).
    pub fn fraction(&self, t: f64) -> f64 {
        let duration = self.touchdown - self.lift_off;
        if duration > 0.0 {
            ((t - self.lift_off) / duration).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// The lift `h(t) = 4 H σ (1 − σ)` above the straight path (m), for a
    /// peak height `height`.
    pub fn lift(&self, height: f64, t: f64) -> f64 {
        let s = self.fraction(t);
        4.0 * height * s * (1.0 - s)
    }

    /// The lifted position `p̃_l(t)` of an end whose straight (planned)
    /// position at `t` is `straight`.
    pub fn position(&self, height: f64, straight: &Vector3<f64>, t: f64) -> Vector3<f64> {
        straight + Vector3::new(0.0, 0.0, self.lift(height, t))
    }
}
