//! Robot parameters, model parameters and the model's error type.

use nalgebra::{Matrix3, Vector3};

/// Bad input to the model: every variant names the offending field (as the
/// path used in docs/problem.md, section 8 files, e.g. `robot.mass`, `ends[1].orientation`)
/// and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// A parameter outside its valid range.
    #[error("{field} = {value}: {requirement}")]
    InvalidParameter {
        /// Field path, e.g. `robot.mass`.
        field: String,
        /// The rejected value.
        value: f64,
        /// What the value must satisfy.
        requirement: &'static str,
    },
    /// The body inertia is not a finite, symmetric, positive definite matrix.
    #[error("robot.inertia = {value:?} (rows): {reason}")]
    Inertia {
        /// The rejected matrix, row by row.
        value: [[f64; 3]; 3],
        /// Which requirement failed.
        reason: &'static str,
    },
    /// A non-finite number (NaN or infinite) in a state, input or parameter.
    #[error("{field} = {value}: not finite")]
    NonFinite {
        /// Field path, e.g. `ends[0].velocity[2]`.
        field: String,
        /// The rejected value.
        value: f64,
    },
    /// A quaternion whose norm is far from 1.
    #[error("{field} has norm {norm}: not a unit quaternion (|norm − 1| must be ≤ {tolerance})")]
    NotUnitQuaternion {
        /// Field path, e.g. `base` or `ends[1].orientation`.
        field: String,
        /// Its norm.
        norm: f64,
        /// The accepted deviation from 1.
        tolerance: f64,
    },
    /// A flat vector or a list of ends with the wrong length.
    #[error("{field} has length {len}, expected {expected}")]
    Length {
        /// What was measured, e.g. `state` or `input.ends`.
        field: String,
        /// Its length.
        len: usize,
        /// The length the model needs.
        expected: usize,
    },
}

impl ModelError {
    /// The field path this error names.
    pub fn field(&self) -> &str {
        match self {
            Self::InvalidParameter { field, .. }
            | Self::NonFinite { field, .. }
            | Self::NotUnitQuaternion { field, .. }
            | Self::Length { field, .. } => field,
            Self::Inertia { .. } => "robot.inertia",
        }
    }
}

/// Checks that `value` is finite, naming `field` otherwise.
pub(crate) fn check_finite(field: impl FnOnce() -> String, value: f64) -> Result<(), ModelError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ModelError::NonFinite {
            field: field(),
            value,
        })
    }
}

/// Checks every component of a 3-vector, naming `field[i]` otherwise.
pub(crate) fn check_finite_vec3(field: &str, v: &Vector3<f64>) -> Result<(), ModelError> {
    for i in 0..3 {
        check_finite(|| format!("{field}[{i}]"), v[i])?;
    }
    Ok(())
}

/// The physical robot as SBCD sees it: a single rigid body with a
/// momentum offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Robot {
    /// Total mass `m` (kg), finite and > 0.
    pub mass: f64,
    /// Body-frame inertia `I` about the CoM (kg m²), symmetric positive definite.
    pub inertia: Matrix3<f64>,
    /// Body-frame angular momentum offset `L̂` (kg m²/s), default 0.
    pub momentum_offset: Vector3<f64>,
    /// Gravity magnitude (m/s²); the gravity vector is `g = (0, 0, gravity)`
    /// and the CoM obeys `m p̈ = Σ f_l − m g` (docs/problem.md, section 3).
    pub gravity: f64,
}

impl Default for Robot {
    /// The seed's robot (docs/problem.md, section 7): 10 kg, `I = diag(0.25, 0.25, 0.15)`,
    /// no momentum offset, `g = 9.81`.
    fn default() -> Self {
        Self {
            mass: 10.0,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.25, 0.25, 0.15)),
            momentum_offset: Vector3::zeros(),
            gravity: 9.81,
        }
    }
}

/// Heaviest robot (kg): far heavier ones overflow the forces `m λ² (…)`.
pub const MAX_MASS: f64 = 1e6;
/// Largest entry of the inertia, and of the momentum offset.
pub const MAX_INERTIA: f64 = 1e6;
/// Strongest gravity (m/s²).
pub const MAX_GRAVITY: f64 = 1e3;

