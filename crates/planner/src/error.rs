//! Bad input to the planner.

#[cfg(doc)]
use crate::ReplanReport;

use sbcd_model::robot::ModelError;
use sbcd_ocp::OcpError;
use sbcd_reference::ReferenceError;
use sbcd_solver::SolverError;

/// Bad input to the planner. Numerical trouble is not an error: it is the
/// [`ReplanReport::status`] of a returned plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PlannerError {
    /// The measured state has the wrong number of entries.
    #[error("measured_state has {got} entries, expected {expected}")]
    StateSize {
        /// Entries required (`nx`).
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// An entry of the measured state is NaN or infinite.
    #[error("measured_state[{entry}] = {value} is not finite")]
    NonFiniteState {
        /// Index of the entry (flat state layout).
        entry: usize,
        /// Its value.
        value: f64,
    },
    /// The measured state is otherwise unusable (a non-unit quaternion).
    #[error("measured_state: {0}")]
    InvalidState(OcpError),
    /// The elapsed time is negative, not finite, or reaches past the
    /// window's end (the plan's durations added up).
    #[error(
        "elapsed_time = {value} s: must be finite, ≥ 0 and less than the window's {window_s} s"
    )]
    InvalidElapsedTime {
        /// The value given.
        value: f64,
        /// The window's length by the plan's durations (s).
        window_s: f64,
    },
    /// A setting out of range.
    #[error("planner setting {field} = {value:?}: {requirement}")]
    InvalidSetting {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// The problem definition or the window shift was rejected.
    #[error(transparent)]
    Problem(#[from] OcpError),
    /// The reference generator was rejected.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// The robot or model parameters were rejected.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The solver rejected its input or settings.
    #[error(transparent)]
    Solver(#[from] SolverError),
}

impl PlannerError {
    pub(crate) fn invalid(field: &'static str, value: f64, requirement: &'static str) -> Self {
        Self::InvalidSetting {
            field,
            value,
            requirement,
        }
    }
}
