//! The optimal control problem over SBCD (SPEC section 4).
//!
//! With `N` intervals, states `x_0 … x_N` (`x_0` fixed) and inputs
//! `u_0 … u_{N−1}`, the problem minimises
//!
//! ```text
//! J = Σ_{k<N} [ L_task,k + L_limit,k + L_compl,k ] + L_task,N(x_N)
//! L_task,k  = ½‖W_x (x_k ⊖ x_k^ref)‖² + ½‖W_u (u_k − u_k^ref)‖²
//! L_compl,k = w_c² Σ_l ( [σ_lk = i] (n_iᵀ(p_lk − o_i))²
//!                       + [σ_lk ≠ ∅] (‖v_l‖² + ‖ω_l‖²) + [σ_lk = ∅] λ_l² )
//! L_limit,k = Σ_i w_b B(g_i(x_k, u_k))
//! ```
//!
//! subject to `x_{k+1} = f(x_k, u_k)`. The constraints `g ≥ 0` are the
//! kinematic boxes, the duration range, and for ends in contact the stiffness
//! range, the smoothed friction cone and the centre-of-pressure and torsion
//! bounds of the sole, measured in the contact surface's frame
//! ([`constraint`]). The relaxed barrier `B` is applied by the solver
//! (`sbcd_solver::barrier`); this module reports `g` and its Jacobians.
//!
//! To keep the solver's workspace fixed when a receding horizon shifts the
//! contact pattern, every interval carries the same rows: those of an end in
//! the air are reported as inactive (`g = 1`, zero Jacobian), which adds
//! exactly nothing to the cost or its derivatives (`B(1) = 0`).

pub mod check;
pub mod constraint;
pub mod contact;
pub mod cost;
mod problem;
mod shift;
mod solution;

pub use contact::{ContactSequence, Surface};
pub use problem::{
    BarrierParams, EndLimits, Limits, OcpDefinition, OcpError, SBCD_MAX_ITERATIONS, SbcdKnotData,
    SbcdProblem, Trajectory, Weights,
};
pub use solution::{CostBreakdown, SolutionFigures};
