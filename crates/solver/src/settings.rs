//! Solver settings: a plain struct with explicit defaults and a validation.

use std::time::Duration;

/// How the barrier weight behaves over a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum BarrierMode {
    /// The weight and the threshold are held; the solve minimises the
    /// penalised cost `J + w Σ B(g)`, whose optimum keeps slack on every row.
    Fixed,
    /// The weight is a continuation parameter lowered from
    /// [`BarrierSettings::weight`] to [`BarrierSettings::final_weight`], the
    /// threshold shrinking in proportion, with primal-dual curvature and
    /// multiplier estimates (see [`crate::barrier`]): the solve approaches
    /// the constrained optimum `min J s.t. g ≥ 0`.
    #[default]
    InteriorPoint,
}

/// The barrier that turns the constraint rows into costs.
///
/// In the interior-point mode a stage at weight `w` ends when the step just
/// accepted was full and predicted a decrease below `stage_tolerance · w`
/// with every gap below `max(gap_tolerance, stage_tolerance · w)` (or when
/// a backward pass finds the same); the next weight is
/// `max(final_weight, min(weight_reduction · w, w^weight_exponent))`, the
/// superlinear rule of IPOPT (Wächter & Biegler 2006, eq. 7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierSettings {
    /// Fixed or interior point.
    pub mode: BarrierMode,
    /// Weight `w` of the barrier terms `w B_δ(g)`: held in the fixed mode, the first stage's in the interior-point mode (> 0).
    pub weight: f64,
    /// Threshold `δ` at `weight`, below which the barrier is quadratic (row units, > 0); scaled by `(w / weight)^threshold_exponent` in the interior-point mode.
    pub threshold: f64,
    /// How fast the threshold shrinks with the weight (≥ 1; 1: in proportion). Above 1 the early stages are relaxed more than the last, which keeps today's `δ` at a smaller `threshold`.
    pub threshold_exponent: f64,
    /// Weight of the last interior-point stage (> 0, ≤ `weight`; unused in the fixed mode).
    pub final_weight: f64,
    /// Largest factor between two stages' weights (in (0, 1)).
    pub weight_reduction: f64,
    /// Superlinear exponent of the stage update (in (1, 2)).
    pub weight_exponent: f64,
    /// A stage ends when the predicted decrease is below this times its weight (> 0).
    pub stage_tolerance: f64,
    /// An interior-point solve converges only if every row is at least `−max_violation` (row units, ≥ 0; rows that the fixed initial state alone sets are exempt).
    pub max_violation: f64,
    /// The interior-point stage (0: the first) at which the late rows
    /// ([`crate::Problem::late_constraint_row`]) enter; before it they are
    /// inactive placeholders. They enter at the last stage at the latest
    /// (and at once in the fixed mode). 0: every row from the start.
    pub late_rows_stage: usize,
    /// The late rows' threshold over the other rows' at every stage once
    /// they are in (finite, > 0): entering, they start outside, where a
    /// looser threshold keeps their quadratic branch's curvature `w/δ²` low.
    pub late_rows_threshold_scale: f64,
    /// How much faster the late rows' threshold shrinks than the others'
    /// (≥ 1): it is `late_rows_threshold_scale · (w / weight)^(e − 1)` times
    /// theirs, so that it can start loose and end near theirs.
    pub late_rows_threshold_exponent: f64,
}

impl Default for BarrierSettings {
    /// Interior point from 1e-2 to 1e-8, threshold 1e-4 (in proportion), reduction 0.2,
    /// exponent 1.5, stage tolerance 10, largest violation 1e-6, every row
    /// from the start.
    fn default() -> Self {
        Self {
            mode: BarrierMode::InteriorPoint,
            weight: 1e-2,
            threshold: 1e-4,
            threshold_exponent: 1.0,
            final_weight: 1e-8,
            weight_reduction: 0.2,
            weight_exponent: 1.5,
            stage_tolerance: 10.0,
            max_violation: 1e-6,
            late_rows_stage: 0,
            late_rows_threshold_scale: 1.0,
            late_rows_threshold_exponent: 1.0,
        }
    }
}

