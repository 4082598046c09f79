//! The per-iteration hook: a small `Copy` record of figures plus read access
//! to the current rollout. Nothing here allocates.

use nalgebra::DVector;

/// Where the time of one iteration went, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationTimes {
    /// Derivatives of every knot (knot-parallel).
    pub linearize_s: f64,
    /// Backward (Riccati) pass, including regularisation retries.
    pub backward_s: f64,
    /// Forward passes of the line search, including rejected trials.
    pub forward_s: f64,
}

/// The figures of one solver iteration. Iteration 0 describes the initial
/// guess (no step taken yet: step and decreases are zero).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationInfo {
    /// Iteration number (0 = initial guess).
    pub iteration: usize,
    /// The cost `J` of the barrier mode at the accepted iterate (see [`crate::SolveReport::cost`]).
    pub cost: f64,
    /// The problem's cost, without barrier terms.
    pub problem_cost: f64,
    /// The barrier terms at the weight in force.
    pub barrier_cost: f64,
    /// Merit value (problem cost, barrier terms and the weighted sum of gap norms) at the accepted iterate.
    pub merit: f64,
    /// Decrease the quadratic model predicted for the accepted step.
    pub expected_decrease: f64,
    /// Decrease actually obtained.
    pub actual_decrease: f64,
    /// Accepted line-search step length α in (0, 1], or 0 when no step was taken.
    pub step: f64,
    /// Regularisation added to the Hessians in the backward pass.
    pub regularization: f64,
    /// Largest dynamics gap ‖f(x_k, u_k) ⊖ x_{k+1}‖_∞ over the horizon.
    pub max_gap: f64,
    /// Smallest constraint value over all knots and rows (`+∞` without constraints).
    pub min_constraint: f64,
    /// Barrier weight in force at this iteration.
    pub barrier_weight: f64,
    /// Infinity norm of the feedforward input step (a stationarity measure).
    pub feedforward_norm: f64,
    /// Backward passes run, one plus a retry per failed factorisation (none
    /// in an iteration that the chord test ended).
    pub backward_passes: usize,
    /// Trial points the line search evaluated, second-order corrections
    /// included (each one evaluates every knot).
    pub trials: usize,
    /// Wall-clock split of the iteration.
    pub times: IterationTimes,
}

/// Read access to the solver's current iterate.
#[derive(Debug, Clone, Copy)]
pub struct Rollout<'a> {
    /// States `x_0 … x_N` (points).
    pub states: &'a [DVector<f64>],
    /// Inputs `u_0 … u_{N−1}`.
    pub inputs: &'a [DVector<f64>],
}

/// What the observer asks of the solver after an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ObserverAction {
    /// Go on iterating.
    Continue,
    /// Stop now; the solve ends with [`crate::Status::StoppedByObserver`].
    Stop,
}

/// A hook called once for the initial guess and once after every iteration.
///
/// `Send` because a solve with more than one thread runs on a worker of
/// the solver's pool, and the observer is called there.
pub trait Observer: Send {
    /// Record one iteration.
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction;
}

/// The observer that does nothing (and costs nothing).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    #[inline]
    fn observe(&mut self, _info: &IterationInfo, _rollout: Rollout<'_>) -> ObserverAction {
        ObserverAction::Continue
    }
}

impl<F: FnMut(&IterationInfo, Rollout<'_>) -> ObserverAction + Send> Observer for F {
    fn observe(&mut self, info: &IterationInfo, rollout: Rollout<'_>) -> ObserverAction {
        self(info, rollout)
    }
}
