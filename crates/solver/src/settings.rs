//! Solver settings: a plain struct with explicit defaults and a validation.

use std::time::Duration;

/// Barrier weight continuation: solve with a large weight first, then shrink
/// it geometrically each time the stopping test passes, until the final
/// weight is reached (only then can the solve end as converged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierContinuation {
    /// Barrier weight of the first stage (dimensionless, > 0).
    pub initial_weight: f64,
    /// Factor applied to the weight after each converged stage (in (0, 1)).
    pub factor: f64,
    /// Weight of the last stage (> 0, ≤ `initial_weight`); replaces [`Settings::barrier_weight`].
    pub final_weight: f64,
}

/// Every tunable of the solver. Build with `Settings::default()` and override
/// fields; [`Settings::validate`] (called by the solver) rejects bad values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Maximum number of iterations (backward passes) per solve, including the one that confirms convergence.
    pub max_iterations: usize,
    /// Wall-clock budget of one solve, checked before each iteration (`None`: unlimited).
    pub deadline: Option<Duration>,
    /// Threads for the knot-parallel linearisation; 1 runs on the calling thread without a pool.
    pub threads: usize,
    /// Converged when the model's predicted cost decrease of a full step is below this (cost units).
    pub decrease_tolerance: f64,
    /// Also converged when the largest feedforward input step `‖k‖∞` is below this (input units; 0 disables).
    pub feedforward_tolerance: f64,
    /// Convergence also requires every dynamics gap `‖f(x_k, u_k) ⊖ x_{k+1}‖∞` below this (state units).
    pub gap_tolerance: f64,
    /// Regularisation added to the input Hessian `Q_uu` at the first iteration (≥ 0).
    pub regularization_initial: f64,
    /// Smallest non-zero regularisation: a failed factorisation at 0 jumps here, and values decreasing below it become 0 (> 0).
    pub regularization_min: f64,
    /// Regularisation beyond which the solve gives up (status `RegularizationLimit` or `LineSearchFailed`).
    pub regularization_max: f64,
    /// Factor by which the regularisation grows on failure and shrinks on a full step (> 1).
    pub regularization_factor: f64,
    /// Smallest line-search step α tried before the line search counts as failed (in (0, 1]).
    pub min_step: f64,
    /// Factor by which the line search shrinks α after a rejected trial (in (0, 1)).
    pub step_reduction: f64,
    /// Each line search after a solve's first starts at
    /// `min(1, step_growth · α)`, `α` the last accepted step, unless that
    /// step was very successful (`None`: at 1 every time). Where accepted
    /// steps stay short, starting lower skips trial points that would be
    /// rejected, but the iterates then differ and so does the iteration
    /// count: on 54 SBCD walks (8–100 steps) growth 2 cut the trial points
    /// by a third, yet the total time was 17 % longer (one 100-step walk
    /// took 842 iterations instead of 258), and growth 4 failed one walk.
    /// Hence off by default (value > 1).
    pub step_growth: Option<f64>,
    /// Armijo constant: a step must achieve this fraction of the predicted merit decrease (in (0, 1)).
    pub armijo: f64,
    /// Weight `w_b` of the barrier terms `w_b B(g)` (dimensionless, > 0).
    pub barrier_weight: f64,
    /// Threshold `δ` below which the barrier is quadratic (constraint units, > 0).
    pub barrier_threshold: f64,
    /// Slack `g_s` beyond which a constraint row costs nothing (see
    /// [`crate::barrier`]; `None`: SPEC's unbounded `−log g`; else finite
    /// and > `barrier_threshold`, in each row's own units).
    pub barrier_saturation: Option<f64>,
    /// Optional barrier weight continuation (`None`: the weight is `barrier_weight` throughout).
    pub barrier_continuation: Option<BarrierContinuation>,
    /// Initial weight `μ` of the gap term `μ Σ_k ‖gap_k‖₁` in the merit (cost per state unit, ≥ 0); raised automatically when a step needs more.
    pub gap_merit_weight: f64,
    /// How a trial step is applied (see [`ForwardPass`]).
    pub forward_pass: ForwardPass,
    /// Second-order corrections tried per rejected trial of the
    /// multiple-shooting forward pass (0 disables; unused by the nonlinear
    /// rollout, whose gaps close exactly). A correction re-solves the step's
    /// linear-quadratic subproblem for the part of the trial's gaps that the
    /// linearised dynamics did not predict and adds it to the step. Three:
    /// on 54 SBCD walks (8–100 steps) they took 9–12 % less time than two
    /// (the longest solve 449 iterations instead of 981), four took longer.
    pub second_order_corrections: usize,
    /// Corrections are tried only for trial steps `α` at least this long (in
    /// (0, 1]): at shorter steps the curvature error is small and a
    /// correction costs more trials than it saves.
    pub second_order_correction_min_step: f64,
}