impl BarrierSettings {
    /// A fixed barrier of weight `weight` and threshold `threshold`.
    pub fn fixed(weight: f64, threshold: f64) -> Self {
        Self {
            mode: BarrierMode::Fixed,
            weight,
            threshold,
            final_weight: weight,
            ..Self::default()
        }
    }

    /// The barrier of the first stage (the only one in the fixed mode).
    pub fn initial(&self) -> crate::RelaxedLogBarrier {
        crate::RelaxedLogBarrier::new(self.weight, self.threshold)
    }

    /// The barrier of the last stage.
    pub fn last(&self) -> crate::RelaxedLogBarrier {
        match self.mode {
            BarrierMode::Fixed => self.initial(),
            BarrierMode::InteriorPoint => self.at_weight(self.final_weight),
        }
    }

    /// The barrier of weight `w` with its threshold scaled from `threshold` at `weight`.
    fn at_weight(&self, w: f64) -> crate::RelaxedLogBarrier {
        let ratio = w / self.weight;
        // Exactly 1 keeps the proportional rule bit for bit.
        #[allow(clippy::float_cmp)]
        let scale = if self.threshold_exponent == 1.0 {
            ratio
        } else {
            ratio.powf(self.threshold_exponent)
        };
        crate::RelaxedLogBarrier::new(w, self.threshold * scale)
    }

    /// The stage after `current`, or `None` at the last one (and always in the fixed mode).
    pub fn next_stage(
        &self,
        current: &crate::RelaxedLogBarrier,
    ) -> Option<crate::RelaxedLogBarrier> {
        if self.mode == BarrierMode::Fixed || current.weight <= self.final_weight {
            return None;
        }
        let w = current.weight;
        let next = (self.weight_reduction * w)
            .min(w.powf(self.weight_exponent))
            .max(self.final_weight);
        Some(self.at_weight(next))
    }

    /// Stage `index` of the rows' barrier `rows`: the late rows in from
    /// [`BarrierSettings::late_rows_stage`] on, and at the last stage.
    pub fn stage(&self, index: usize, rows: crate::RelaxedLogBarrier) -> crate::StageBarrier {
        let last = self.next_stage(&rows).is_none();
        let late = (index >= self.late_rows_stage || last).then(|| {
            let mut scale = self.late_rows_threshold_scale;
            // Exactly 1 keeps the rows' rule bit for bit.
            #[allow(clippy::float_cmp)]
            if self.late_rows_threshold_exponent != 1.0 {
                scale *= (rows.weight / self.weight).powf(self.late_rows_threshold_exponent - 1.0);
            }
            crate::RelaxedLogBarrier::new(rows.weight, rows.threshold * scale)
        });
        crate::StageBarrier { rows, late }
    }

    /// Whether this is the interior-point mode.
    pub fn is_interior_point(&self) -> bool {
        self.mode == BarrierMode::InteriorPoint
    }
}

/// Most threads a solver may use (its pool starts them all at construction).
pub const MAX_THREADS: usize = 256;

