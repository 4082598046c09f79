//! Receding-horizon replanning: the call a controller makes every cycle,
//! and the closed loop that makes it.
//!
//! A [`Planner`] owns an [`SbcdProblem`] of `N` intervals (a window of an
//! [`UnboundedReference`], starting at global interval `j_0`), the solver
//! with its workspace, and the last plan. [`Planner::replan`] takes the
//! measured state and the time elapsed since the last replan, at any rate
//! (once per interval, or a controller's fixed 10–100 Hz), and:
//!
//! 1. **advances the phase clock.** With the plan's durations `τ_0, τ_1, …`
//!    (`τ_0` what was left of the running phase), the elapsed time finishes
//!    the largest `c` intervals with `τ_0 + … + τ_{c−1} ≤` elapsed; what is
//!    left over, `e`, is how long interval `c` has been running. A replan
//!    inside a phase (`c = 0`) adds the elapsed time to the running phase's
//!    `e`. An elapsed time past the window's end is bad input;
//! 2. **shifts the window** by `c` ([`SbcdProblem::shift_window`]): `j_0 += c`,
//!    `c` new intervals from the reference at the back, so a walk goes on
//!    for ever, and makes the previous solve's value function one gait
//!    period before the new terminal knot the window's terminal cost
//!    ([`TerminalCost::ValueFunction`]);
//! 3. **sets `x_0`** to the measured state and the phase clock
//!    ([`SbcdProblem::set_first_interval_elapsed`]): `u_0`'s duration is
//!    the remainder of the running phase, whose duration rows and duration
//!    cost apply to the whole phase `e + τ_0`, so a replan inside a phase
//!    neither postpones nor restarts it. The phase may end as soon as its
//!    whole duration is within its limits; one that has run past its
//!    longest duration ends within [`sbcd_ocp::SHORTEST_REMAINDER`] `× 2`.
//!    The reference keeps the task's clock within the phase: its time is
//!    anchored where the running phase began, `t − e`
//!    ([`SbcdProblem::anchor_reference_time`]), so a delay accumulated in
//!    earlier phases (after a push) is not chased;
//! 4. **warm-starts from the last plan advanced by the elapsed time**:
//!    `x_k ← x_{k+c}`, `u_k ← u_{k+c}`, `τ_0` less the time run. The new
//!    tail is guessed as [`TailGuess`] says, and the barrier's multipliers
//!    shift the same way ([`ReplanBarrier`]). A tick commits the running
//!    phase to the input it has been running on, all but its duration
//!    ([`PlannerSettings::running_input_weight`]): inside a phase (`c = 0`),
//!    and after a shift that lands further into the next phase than an
//!    interval's shortest remainder ([`sbcd_ocp::SHORTEST_REMAINDER`]), which
//!    the robot has run on the last plan's input since it began. Inside a
//!    phase it also rolls the plan out
//!    through the model from the measured state with the last plan's
//!    feedback: the advanced knots are slightly off the model (the
//!    rotation sub-steps, the ends' anchors), and the rollout has no gaps,
//!    so an undisturbed tick is converged at its first backward pass;
//! 5. **solves** with an iteration cap and an optional wall-clock deadline (one
//!    accepted step in [`PlannerSettings::real_time_iteration`] mode, unless
//!    the replan follows an event, [`Planner::replan_after_event`]), the
//!    convergence after a full step confirmed by the chord test
//!    ([`PlannerSettings::chord_stopping_test`]: a gradient pass instead of
//!    a linearisation and a backward pass), the multipliers moved by the
//!    full dual step after a short step
//!    ([`PlannerSettings::full_dual_step`]); a solve that fails (line
//!    search, regularisation limit, non-finite value, or the cap of a
//!    warm-barrier solve) is solved once more from the same warm start
//!    with the problem's own barrier schedule, forward pass and damped dual
//!    step, within what is left of the deadline
//!    ([`PlannerSettings::retry_regularization`]), and if that fails too,
//!    from the window's reference ([`PlannerSettings::reference_retry`]:
//!    after a push the reference can be nearer the new optimum than the
//!    disturbed plan).
//!
//! With [`PlannerSettings::interior_rows`] every plan also holds its rows
//! inside its intervals ([`SbcdProblem::set_interior_rows`]; set at
//! [`Planner::new`], which sizes the problem): at a replan inside a phase
//! they cover the remainder, from the measured `x_0` on, and the solves
//! from the reference (the cold solve, the last retry) run without them
//! first, then with them from that plan.
//!
//! The solve's status is reported, never turned into an error: a replan
//! that cannot converge keeps the best iterate found. Errors are for bad
//! input only (a measured state of the wrong size, non-finite, or with a
//! non-unit quaternion; an elapsed time that is negative, not finite or
//! past the window; settings out of range), and a failed call changes
//! nothing.
//!
//! [`SbcdProblem`]: sbcd_ocp::SbcdProblem
//! [`UnboundedReference`]: sbcd_reference::UnboundedReference
//! [`SbcdProblem::shift_window`]: sbcd_ocp::SbcdProblem::shift_window
//! [`SbcdProblem::set_first_interval_elapsed`]: sbcd_ocp::SbcdProblem::set_first_interval_elapsed
//! [`SbcdProblem::anchor_reference_time`]: sbcd_ocp::SbcdProblem::anchor_reference_time
//! [`SbcdProblem::set_interior_rows`]: sbcd_ocp::SbcdProblem::set_interior_rows
//!
//! After the first solve every buffer is in place: a replan allocates
//! nothing (with one thread; a rayon pool may allocate when it schedules
//! work), which `tests/allocations.rs` checks with a counting
//! global allocator.
//!
//! [`closed_loop`] runs a planner against a simulated robot ([`plant`]) at
//! a fixed rate or once per interval: the one loop behind `sbcd mpc`, the
//! Python package and `examples/mpc.rs`; [`interval_check`] measures a plan
//! between its knots with the plant.

pub mod closed_loop;
mod cold;
mod error;
pub mod interval_check;
mod planner;
pub mod plant;
mod report;
mod settings;

pub use error::PlannerError;
pub use planner::Planner;
pub use report::ReplanReport;
pub use settings::{
    DEFAULT_RETRY_REGULARIZATION, DEFAULT_RUNNING_INPUT_WEIGHT, INTERIOR_THRESHOLD_SCALE,
    MAX_DEADLINE_S, PlannerSettings, ReplanBarrier, ReplanBarrierKind, TailGuess, TerminalCost,
};