/// How the line search applies a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ForwardPass {
    /// Nonlinear rollout with feedback (Mastalli et al.'s FDDP): the inputs
    /// `û_k = u_k + α k_k + K_k (x̂_k ⊖ x_k)` drive the true dynamics and
    /// only the fraction `1 − α` of each gap is kept. Exact on problems
    /// whose dynamics are mildly nonlinear; the default.
    #[default]
    Nonlinear,
    /// Multiple shooting: states and inputs move along the step of the
    /// linearised dynamics, `x̂_k = x_k ⊕ α δx_k`, `û_k = u_k + α δu_k`, and
    /// the gaps `f(x̂_k, û_k) ⊖ x̂_{k+1}` are whatever they become. A trial
    /// then never propagates a model error through unstable dynamics (an
    /// error of first order stays a gap of second order at one knot instead
    /// of growing like `cosh(λ̄τ)` along the horizon), which is what stiff,
    /// unstable problems need; the gaps close over the following iterations.
    MultipleShooting,
}

impl Default for Settings {
    /// The defaults, all explicit:
    ///
    /// | field | default |
    /// |---|---|
    /// | `max_iterations` | 100 |
    /// | `deadline` | `None` |
    /// | `threads` | 1 |
    /// | `decrease_tolerance` | 1e-9 |
    /// | `feedforward_tolerance` | 0 (disabled) |
    /// | `gap_tolerance` | 1e-9 |
    /// | `regularization_initial` | 0 |
    /// | `regularization_min` | 1e-9 |
    /// | `regularization_max` | 1e9 |
    /// | `regularization_factor` | 10 |
    /// | `min_step` | 2⁻¹⁰ ≈ 9.8e-4 |
    /// | `step_reduction` | 0.5 |
    /// | `step_growth` | `None` |
    /// | `armijo` | 1e-4 |
    /// | `barrier_weight` | 1 |
    /// | `barrier_threshold` | 1e-4 |
    /// | `barrier_saturation` | `None` |
    /// | `barrier_continuation` | `None` |
    /// | `gap_merit_weight` | 1 |
    /// | `forward_pass` | [`ForwardPass::Nonlinear`] |
    /// | `second_order_corrections` | 3 |
    /// | `second_order_correction_min_step` | 1/16 |
    fn default() -> Self {
        Self {
            max_iterations: 100,
            deadline: None,
            threads: 1,
            decrease_tolerance: 1e-9,
            feedforward_tolerance: 0.0,
            gap_tolerance: 1e-9,
            regularization_initial: 0.0,
            regularization_min: 1e-9,
            regularization_max: 1e9,
            regularization_factor: 10.0,
            min_step: 1.0 / 1024.0,
            step_reduction: 0.5,
            step_growth: None,
            armijo: 1e-4,
            barrier_weight: 1.0,
            barrier_threshold: 1e-4,
            barrier_saturation: None,
            barrier_continuation: None,
            gap_merit_weight: 1.0,
            forward_pass: ForwardPass::Nonlinear,
            second_order_corrections: 3,
            second_order_correction_min_step: 1.0 / 16.0,
        }
    }
}

/// A setting with a value outside its valid range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("invalid setting `{field}` = {value}: must be {requirement}")]
pub struct SettingsError {
    /// Name of the offending field (e.g. `"armijo"` or `"barrier_continuation.factor"`).
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What the value must satisfy.
    pub requirement: &'static str,
}