/// Every tunable of the solver. Build with `Settings::default()` and override
/// fields; [`Settings::validate`] (called by the solver) rejects bad values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Maximum number of iterations per solve, including the one that confirms convergence (by a backward pass or the chord test).
    pub max_iterations: usize,
    /// The solve ends after this many accepted steps, with
    /// [`crate::Status::StepLimit`] (`None`: no limit; else ≥ 1). One step
    /// is a real-time iteration: an iteration whose line search fails (and
    /// raises the regularisation) does not count.
    pub max_steps: Option<usize>,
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
    /// step was very successful (`None`: at 1 every time; else > 1). Off by
    /// default: it saves trial points but changes the iterates, and on long
    /// walks it cost more iterations than it saved.
    pub step_growth: Option<f64>,
    /// Armijo constant: a step must achieve this fraction of the predicted merit decrease (in (0, 1)).
    pub armijo: f64,
    /// The barrier on the constraint rows.
    pub barrier: BarrierSettings,
    /// Initial weight `μ` of the gap term `μ Σ_k ‖gap_k‖₁` in the merit (cost per state unit, ≥ 0); raised automatically when a step needs more.
    pub gap_merit_weight: f64,
    /// How a trial step is applied (see [`ForwardPass`]).
    pub forward_pass: ForwardPass,
    /// Second-order corrections tried per rejected trial of the
    /// multiple-shooting forward pass (0 disables; unused by the nonlinear
    /// rollout, whose gaps close exactly). A correction re-solves the step's
    /// linear-quadratic subproblem for the part of the trial's gaps that the
    /// linearised dynamics did not predict and adds it to the step. One by
    /// default: on the 53 walks of `benches/walk_variants.py --long` more
    /// took the same iterations and more trial points.
    pub second_order_corrections: usize,
    /// Corrections are tried only for trial steps `α` at least this long (in
    /// (0, 1]): at shorter steps the curvature error is small and a
    /// correction costs more trials than it saves.
    pub second_order_correction_min_step: f64,
    /// After a full, very successful step at the last barrier stage (from
    /// a backward pass without regularisation, whose factors would
    /// otherwise understate the decrease), test
    /// convergence first with the last backward pass's factorisation: the
    /// decrease a Newton step would predict at the new point, with the new
    /// gradients and transitions but the previous `Q_uu` factor and
    /// feedback (the chord estimate, a few matrix-vector products per
    /// knot). Converged by it, the solve skips the backward pass that would
    /// only confirm convergence; its gains and `V_xx` are then those of the
    /// point one step before. Off by default; warm replans turn it on.
    pub chord_stopping_test: bool,
    /// Interior-point mode: after a step `α < 1`, move each row's
    /// multiplier by the whole Newton step of its complementarity (a dual
    /// step of 1, apart from the primal step, as IPOPT does) instead of by
    /// `α` of it ([`crate::barrier`]). A row that cut the step short then
    /// has the multiplier that stops the next step at it. Off by default:
    /// from cold starts far from feasible it changed the paths for the
    /// worse; warm replans, whose multipliers are nearly right, turn it on.
    pub full_dual_step: bool,
    /// After the line search's first trial is rejected (and its
    /// second-order correction), try next the longest step that keeps
    /// every row at least `1 − fraction` of its value along the trial's
    /// row changes, if it lies between the halved step and the rejected
    /// one (`None`: plain halving). See [`BoundaryStep`].
    pub boundary_step: Option<BoundaryStep>,
}

/// The fraction-to-the-boundary trial of the line search
/// ([`Settings::boundary_step`]): the rows that hold, `g₀ > 0`, read as
/// linear along the step (their change at the first trial `α₁`, `g₁ − g₀`,
/// scaled by `α/α₁`), limit it to the largest `α` with
/// `g₀ + α (g₁ − g₀)/α₁ ≥ (1 − fraction) g₀`. At the last barrier stages
/// the threshold is tiny and the barrier's quadratic model of a row far
/// from it does not see the boundary the step overshoots; halving then
/// takes it only half way there, step after step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryStep {
    /// `τ` in (0, 1): a row keeps at least `1 − τ` of its value.
    pub fraction: f64,
    /// The trial applies at barrier weights up to this one (> 0; the
    /// rows' weight of the stage in force).
    pub largest_weight: f64,
}

/// How the line search applies a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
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
    /// | `max_steps` | `None` |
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
    /// | `barrier` | [`BarrierSettings::default`] (interior point) |
    /// | `gap_merit_weight` | 1 |
    /// | `forward_pass` | [`ForwardPass::Nonlinear`] |
    /// | `second_order_corrections` | 1 |
    /// | `second_order_correction_min_step` | 1/16 |
    /// | `chord_stopping_test` | false |
    /// | `full_dual_step` | false |
    /// | `boundary_step` | `None` |
    fn default() -> Self {
        Self {
            max_iterations: 100,
            max_steps: None,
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
            barrier: BarrierSettings::default(),
            gap_merit_weight: 1.0,
            forward_pass: ForwardPass::Nonlinear,
            second_order_corrections: 1,
            second_order_correction_min_step: 1.0 / 16.0,
            chord_stopping_test: false,
            full_dual_step: false,
            boundary_step: None,
        }
    }
}

/// A setting with a value outside its valid range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("invalid setting `{field}` = {value}: must be {requirement}")]
pub struct SettingsError {
    /// Name of the offending field (e.g. `"armijo"` or `"barrier.final_weight"`).
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What the value must satisfy.
    pub requirement: &'static str,
}

/// `Ok` when `ok`, else the [`SettingsError`] naming `field`, `value` and `requirement`.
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

