//! The instantiated problem as plain data: robot, limits, barrier, weights,
//! contacts and references, and the error that names a bad field.

use nalgebra::{DVector, Vector3};
use sbcd_model::robot::{ModelParams, Robot};
use sbcd_solver::{BarrierMode, BarrierSettings};

use crate::contact::{ContactSequence, Surface};

/// States `x_0 … x_N` and inputs `u_0 … u_{N−1}` of a candidate plan.
pub type Trajectory = (Vec<DVector<f64>>, Vec<DVector<f64>>);

/// Kinematic and sole limits of one end.
#[derive(Debug, Clone, PartialEq)]
pub struct EndLimits {
    /// The end's name (e.g. `right_foot`).
    pub name: String,
    /// Lower corner of the kinematic box, base frame, relative to the CoM (m).
    pub box_min: Vector3<f64>,
    /// Upper corner of the kinematic box (m).
    pub box_max: Vector3<f64>,
    /// Centre-of-pressure range along the sole's x (fore/aft), `[min, max]` (m).
    pub cop_x: [f64; 2],
    /// Centre-of-pressure range along the sole's y (lateral), `[min, max]` (m).
    pub cop_y: [f64; 2],
}

/// Range limits and contact parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Phase duration range `[τ_min, τ_max]` (s).
    pub duration: [f64; 2],
    /// Largest stiffness `λ_max` (1/s).
    pub stiffness_max: f64,
    /// Friction coefficient `μ`.
    pub friction: f64,
    /// Torsional friction coefficient `μ_z` (m: bounds `|η_z| ≤ μ_z f_z`).
    pub torsion: f64,
    /// Smoothing `ς` of the friction cone's apex (N).
    pub friction_smoothing: f64,
}

/// Relaxed log-barrier parameters (applied by the solver, see
/// [`sbcd_solver::barrier`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierParams {
    /// Interior point (the constrained optimum) or a fixed penalty.
    pub mode: BarrierMode,
    /// Weight `w_b` of every barrier term: the first stage's in the
    /// interior-point mode, held in the fixed mode.
    pub weight: f64,
    /// The last stage's weight (interior point only).
    pub final_weight: f64,
    /// Threshold `δ` below which the barrier is quadratic, at `weight`.
    pub threshold: f64,
}

impl Default for BarrierParams {
    /// Interior point from 1e-2 to 1e-8 with threshold 1e-4.
    fn default() -> Self {
        let b = BarrierSettings::default();
        Self {
            mode: b.mode,
            weight: b.weight,
            final_weight: b.final_weight,
            threshold: b.threshold,
        }
    }
}

impl BarrierParams {
    /// A fixed barrier of weight `weight` and threshold `threshold`.
    pub fn fixed(weight: f64, threshold: f64) -> Self {
        Self {
            mode: BarrierMode::Fixed,
            weight,
            final_weight: weight,
            threshold,
        }
    }

    /// The solver's barrier settings (its defaults for the stage schedule).
    pub fn settings(&self) -> BarrierSettings {
        BarrierSettings {
            mode: self.mode,
            weight: self.weight,
            final_weight: self.final_weight,
            threshold: self.threshold,
            ..BarrierSettings::default()
        }
    }
}

/// Diagonal tracking weights: the diagonal of each quadratic form `½ eᵀ diag(w) e`.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Running state weights, tangent ordering (`ndx`).
    pub state: DVector<f64>,
    /// Input weights (`nu`).
    pub input: DVector<f64>,
    /// Terminal state weights (`ndx`).
    pub terminal_state: DVector<f64>,
}

/// A fully instantiated SBCD optimal control problem (docs/problem.md section 8's
/// problem file, in memory). States and inputs are flat vectors in the
/// orderings of [`sbcd_model::layout`].
#[derive(Debug, Clone)]
pub struct OcpDefinition {
    /// Robot parameters.
    pub robot: Robot,
    /// Model parameters (ε, rotation sub-steps).
    pub params: ModelParams,
    /// Contact surfaces.
    pub surfaces: Vec<Surface>,
    /// Per-end limits; their number fixes the number of ends.
    pub ends: Vec<EndLimits>,
    /// Range limits and contact parameters.
    pub limits: Limits,
    /// Barrier parameters.
    pub barrier: BarrierParams,
    /// Complementarity weight `w_c`.
    pub complementarity_weight: f64,
    /// Contact state per interval and end.
    pub contacts: ContactSequence,
    /// The fixed initial state `x_0`.
    pub initial_state: DVector<f64>,
    /// Reference states `x_0^ref … x_N^ref`.
    pub reference_states: Vec<DVector<f64>>,
    /// Reference inputs `u_0^ref … u_{N−1}^ref`.
    pub reference_inputs: Vec<DVector<f64>>,
    /// Tracking weights.
    pub weights: Weights,
}

/// An invalid problem definition: which field, which value, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: {reason}")]
pub struct OcpError {
    /// Path of the offending field, e.g. `limits.duration`.
    pub field: String,
    /// The offending value, as written.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl OcpError {
    /// The same error with its field below `parent` (`com[0]` in
    /// `initial_state` is `initial_state.com[0]`; a whole `state` or `input`
    /// is `parent` itself).
    pub fn within(mut self, parent: &str) -> Self {
        self.field = match self.field.as_str() {
            "state" | "input" | "" => parent.to_owned(),
            field => format!("{parent}.{field}"),
        };
        self
    }

    pub(crate) fn new(
        field: impl Into<String>,
        value: impl std::fmt::Debug,
        reason: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: format!("{value:?}"),
            reason: reason.into(),
        }
    }
}

impl From<sbcd_model::ModelError> for OcpError {
    /// The model's field, value and requirement, as they are.
    fn from(error: sbcd_model::ModelError) -> Self {
        use sbcd_model::ModelError as E;
        let (value, reason) = match &error {
            E::InvalidParameter {
                value, requirement, ..
            } => (format!("{value:?}"), requirement.to_string()),
            E::Inertia { value, reason } => (format!("{value:?}"), reason.to_string()),
            E::NonFinite { value, .. } => (format!("{value:?}"), "must be finite".into()),
            E::NotUnitQuaternion {
                norm, tolerance, ..
            } => (
                format!("a quaternion of norm {norm}"),
                format!("must be a unit quaternion (|norm − 1| ≤ {tolerance})"),
            ),
            E::Length { len, expected, .. } => {
                (format!("{len} entries"), format!("must have {expected}"))
            }
            other => (String::new(), other.to_string()),
        };
        Self {
            field: error.field().to_owned(),
            value,
            reason,
        }
    }
}

impl From<sbcd_solver::SettingsError> for OcpError {
    /// The setting's field, value and requirement.
    fn from(e: sbcd_solver::SettingsError) -> Self {
        Self::new(e.field, e.value, format!("must be {}", e.requirement))
    }
}