impl Settings {
    /// Checks every field; the first bad one is reported.
    pub fn validate(&self) -> Result<(), SettingsError> {
        fn check(
            field: &'static str,
            value: f64,
            ok: bool,
            requirement: &'static str,
        ) -> Result<(), SettingsError> {
            if ok {
                Ok(())
            } else {
                Err(SettingsError {
                    field,
                    value,
                    requirement,
                })
            }
        }
        let pos = |v: f64| v > 0.0 && v.is_finite();
        let nonneg = |v: f64| v >= 0.0 && v.is_finite();
        let unit_open = |v: f64| v > 0.0 && v < 1.0;
        check(
            "max_iterations",
            self.max_iterations as f64,
            self.max_iterations >= 1,
            "at least 1",
        )?;
        check(
            "threads",
            self.threads as f64,
            self.threads >= 1,
            "at least 1",
        )?;
        if let Some(d) = self.deadline {
            check(
                "deadline",
                d.as_secs_f64(),
                !d.is_zero(),
                "a positive duration",
            )?;
        }
        check(
            "decrease_tolerance",
            self.decrease_tolerance,
            nonneg(self.decrease_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "feedforward_tolerance",
            self.feedforward_tolerance,
            nonneg(self.feedforward_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "gap_tolerance",
            self.gap_tolerance,
            nonneg(self.gap_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "regularization_min",
            self.regularization_min,
            pos(self.regularization_min),
            "finite and > 0",
        )?;
        check(
            "regularization_max",
            self.regularization_max,
            self.regularization_max.is_finite()
                && self.regularization_max > self.regularization_min,
            "finite and > regularization_min",
        )?;
        check(
            "regularization_initial",
            self.regularization_initial,
            nonneg(self.regularization_initial)
                && self.regularization_initial <= self.regularization_max,
            "finite, ≥ 0 and ≤ regularization_max",
        )?;
        check(
            "regularization_factor",
            self.regularization_factor,
            self.regularization_factor > 1.0 && self.regularization_factor.is_finite(),
            "finite and > 1",
        )?;
        check(
            "min_step",
            self.min_step,
            self.min_step > 0.0 && self.min_step <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "step_reduction",
            self.step_reduction,
            unit_open(self.step_reduction),
            "in (0, 1)",
        )?;
        if let Some(growth) = self.step_growth {
            check(
                "step_growth",
                growth,
                growth > 1.0 && growth.is_finite(),
                "finite and > 1",
            )?;
        }
        check("armijo", self.armijo, unit_open(self.armijo), "in (0, 1)")?;
        check(
            "second_order_correction_min_step",
            self.second_order_correction_min_step,
            self.second_order_correction_min_step > 0.0
                && self.second_order_correction_min_step <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "barrier_weight",
            self.barrier_weight,
            pos(self.barrier_weight),
            "finite and > 0",
        )?;
        check(
            "barrier_threshold",
            self.barrier_threshold,
            pos(self.barrier_threshold),
            "finite and > 0",
        )?;
        if let Some(saturation) = self.barrier_saturation {
            check(
                "barrier_saturation",
                saturation,
                saturation.is_finite() && saturation > self.barrier_threshold,
                "finite and > barrier_threshold",
            )?;
        }
        check(
            "gap_merit_weight",
            self.gap_merit_weight,
            nonneg(self.gap_merit_weight),
            "finite and ≥ 0",
        )?;
        if let Some(c) = self.barrier_continuation {
            check(
                "barrier_continuation.initial_weight",
                c.initial_weight,
                pos(c.initial_weight),
                "finite and > 0",
            )?;
            check(
                "barrier_continuation.factor",
                c.factor,
                unit_open(c.factor),
                "in (0, 1)",
            )?;
            check(
                "barrier_continuation.final_weight",
                c.final_weight,
                pos(c.final_weight) && c.final_weight <= c.initial_weight,
                "finite, > 0 and ≤ initial_weight",
            )?;
        }
        Ok(())
    }

    /// The barrier weight of the first (or only) stage.
    pub(crate) fn initial_barrier_weight(&self) -> f64 {
        self.barrier_continuation
            .map_or(self.barrier_weight, |c| c.initial_weight)
    }

    /// The barrier weight of the last stage.
    pub(crate) fn final_barrier_weight(&self) -> f64 {
        self.barrier_continuation
            .map_or(self.barrier_weight, |c| c.final_weight)
    }
}