impl Robot {
    /// Checks every field: mass in (0, [`MAX_MASS`]]; inertia symmetric (to
    /// 1e-9 of its largest entry), positive definite and with entries up
    /// to [`MAX_INERTIA`]; momentum offset entries up to [`MAX_INERTIA`];
    /// gravity's magnitude in (0, [`MAX_GRAVITY`]].
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.mass > 0.0 && self.mass <= MAX_MASS) {
            return Err(ModelError::InvalidParameter {
                field: "robot.mass".into(),
                value: self.mass,
                requirement: "must be > 0 and at most 1e6 kg",
            });
        }
        let rows = [0, 1, 2].map(|r| [0, 1, 2].map(|c| self.inertia[(r, c)]));
        let inertia_error = |reason| ModelError::Inertia {
            value: rows,
            reason,
        };
        if self
            .inertia
            .iter()
            .any(|v| !(v.is_finite() && v.abs() <= MAX_INERTIA))
        {
            return Err(inertia_error(
                "entries must be finite and within ±1e6 kg m²",
            ));
        }
        let scale = self.inertia.amax();
        if (self.inertia - self.inertia.transpose()).amax() > 1e-9 * scale {
            return Err(inertia_error("must be symmetric"));
        }
        if scale <= 0.0 || self.inertia.cholesky().is_none() {
            return Err(inertia_error("must be positive definite"));
        }
        for i in 0..3 {
            let v = self.momentum_offset[i];
            if !(v.is_finite() && v.abs() <= MAX_INERTIA) {
                return Err(ModelError::InvalidParameter {
                    field: format!("robot.momentum_offset[{i}]"),
                    value: v,
                    requirement: "must be finite and within ±1e6 kg m²/s",
                });
            }
        }
        if !(self.gravity > 0.0 && self.gravity <= MAX_GRAVITY) {
            return Err(ModelError::InvalidParameter {
                field: "robot.gravity".into(),
                value: self.gravity,
                requirement: "must be > 0 and at most 1e3 m/s² (its magnitude: the gravity vector points up)",
            });
        }
        Ok(())
    }

    /// The gravity vector `g = (0, 0, gravity)`.
    pub fn gravity_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, self.gravity)
    }
}

/// Most base-rotation sub-steps per interval: each costs a rotation and its
/// Jacobian per evaluation, and the model's scratch holds one orientation each.
pub const MAX_ROTATION_SUBSTEPS: usize = 10_000;

/// How the base rotation is integrated over a sub-step (docs/problem.md,
/// section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RotationScheme {
    /// `q'_{i+1} = Exp(ω_i τ') ⊗ q'_i`, the rate at the sub-step's start:
    /// first order in `τ'` (the seed's scheme).
    FirstOrder,
    /// The explicit midpoint rule on SO(3): a half step `Exp(ω_i τ'/2) ⊗ q'_i`
    /// gives the rate `ω_{i+½}` at the sub-step's middle, and
    /// `q'_{i+1} = Exp(ω_{i+½} τ') ⊗ q'_i`: second order in `τ'`. The default.
    #[default]
    Midpoint,
}

impl RotationScheme {
    /// Every scheme, in the order the docs list them.
    pub const ALL: [Self; 2] = [Self::FirstOrder, Self::Midpoint];

    /// The name in task and problem files: `first-order` or `midpoint`.
    pub fn name(self) -> &'static str {
        match self {
            Self::FirstOrder => "first-order",
            Self::Midpoint => "midpoint",
        }
    }

    /// Rate evaluations per sub-step: 1 (first order) or 2 (midpoint).
    pub fn stages(self) -> usize {
        match self {
            Self::FirstOrder => 1,
            Self::Midpoint => 2,
        }
    }
}

/// Numerical parameters of the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelParams {
    /// `ε` in `λ̄² = Σ λ_l² + ε²` (s⁻¹), finite and > 0, default 1e-6:
    /// keeps `λ̄ > 0` in flight.
    pub epsilon: f64,
    /// Number of base-rotation sub-steps `n_div` per interval, ≥ 1, default 16
    /// (with the midpoint scheme, the shipped tasks then stay within 3e-3
    /// rad of the rotation ODE; docs/problem.md, section 4).
    pub rotation_substeps: usize,
    /// How each sub-step integrates the base rotation, default
    /// [`RotationScheme::Midpoint`].
    pub rotation_scheme: RotationScheme,
    /// Peak height `H` (m) of a swinging end's lifted path above its
    /// straight line ([`crate::swing`]), finite and ≥ 0, default 0.05.
    pub swing_height: f64,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self {
            epsilon: 1e-6,
            rotation_substeps: 16,
            rotation_scheme: RotationScheme::default(),
            swing_height: 0.05,
        }
    }
}

impl ModelParams {
    /// Checks `epsilon` (finite, > 0), `rotation_substeps` (in 1 ..=
    /// [`MAX_ROTATION_SUBSTEPS`]) and `swing_height` (finite, ≥ 0).
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return Err(ModelError::InvalidParameter {
                field: "model.epsilon".into(),
                value: self.epsilon,
                requirement: "must be finite and > 0",
            });
        }
        if self.rotation_substeps == 0 || self.rotation_substeps > MAX_ROTATION_SUBSTEPS {
            return Err(ModelError::InvalidParameter {
                field: "model.rotation_substeps".into(),
                value: self.rotation_substeps as f64,
                requirement: "must be in 1 ..= 10000",
            });
        }
        if !(self.swing_height.is_finite() && self.swing_height >= 0.0) {
            return Err(ModelError::InvalidParameter {
                field: "model.swing_height".into(),
                value: self.swing_height,
                requirement: "must be finite and ≥ 0",
            });
        }
        Ok(())
    }
}
