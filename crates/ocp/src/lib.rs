//! The optimal control problem over SBCD, as the solver sees it.
//!
//! With `N` intervals, states `x_0 … x_N` (`x_0` fixed) and inputs
//! `u_0 … u_{N−1}`:
//!
//! ```text
//! minimise  J = Σ_{k<N} [ L_task,k + L_compl,k ] + L_task,N(x_N)
//! s.t.      x_{k+1} = f(x_k, u_k),   g(x_k, u_k) ≥ 0
//! L_task,k  = ½ (x_k ⊖ x_k^ref)ᵀ diag(w_x) (x_k ⊖ x_k^ref) + ½ (u_k − u_k^ref)ᵀ diag(w_u) (u_k − u_k^ref)
//! L_compl,k = w_c² Σ_l ( [σ_lk = i] (n_iᵀ(p_lk − o_i))²
//!                       + [σ_lk ≠ ∅] (‖v_l‖² + ‖ω_l‖²) + [σ_lk = ∅] λ_l² )
//! ```
//!
//! The rows `g ≥ 0` ([`constraint`]) are the kinematic boxes, the duration
//! range, and for ends in contact the stiffness range, the smoothed friction
//! cone and the centre-of-pressure and torsion bounds of the sole, measured
//! in the contact surface's frame. The solver treats them with its relaxed
//! log barrier (`sbcd_solver::barrier`): in the interior-point mode (the
//! default) it approaches the constrained optimum above; in the fixed mode
//! it minimises `J + w_b Σ B(g)`. This crate reports `g` and its Jacobians,
//! the costs ([`cost`]) and the transition of `sbcd_model`.
//!
//! To keep the solver's workspace fixed when a receding horizon shifts the
//! contact pattern, every interval carries the same rows: those of an end in
//! the air are reported as inactive (`g = 1`, zero Jacobian), which adds
//! exactly nothing to the cost or its derivatives (`B(1) = 0`).
//!
//! `docs/problem.md` states every convention of state, input, cost, rows
//! and files.

pub mod check;
pub mod constraint;
pub mod contact;
pub mod cost;
mod cost_part;
mod definition;
mod problem;
mod solution;
mod window;

pub use contact::{ContactSequence, Extent, Surface};
pub use cost_part::{CostBreakdown, CostPart, SolverFigure};
pub use definition::{
    BarrierParams, EndLimits, Limits, OcpDefinition, OcpError, Trajectory, Weights,
};
pub use problem::{
    INTERIOR_ROWS_ARMIJO, INTERIOR_ROWS_BOUNDARY_STEP, INTERIOR_ROWS_LATE_EXPONENT,
    INTERIOR_ROWS_LATE_SCALE, INTERIOR_ROWS_LATE_STAGE, INTERIOR_ROWS_STAGE_TOLERANCE,
    INTERIOR_ROWS_WEIGHT_EXPONENT, MAX_ENDS, MAX_INTERVALS, SBCD_MAX_ITERATIONS,
    SHORTEST_REMAINDER, SbcdKnotData, SbcdProblem, bounds, check_input_bounds, check_state_bounds,
    duration_range, validate_ends,
};
pub use solution::SolutionFigures;
pub use window::WindowSource;
