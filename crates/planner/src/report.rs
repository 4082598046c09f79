//! The figures of one (re)plan.

#[cfg(doc)]
use crate::PlannerSettings;

use sbcd_solver::Status;

/// The figures of one (re)plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplanReport {
    /// How the solve ended; only [`Status::Converged`] passed the stopping test.
    pub status: Status,
    /// Solver iterations, including the one that confirms convergence (by
    /// a backward pass or the chord test), and those of the retries.
    pub iterations: usize,
    /// Whether the first solve failed and was retried
    /// ([`PlannerSettings::retry_regularization`]); `status` is the retry's.
    pub retried: bool,
    /// Whether the retry failed too and the last solve started from the
    /// reference ([`PlannerSettings::reference_retry`]).
    pub from_reference: bool,
    /// Wall-clock time of the whole call (shift, warm start, solve), seconds.
    pub latency_s: f64,
    /// Wall-clock time of the solve alone, seconds.
    pub solve_time_s: f64,
    /// Intervals dropped from the front of the window by this call.
    pub dropped_intervals: usize,
    /// Global index `j_0` of the window's first interval after this call.
    pub first_interval: usize,
    /// The phase clock after this call: seconds of the window's interval 0
    /// that have run (0 when replanning once per interval, at its start).
    pub time_into_interval_s: f64,
    /// The whole duration of the running phase in the new plan (s): the
    /// phase clock plus `τ_0`, what the planner chose for it.
    pub phase_duration_s: f64,
    /// Cost including barrier terms.
    pub cost: f64,
    /// Largest dynamics gap of the plan.
    pub max_gap: f64,
    /// Smallest constraint value over every row of the horizon, as the
    /// solver reports it.
    pub min_constraint: f64,
    /// Smallest constraint value over the rows the plan can change: all
    /// but the kinematic boxes at knot 0, which depend on the measured
    /// state alone (`≥ 0`: the plan is feasible).
    pub min_plan_constraint: f64,
    /// Smallest kinematic-box row at knot 0: the measured feet against the
    /// measured base, which no input can change (negative when the plant
    /// has left the model's boxes).
    pub min_measured_constraint: f64,
}
