//! How a solve ended, its figures, and the errors for bad input.

use crate::observer::{IterationInfo, IterationTimes};
use crate::settings::SettingsError;

/// Why a solve stopped. Every status keeps the best iterate found (the
/// accepted iterates decrease the merit monotonically, so the last accepted
/// one is the best); only [`Status::Converged`] means the stopping test passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// The stopping test passed: gaps closed and no further decrease predicted.
    Converged,
    /// [`crate::Settings::max_iterations`] iterations ran without convergence.
    IterationLimit,
    /// [`crate::Settings::max_steps`] steps were accepted without convergence.
    StepLimit,
    /// [`crate::Settings::deadline`] passed before convergence.
    Deadline,
    /// No step length down to [`crate::Settings::min_step`] decreased the
    /// merit, even with the regularisation at its maximum.
    LineSearchFailed,
    /// The input Hessian could not be factorised below
    /// [`crate::Settings::regularization_max`].
    RegularizationLimit,
    /// A non-finite value (NaN or ±∞) at the initial guess or an accepted
    /// iterate (cost, constraint, transition or derivative) at knot `knot`.
    NonFinite {
        /// The first knot (0 ..= N) where it appeared.
        knot: usize,
    },
    /// The observer returned [`crate::ObserverAction::Stop`].
    StoppedByObserver,
    /// The interior-point solve is stationary at the final barrier weight
    /// with its gaps closed, but a row is below
    /// `−`[`crate::BarrierSettings::max_violation`]: the relaxed barrier's
    /// optimum leaves the constraints (they may have no feasible point).
    ConstraintsViolated,
}

impl Status {
    /// Whether the stopping test passed.
    pub fn is_converged(&self) -> bool {
        matches!(self, Status::Converged)
    }

    /// A stable snake_case name (for files and JSON output).
    pub fn name(&self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "iteration_limit",
            Status::StepLimit => "step_limit",
            Status::Deadline => "deadline",
            Status::LineSearchFailed => "line_search_failed",
            Status::RegularizationLimit => "regularization_limit",
            Status::NonFinite { .. } => "non_finite",
            Status::StoppedByObserver => "stopped_by_observer",
            Status::ConstraintsViolated => "constraints_violated",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Status::NonFinite { knot } => write!(f, "non_finite (knot {knot})"),
            other => f.write_str(other.name()),
        }
    }
}

/// The outcome of one solve: plain figures at the kept iterate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Why the solve stopped.
    pub status: Status,
    /// Iterations (backward passes) performed, including one that confirmed convergence.
    pub iterations: usize,
    /// The cost `J` of the barrier mode: the problem's own in the
    /// interior-point mode, plus the barrier terms in the fixed mode.
    pub cost: f64,
    /// The problem's cost, without barrier terms.
    pub problem_cost: f64,
    /// The barrier terms at the weight in force when the solve ended.
    pub barrier_cost: f64,
    /// Merit value (problem cost, barrier terms and weighted gap norms).
    pub merit: f64,
    /// Largest dynamics gap `‖f(x_k, u_k) ⊖ x_{k+1}‖∞`.
    pub max_gap: f64,
    /// Smallest constraint value (`+∞` without constraints).
    pub min_constraint: f64,
    /// Barrier weight in force at the end.
    pub barrier_weight: f64,
    /// Wall-clock time of the whole solve, seconds.
    pub solve_time_s: f64,
    /// Time summed over all iterations, split into linearize / backward / forward, seconds.
    pub times: IterationTimes,
    /// Backward passes over all iterations (regularisation retries included).
    pub backward_passes: usize,
    /// Line-search trial points over all iterations (corrections included).
    pub trials: usize,
    /// Figures of the last iteration reported to the observer.
    pub last: IterationInfo,
}

/// Bad input to the solver. Numerical trouble during a solve is not an
/// error: it ends the solve with a [`Status`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolverError {
    /// A sequence (`"states"`, `"inputs"` or `"multipliers"`) has the wrong number of entries.
    #[error("`{what}` has {got} entries, expected {expected}")]
    WrongLength {
        /// Which sequence.
        what: &'static str,
        /// Entries required.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// A vector of a sequence has the wrong size.
    #[error("`{what}[{knot}]` has size {got}, expected {expected}")]
    WrongDimension {
        /// Which sequence (`"states"`, `"inputs"` or `"multipliers"`).
        what: &'static str,
        /// Its index.
        knot: usize,
        /// Size required.
        expected: usize,
        /// Size given.
        got: usize,
    },
    /// An entry of the initial state or the guess is NaN or infinite.
    #[error("`{what}[{knot}][{entry}]` = {value} is not finite")]
    NonFiniteInput {
        /// Which sequence (`"states"`; index 0 is the initial state; or `"inputs"`).
        what: &'static str,
        /// Index in the sequence.
        knot: usize,
        /// Entry within the vector.
        entry: usize,
        /// The value.
        value: f64,
    },
    /// A warm-start multiplier ([`crate::Solver::solve_warm`]) is negative or not finite.
    #[error("`multipliers[{knot}][{entry}]` = {value}: must be finite and ≥ 0")]
    InvalidMultiplier {
        /// Knot of the row.
        knot: usize,
        /// Row within the knot.
        entry: usize,
        /// The value.
        value: f64,
    },
    /// A setting is out of range.
    #[error(transparent)]
    InvalidSettings(#[from] SettingsError),
    /// The problem's sizes differ from those the workspace was built for.
    #[error("problem {what} is {got}, but the solver was built for {expected}")]
    ProblemMismatch {
        /// Which size (`"horizon"`, `"state_size"`, `"tangent_size"`, `"input_size"`, `"num_constraints"`).
        what: &'static str,
        /// Size the workspace holds.
        expected: usize,
        /// Size the problem reports.
        got: usize,
    },
    /// The problem itself is unusable (e.g. an empty horizon or a zero-size tangent).
    #[error("invalid problem: {what} = {value}, must be {requirement}")]
    InvalidProblem {
        /// Which size.
        what: &'static str,
        /// Its value.
        value: usize,
        /// What it must satisfy.
        requirement: &'static str,
    },
}
