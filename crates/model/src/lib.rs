//! Stiffness-Based Centroidal Dynamics (SBCD): the closed-form transition of
//! Tazaki, "Trajectory generation for legged robots based on a closed-form
//! solution of centroidal dynamics", IEEE RA-L 2024, with hand-derived
//! Jacobians. `docs/problem.md` (sections 2–4) defines what this crate implements;
//! the maths is restated here.
//!
//! # State, input, tangent space
//!
//! A robot with `n_e` ends (feet, hands). The state point is
//! `x = [p, q, v, L, t, (p_l, q_l) per end]` (size `14 + 7 n_e`): CoM position
//! `p`, base orientation `q` (unit quaternion, scalar first), CoM velocity
//! `v`, angular momentum about the CoM `L`, time `t`, end positions `p_l` and
//! orientations `q_l`. The input is `u = [τ, (v_l, ω_l, λ_l, r_l, η̂_l) per end]`
//! (size `1 + 13 n_e`): duration, end linear and (world) angular velocity,
//! stiffness, CMP offset and scaled moment. The tangent is
//! `dx = [p, θ, v, L, t, (p_l, θ_l) per end]` (size `13 + 6 n_e`); see
//! [`layout`] for offsets, [`state`] for named types.
//!
//! Perturbations of orientations are world-frame (left):
//! `q ⊕ δθ = Exp(δθ) ⊗ q`, `q1 ⊖ q0 = Log(q1 ⊗ q0⁻¹)` ([`manifold`], [`so3`]).
//! Every Jacobian in this crate lives in these coordinates.
//!
//! # Wrenches and aggregates ([`wrench`])
//!
//! With gravity `g = (0, 0, g_z)` (pointing up: `m p̈ = Σ f_l − m g`):
//!
//! ```text
//! f_l = m λ_l² (p − p_l − r_l)        η_l = m λ_l² η̂_l
//! λ̄² = Σ λ_l² + ε²                    λ̄² r̄ = Σ λ_l² r_l
//! η̄ = (Σ λ_l² p_l + g) × r̄ + Σ λ_l² (η̂_l − p_l × r_l)
//! a₀ = λ̄² p − Σ λ_l² (p_l + r_l) − g  (the CoM acceleration at t_k)
//! ```
//!
//! so that `p̈ = λ̄² (p − p̄ − r̄)` with `λ̄² p̄ = Σ λ_l² p_l + g`, and
//! `L̇ = m (p̈ × r̄ + η̄)`, which equals `Σ (p_l − p) × f_l + η_l` exactly
//! (the ε² term of `p̈` drops out of `L̇` because `λ̄² r̄ = Σ λ_l² r_l`).
//! Inputs and end positions are held over an interval.
//!
//! # Closed form ([`transition`])
//!
//! With `C = cosh(λ̄Δ)`, `S = sinh(λ̄Δ)` and `Δ` the time since `t_k`:
//!
//! ```text
//! p(Δ) = p_k + (S/λ̄) v_k + ((C − 1)/λ̄²) a₀
//! v(Δ) = C v_k + (S/λ̄) a₀
//! L(Δ) = L_k + m ((v(Δ) − v_k) × r̄ + Δ η̄)
//! ```
//!
//! evaluated through `a₀`, never through `p̄` (which is ~1e13 m in flight), and
//! with `S/λ̄`, `(C − 1)/λ̄²` by series when `λ̄²Δ² < 0.25`, so that flight
//! (all `λ_l = 0`) is ballistic to rounding. `p_{k+1} = p(τ)`, `v_{k+1} = v(τ)`,
//! `L_{k+1} = L(τ)`, `t_{k+1} = t_k + τ`.
//!
//! # Base rotation
//!
//! `n_div` equal sub-steps `τ' = τ/n_div` from `q'_0 = q_k`, with the rate
//! `ω(q, Δ) = R(q) I⁻¹ (R(q)ᵀ L(Δ) − L̂)` (body inertia `I`, body momentum
//! offset `L̂`). The default, second-order midpoint scheme
//! ([`RotationScheme::Midpoint`]):
//!
//! ```text
//! q_m = Exp(ω(q'_i, iτ') τ'/2) ⊗ q'_i,   q'_{i+1} = Exp(ω(q_m, (i + ½)τ') τ') ⊗ q'_i
//! ```
//!
//! or the first-order scheme `q'_{i+1} = Exp(ω(q'_i, iτ') τ') ⊗ q'_i`;
//! `q_{k+1} = q'_{n_div}`.
//! Ends move kinematically: `p_{l,k+1} = p_{l,k} + τ v_l`,
//! `q_{l,k+1} = Exp(τ ω_l) ⊗ q_{l,k}`. A swinging end's path is that line
//! lifted by a parabola over the whole swing, its fraction counted per
//! interval so that the path of an interval depends on that interval alone
//! ([`swing`]).
//!
//! # Jacobians
//!
//! `F_x = ∂x_{k+1}/∂x_k` (`ndx × ndx`) and `F_u = ∂x_{k+1}/∂u_k` (`ndx × nu`)
//! are derived by hand ([`transition`] documents the chain through `λ̄`, `r̄`,
//! `η̄`, `a₀` and the forward accumulation through every rotation sub-step),
//! and [`check`] compares them with finite differences on the manifold.
//!
//! # Example
//!
//! ```
//! use sbcd_model::{ModelParams, Robot, Sbcd, State, Input};
//! use nalgebra::{DMatrix, Vector3};
//!
//! let model = Sbcd::new(Robot::default(), ModelParams::default(), 2).unwrap();
//! let mut state = State::zeros(2);
//! state.com = Vector3::new(0.0, 0.0, 0.72);
//! state.ends[0].position = Vector3::new(0.0, -0.14, 0.0);
//! state.ends[1].position = Vector3::new(0.0, 0.14, 0.0);
//! let mut input = Input::zeros(2);
//! input.duration = 1.0;
//! for end in &mut input.ends {
//!     end.stiffness = (9.81f64 / 0.72 / 2.0).sqrt(); // each end carries half the weight
//! }
//! let (x, u) = (state.to_flat(), input.to_flat());
//! let layout = model.layout();
//! let mut data = model.create_data();
//! let mut x_next = vec![0.0; layout.nx()];
//! let mut fx = DMatrix::zeros(layout.ndx(), layout.ndx());
//! let mut fu = DMatrix::zeros(layout.ndx(), layout.nu());
//! model.step_with_jacobians(&x, &u, &mut data, &mut x_next, &mut fx, &mut fu);
//! let next = State::from_flat(&x_next, 2).unwrap();
//! // Standing still: the CoM stays put.
//! assert!((next.com - state.com).norm() < 1e-9);
//! ```

pub mod check;
pub mod hull;
pub mod layout;
pub mod manifold;
pub mod pattern;
pub mod robot;
pub mod so3;
pub mod state;
pub mod swing;
pub mod transition;
pub mod wrench;

pub use pattern::JacobianPattern;
pub use robot::{MAX_ROTATION_SUBSTEPS, ModelError, ModelParams, Robot, RotationScheme};
pub use state::{EndInput, EndState, Input, State};
pub use swing::SwingInterval;
pub use transition::{Boundary, BoundaryJacobian, BufferVisitor, Centroidal, Sbcd, TransitionData};
pub use wrench::{Aggregates, Wrench, end_wrench};
