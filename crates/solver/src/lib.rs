//! A constrained iLQR/DDP solver on manifolds, with relaxed log barriers and
//! multiple shooting. It knows nothing about robots: a problem implements
//! [`Problem`] and the solver does the rest.
//!
//! # The optimal control problem
//!
//! Over `N` intervals, states `x_0 … x_N` on a manifold (`⊕` integrates a
//! tangent vector, `⊖` takes differences; all derivatives are in tangent
//! coordinates) and inputs `u_0 … u_{N−1}`, with `x_0` fixed:
//!
//! ```text
//! min  Σ_{k<N} [ ℓ_k(x_k, u_k) + w_b Σ_i B(g_k,i(x_k, u_k)) ] + ℓ_N(x_N) + w_b Σ_i B(g_N,i(x_N))
//! s.t. x_{k+1} = f_k(x_k, u_k)
//! ```
//!
//! where the constraints `g ≥ 0` enter through the relaxed log barrier
//! ([`barrier`]): `B(g) = −log g` for `g ≥ δ`, and the quadratic
//! `½((g − 2δ)/δ)² − ½ − log δ` below, C² with `B″ > 0`, so that violated
//! constraints keep a finite cost and a restoring gradient.
//!
//! # Barrier modes
//!
//! [`BarrierMode::Fixed`] holds `w_b` and `δ`: the solve minimises the
//! penalised cost above, whose optimum keeps slack on every row.
//! [`BarrierMode::InteriorPoint`] (the default) approaches the constrained
//! problem `min Σ ℓ_k + ℓ_N s.t. x_{k+1} = f_k(x_k, u_k), g ≥ 0`: the
//! weight is lowered in stages from [`BarrierSettings::weight`] to
//! [`BarrierSettings::final_weight`] by IPOPT's superlinear rule
//! `w ← max(w_final, min(κ w, w^θ))`, the threshold shrinks with it
//! (`δ = δ_0 (w / w_0)^p`, `p` = [`BarrierSettings::threshold_exponent`],
//! 1 by default, so that an active row, which sits at `g ≈ w / z` for its
//! multiplier `z`, stays on the log branch; above 1 the first stages are
//! relaxed more than the last), and the
//! barrier's curvature is the primal-dual `z / g` of per-row multiplier
//! estimates rather than `w / g²`, so that the steps after a weight
//! change are not overrated ([`barrier`] gives the multiplier update:
//! after a step `α`, by `α` of its Newton step, or with
//! [`Settings::full_dual_step`] by all of it, so that a row that cut the
//! step short stops the next one). A
//! stage ends when a full step predicted a decrease below
//! `stage_tolerance · w` with gaps as small, and the next iteration
//! linearises under the new weight; the iterate and the multipliers carry
//! over. Rows the problem calls late ([`Problem::late_constraint_row`])
//! can enter at a later stage, [`BarrierSettings::late_rows_stage`]
//! (a continuation in one solve): before it they are inactive
//! placeholders (no cost, slope or curvature, multiplier 0, left out of the
//! smallest row), from it on they start at their primal multiplier, with the
//! threshold `S δ (w / w_0)^(e − 1)` (`S`, `e` the late rows' threshold
//! scale and exponent); they are in at the last stage whatever the setting.
//! The reported cost `J` is the problem's alone; the barrier's value
//! is reported apart. [`Solver::solve_warm`] starts at the last stage with
//! multipliers it is given (a receding horizon's shifted ones), which the
//! first linearisation takes as a step of length zero; after a solve,
//! [`Solver::multipliers`] and [`Solver::value_function`] (the backward
//! pass's quadratic model of the cost-to-go at each knot) are what the next
//! window can start from.
//!
//! # Multiple shooting and the backward pass
//!
//! The iterate `(x, u)` need not satisfy the dynamics: the gaps
//! `f̄_{k+1} = f_k(x_k, u_k) ⊖ x_{k+1}` are part of the linear model
//! `δx_{k+1} = F_x δx_k + F_u δu_k + f̄_{k+1}` (Mastalli et al., "Crocoddyl:
//! an efficient and versatile framework for multi-contact optimal control",
//! ICRA 2020: the FDDP algorithm). Costs use Gauss-Newton Hessians (barrier
//! terms add `w_b B′ ∇g` and `w_b B″ ∇g∇gᵀ`). With `V_N = ℓ_N`, the Riccati
//! recursion (Mayne 1966; Jacobson & Mayne, "Differential Dynamic
//! Programming", 1970) runs backwards:
//!
//! ```text
//! v_{k+1}  = V_x,k+1 + V_xx,k+1 f̄_{k+1}                  (gap-corrected gradient)
//! Q_x  = ℓ_x + F_xᵀ v_{k+1}           Q_u  = ℓ_u + F_uᵀ v_{k+1}
//! Q_xx = ℓ_xx + F_xᵀ V_xx F_x         Q_ux = ℓ_ux + F_uᵀ V_xx F_x
//! Q_uu = ℓ_uu + F_uᵀ V_xx F_u + ρ I   = L Lᵀ  (Cholesky)
//! k = −Q_uu⁻¹ Q_u    K = −Q_uu⁻¹ Q_ux
//! V_x = Q_x − Q_xu Q_uu⁻¹ Q_u          V_xx = Q_xx − Q_xu Q_uu⁻¹ Q_ux
//! ```
//!
//! (computed as `V_xx = Q_xx − YᵀY` with `Y = L⁻¹Q_ux`, exactly symmetric,
//! and `V_x = Q_x − Yᵀy` with `y = L⁻¹Q_u`: one left-looking Cholesky pass
//! over the panel `[Q_uu + ρI; Q_xu; Q_uᵀ]` gives `L` and, in its lower rows,
//! `Yᵀ = Q_xu L⁻ᵀ` and `yᵀ`; then `[Kᵀ; kᵀ] = −[Yᵀ; yᵀ] L⁻¹` by one
//! substitution on those rows, with no explicit `L⁻¹`;
//! when `F_x` and `F_u` are at most a quarter non-zero, as the identity and
//! zero rows of integrator states make them, the linearisation stores them
//! without their zeros (on the pattern of [`Problem::dynamics_pattern`]
//! when the problem states one, else on the non-zeros it finds), and the
//! products with `F` run over the stored entries: `M = V_xx F_x`,
//! `N = V_xx F_u`, then `Q_xx = MᵀF_x` and `Q_uu = NᵀF_u` on their lower
//! triangles and `Q_ux = NᵀF_x`; so do the matrix-vector products of the
//! backward pass, the model along the step and the corrections, which sum in
//! the dense kernels' order and give the same bits).
//! The regularisation `ρ` adapts as in Tassa, Erez & Todorov, "Synthesis and
//! stabilization of complex behaviors through online trajectory
//! optimization", IROS 2012: a failed factorisation raises it (from 0 to
//! `regularization_min`, then by `regularization_factor`), a full step
//! lowers it (to 0 below the minimum), a tiny step (`α ≤ 0.01`) raises it,
//! and so does an accepted step whose actual merit decrease is below 25 % of
//! the predicted one (a trust-region ratio test: the model overrates the
//! step, so the next one should be more conservative).
//!
//! # Forward pass, merit and line search
//!
//! A trial with step `α` is a nonlinear rollout that closes the gaps by the
//! fraction `α`:
//!
//! ```text
//! x̂_0 = x_0,  û_k = u_k + α k_k + K_k (x̂_k ⊖ x_k),  x̂_{k+1} = f_k(x̂_k, û_k) ⊕ (−(1 − α) f̄_{k+1})
//! ```
//!
//! Along this path the linear model gives `δx(α) = α δx(1)`, so the cost
//! model is `m(α) = α s + ½ α² c`, with slope `s` and curvature `c` measured
//! by rolling the full step through the linearised dynamics. Steps are
//! judged on the merit `φ = J + μ Σ_k ‖f̄_k‖₁`, whose predicted decrease is
//! `−m(α) + μ α Σ‖f̄‖₁`; `μ` starts at `gap_merit_weight` and is raised when
//! needed to `(s + ½ max(c, 0)) / ((1 − ρ_m) Σ‖f̄‖₁)` with `ρ_m = 0.1`, so that
//! the step is a descent direction of the merit (Nocedal & Wright, Numerical
//! Optimization, eq. 18.36). Backtracking halves `α` from 1 until the Armijo
//! test `φ(α) ≤ φ(0) − c_A · predicted(α)` holds; a trial with any
//! non-finite value (an overflowing transition) is rejected like a poor one.
//! If no `α ≥ min_step` passes, the regularisation rises and the backward
//! pass is repeated at the same point. With [`Settings::boundary_step`]
//! (off by default) the first reduction may instead be the fraction to the
//! boundary along the rejected trial's row changes, `α_b = min τ g₀ α /
//! (g₀ − g_α)` over the rows with `g₀ > 0` and `g_α < (1 − τ) g₀`, when it
//! lies between `α/2` and `α`.
//!
//! With [`ForwardPass::MultipleShooting`] the trial moves states and inputs
//! along the linear model, `x̂_k = x_k ⊕ α δx_k`, `û_k = u_k + α δu_k`, and
//! its gaps `ĝ` are whatever the dynamics give: `(1 − α) f̄` plus a
//! curvature error of order `α² ‖δ‖²`. On stiff, unstable dynamics that
//! error rejects steps whose cost model is accurate, so a rejected trial
//! whose gaps fall short of `(1 − α) f̄` gets up to
//! `second_order_corrections` second-order corrections (Nocedal & Wright,
//! §18.3; Wächter & Biegler 2006, §2.4): the residual
//! `r_k = ĝ_k − (1 − α) f̄_k` (accumulated over the corrections) is fed to
//! the same factorised subproblem as extra gaps without cost gradient,
//!
//! ```text
//! v_N = V_xx,N r_N,   k^s_k = −Q_uu⁻¹ F_uᵀ v_{k+1},   v_k = F_xᵀ v_{k+1} + K_kᵀ F_uᵀ v_{k+1} + V_xx,k r_k
//! δu_k = α k_k + k^s_k + K_k δx_k,   δx_{k+1} = F_x δx_k + F_u δu_k + α f̄_{k+1} + r_{k+1}
//! ```
//!
//! and the corrected trial is judged on the same predicted decrease. A
//! correction costs a few matrix-vector products per knot and one trial.
//! Without corrections the step is linear in `α` (`δx_0 = 0`), so the full
//! step, rolled out once per iteration with the cost model, is stored and
//! every trial scales it; a correction's own step (`k^s`, `r`) is rolled
//! out once and added.
//!
//! # Stopping
//!
//! The stationarity measure is the decrease the quadratic model predicts
//! for the full step, `|s + ½ c|` (half the squared Newton decrement of
//! the barrier problem in the metric of the backward pass), or the
//! feedforward `‖k‖∞` (below `feedforward_tolerance`). Converged when,
//! at the last barrier stage, it is below `decrease_tolerance` and every gap
//! is below `gap_tolerance`; in the interior-point mode also every row
//! must be at least `−max_violation` (rows of knot 0 that no input moves,
//! which the fixed initial state sets, are exempt), else the status is
//! [`Status::ConstraintsViolated`].
//!
//! With [`Settings::chord_stopping_test`], an iteration that follows a
//! full, very successful step at the last barrier stage, from a backward
//! pass without regularisation (regularised factors would understate the
//! decrease), first linearises
//! to first order only (gradients, transitions, rows) and measures the
//! decrease with the last backward pass's factors `L_k` (`Q_uu = L_k L_kᵀ`)
//! and gains `K_k`:
//!
//! ```text
//! v_N = ℓ_x,N,   q_u,k = ℓ_u,k + F_u,kᵀ v_{k+1},   v_k = ℓ_x,k + F_x,kᵀ v_{k+1} + K_kᵀ q_u,k
//! decrease ≈ ½ Σ_k ‖L_k⁻¹ q_u,k‖²
//! ```
//!
//! (the Newton model's decrease, exact when the factors are the point's
//! own; a chord estimate one step later). Below `decrease_tolerance`, with
//! every gap closed, the solve is converged without the backward pass that
//! would only confirm it; otherwise the iteration completes the
//! linearisation and goes on as usual. The iteration cap, the cap on accepted
//! steps ([`Settings::max_steps`]: one is a real-time iteration), the deadline, the
//! regularisation limit, a failed line search, a non-finite value at an
//! accepted point or the observer end the solve with a [`Status`]; the
//! kept iterate is always the best one found.
//!
//! # Second-order check
//!
//! The Gauss-Newton model cannot tell a minimum from a stationary point
//! where the costates times the transitions' curvature make the true
//! Hessian indefinite. [`second_order_check`] computes the exact Hessian
//! blocks of the Lagrangian by central differences of the analytic
//! gradients and runs the Riccati recursion with them: at a point with
//! zero gaps and `Q_u ≈ 0`, every `Q_uu` positive definite means a strict
//! local minimum (the second-order sufficient condition on the tangent
//! space of the dynamics). A diagnostic: it allocates and costs
//! `2 (n_dx + n_u)` linearisations per knot.
//!
//! # Performance
//!
//! [`Solver::new`] allocates everything; an iteration then allocates
//! nothing, on any number of threads (tests count). With `threads > 1`
//! linearisation and evaluation split their knots into chunks with `join`
//! on the solver's rayon pool, whose jobs live on the stack; the whole solve
//! runs on a worker of the pool (so an [`Observer`] is `Send`), and each
//! phase runs on the solving thread alone where that measured faster.
//! Float reductions stay sequential, so results are bitwise identical for
//! any thread count. Each thread linearises into its own scratch and keeps
//! per knot only what later phases read (the cost derivatives and `F`,
//! compressed where it is sparse). The small dense products use
//! allocation-free kernels (nalgebra's `gemm` allocates packing buffers
//! for dynamic sizes above 5).
//!
//! # Kernel paths
//!
//! The dense kernels exist in three builds of the same code, one per
//! [`KernelPath`]: portable (what the build targets; SSE2 on baseline
//! x86-64, a product then a sum), AVX2 with FMA (x86-64-v3, 8 × 4 register
//! blocks) and AVX-512 (x86-64-v4, 16 × 4 blocks). The first call detects
//! the CPU's features and caches the widest path it has
//! ([`KernelPath::detected`]; [`KernelPath::select`] picks a narrower one
//! before that, as `sbcd bench --kernel-path` does); safe target-feature calls (`pulp`) run the
//! kernels there, so a binary built for baseline x86-64 runs them at the
//! CPU's width and no build needs `target-cpu=native`. The two AVX paths
//! give the same bits (they fuse the same multiply-adds in the same order);
//! the portable path differs from them in the last bits, so a solve on a
//! CPU without AVX2 and FMA may take another iteration count.
//!
//! # Example
//!
//! ```
//! use sbcd_solver::benchmarks::Unicycle;
//! use sbcd_solver::{NoObserver, Settings, Solver, Status};
//!
//! let problem = Unicycle::benchmark(200);
//! let (states, inputs) = problem.initial_guess();
//! let mut solver = Solver::new(&problem, Settings::default()).unwrap();
//! let report = solver.solve(&problem, &states, &inputs, &mut NoObserver).unwrap();
//! assert_eq!(report.status, Status::Converged);
//! assert!((report.cost - 250.1265198).abs() < 1e-6);
//! ```

pub mod barrier;
pub mod benchmarks;
mod dense;
mod knot;
pub mod observer;
mod parallel;
pub mod problem;
mod riccati;
mod run;
pub mod second_order;
pub mod settings;
mod solver;
pub mod status;
mod trial;
mod workspace;

pub use barrier::{RelaxedLogBarrier, StageBarrier};
pub use dense::{KernelPath, KernelPathError, prefetch};
pub use observer::{IterationInfo, IterationTimes, NoObserver, Observer, ObserverAction, Rollout};
pub use problem::{
    CompactJacobian, CompactRows, DynamicsPattern, KnotDerivatives, MirroredRows, Problem,
    SparsityPattern,
};
pub use second_order::{KnotCurvature, SecondOrderReport, second_order_check};
pub use settings::{
    BarrierMode, BarrierSettings, BoundaryStep, ForwardPass, MAX_THREADS, Settings, SettingsError,
};
pub use solver::{Solver, ValueFunction};
pub use status::{SolveReport, SolverError, Status};