/// Finite and > 0.
fn positive(v: f64) -> bool {
    v > 0.0 && v.is_finite()
}

/// Finite and ≥ 0.
fn non_negative(v: f64) -> bool {
    v >= 0.0 && v.is_finite()
}

/// In the open interval (0, 1).
fn in_unit_interval(v: f64) -> bool {
    v > 0.0 && v < 1.0
}

impl Settings {
    /// Checks every field; the first bad one is reported.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check(
            "max_iterations",
            self.max_iterations as f64,
            self.max_iterations >= 1,
            "at least 1",
        )?;
        if let Some(m) = self.max_steps {
            check("max_steps", m as f64, m >= 1, "at least 1")?;
        }
        check(
            "threads",
            self.threads as f64,
            (1..=MAX_THREADS).contains(&self.threads),
            "in 1 ..= 256",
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
            non_negative(self.decrease_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "feedforward_tolerance",
            self.feedforward_tolerance,
            non_negative(self.feedforward_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "gap_tolerance",
            self.gap_tolerance,
            non_negative(self.gap_tolerance),
            "finite and ≥ 0",
        )?;
        check(
            "regularization_min",
            self.regularization_min,
            positive(self.regularization_min),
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
            non_negative(self.regularization_initial)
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
            in_unit_interval(self.step_reduction),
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
        check(
            "armijo",
            self.armijo,
            in_unit_interval(self.armijo),
            "in (0, 1)",
        )?;
        check(
            "second_order_correction_min_step",
            self.second_order_correction_min_step,
            self.second_order_correction_min_step > 0.0
                && self.second_order_correction_min_step <= 1.0,
            "in (0, 1]",
        )?;
        if let Some(b) = self.boundary_step {
            check(
                "boundary_step.fraction",
                b.fraction,
                in_unit_interval(b.fraction),
                "in (0, 1)",
            )?;
            check(
                "boundary_step.largest_weight",
                b.largest_weight,
                positive(b.largest_weight),
                "finite and > 0",
            )?;
        }
        self.barrier.validate()?;
        check(
            "gap_merit_weight",
            self.gap_merit_weight,
            non_negative(self.gap_merit_weight),
            "finite and ≥ 0",
        )?;
        Ok(())
    }
}

impl BarrierSettings {
    /// Checks every field; the first bad one is reported (as `barrier.FIELD`).
    pub fn validate(&self) -> Result<(), SettingsError> {
        check(
            "barrier.weight",
            self.weight,
            positive(self.weight),
            "finite and > 0",
        )?;
        check(
            "barrier.threshold",
            self.threshold,
            positive(self.threshold),
            "finite and > 0",
        )?;
        check(
            "barrier.late_rows_threshold_scale",
            self.late_rows_threshold_scale,
            positive(self.late_rows_threshold_scale),
            "finite and > 0",
        )?;
        check(
            "barrier.late_rows_threshold_exponent",
            self.late_rows_threshold_exponent,
            self.late_rows_threshold_exponent.is_finite()
                && self.late_rows_threshold_exponent >= 1.0,
            "finite and ≥ 1",
        )?;
        if self.mode == BarrierMode::Fixed {
            return Ok(());
        }
        check(
            "barrier.final_weight",
            self.final_weight,
            positive(self.final_weight) && self.final_weight <= self.weight,
            "finite, > 0 and ≤ barrier.weight",
        )?;
        check(
            "barrier.weight_reduction",
            self.weight_reduction,
            in_unit_interval(self.weight_reduction),
            "in (0, 1)",
        )?;
        check(
            "barrier.threshold_exponent",
            self.threshold_exponent,
            self.threshold_exponent.is_finite() && self.threshold_exponent >= 1.0,
            "finite and ≥ 1",
        )?;
        check(
            "barrier.weight_exponent",
            self.weight_exponent,
            self.weight_exponent > 1.0 && self.weight_exponent < 2.0,
            "in (1, 2)",
        )?;
        check(
            "barrier.stage_tolerance",
            self.stage_tolerance,
            positive(self.stage_tolerance),
            "finite and > 0",
        )?;
        check(
            "barrier.max_violation",
            self.max_violation,
            non_negative(self.max_violation),
            "finite and ≥ 0",
        )
    }
}
