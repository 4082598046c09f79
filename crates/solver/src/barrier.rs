//! The relaxed log barrier that turns a constraint `g ≥ 0` into a cost, and
//! the primal-dual curvature and multiplier update of the interior-point mode.
//!
//! With weight `w > 0` and threshold `δ > 0`, a row costs `w B_δ(g)`:
//!
//! ```text
//! B_δ(g) = −log g                              g ≥ δ
//! B_δ(g) = ½ ((g − 2δ)/δ)² − ½ − log δ         g < δ
//! ```
//!
//! The quadratic branch matches value, slope and curvature of `−log` at
//! `g = δ`, so `B_δ` is C² with `B_δ″ > 0` everywhere: a violated row
//! (`g ≤ 0`) still has a finite cost and a restoring gradient, which lets the
//! solver start from infeasible guesses. The solver adds the gradient
//! `w B′ ∇g` to the cost's, and a curvature `σ ∇g ∇gᵀ`; the term `B′ ∇²g`
//! is the problem's to add ([`crate::Problem::add_constraint_curvature`]).
//!
//! In the fixed mode `σ = w B″(g)`, the Gauss-Newton curvature of the
//! barrier. In the interior-point mode each row keeps a multiplier
//! estimate `z ≥ 0` and `σ = max(z / s(g), w B″(g))`, `s = max(g, δ) −
//! min(g, 0)` (`δ − g` on a violated row, where `z/δ` gave it up to
//! `(2δ − g)/δ` times the barrier's curvature): the primal-dual
//! curvature of IPOPT (Wächter & Biegler 2006, eq. 13), which after the
//! weight is lowered keeps the curvature the active rows had rather than
//! the new weight's much smaller `w/g²`, so the first steps under a new
//! weight are not overrated. After a step `α` that moved the row from `g₀`
//! to `g₁`, its multiplier follows the linearised complementarity
//! `z g = w (−g B′(g))` of the step's own weight, along a dual step `α_z`:
//!
//! ```text
//! z₁ = z₀ + α_z (w₀ (−B′(g₀)) − z₀ − σ₀ (g₁ − g₀) / α)
//! ```
//!
//! With `α_z = α` the multiplier moves as far as the primal step did. With
//! `α_z = 1` it takes the whole Newton step of the complementarity,
//! `(g₁ − g₀) / α` standing for the full step's row change, as IPOPT takes
//! its dual step apart from the primal one (eq. 15): when a row cut the
//! step short (it should become active and its multiplier was too small
//! to stop the step), the multiplier rises at once and the next step
//! respects the row ([`crate::Settings::full_dual_step`]).
//!
//! kept above `(1 − τ) z₀` (fraction to the boundary, τ = 0.99) and within a
//! factor `κ_σ = 1e10` of the primal estimate `w (−B′(g₁))`, as IPOPT keeps
//! its bound multipliers (eq. 16).

use wide::f64x8;

/// Fraction to the boundary of the multiplier update: a multiplier keeps at
/// least `1 − τ` of its value over one step.
const FRACTION_TO_BOUNDARY: f64 = 0.99;
/// Multipliers stay within this factor of the primal estimate `w (−B′(g))`.
const MULTIPLIER_SPREAD: f64 = 1e10;

/// The lengths of an accepted step: the primal `α` the line search took and
/// the dual `α_z` the multipliers follow (`α`, or 1 for the full dual step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLengths {
    /// `α` in [0, 1] (0: no step, a barrier stage change).
    pub primal: f64,
    /// `α_z` in [0, 1].
    pub dual: f64,
}

impl StepLengths {
    /// No step: a stage change, which keeps the multipliers.
    pub const NONE: Self = Self {
        primal: 0.0,
        dual: 0.0,
    };
}

/// The relaxed log barrier `w B_δ` of one weight `w` and threshold `δ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxedLogBarrier {
    /// Weight `w` of every row's term (> 0).
    pub weight: f64,
    /// Below this row value the barrier is quadratic (δ > 0, in row units).
    pub threshold: f64,
}

impl RelaxedLogBarrier {
    /// The barrier `weight · B_threshold` (both must be positive and finite;
    /// [`crate::Settings::validate`] checks the solver's).
    pub fn new(weight: f64, threshold: f64) -> Self {
        Self { weight, threshold }
    }

    /// `B_δ(g)`, without the weight. At `g = 1`, `−ln 1` is `−0` without the
    /// logarithm: a problem's inactive rows hold the placeholder 1.
    #[inline]
    pub fn unweighted(&self, g: f64) -> f64 {
        let d = self.threshold;
        if g >= d {
            // Bitwise: only the exact placeholder skips the logarithm.
            #[allow(clippy::float_cmp)]
            let placeholder = g == 1.0;
            if placeholder { -0.0 } else { -g.ln() }
        } else {
            let s = (g - 2.0 * d) / d;
            0.5 * s * s - 0.5 - d.ln()
        }
    }

    /// `w B_δ(g)`.
    #[inline]
    pub fn value(&self, g: f64) -> f64 {
        self.weight * self.unweighted(g)
    }

    /// `w B_δ′(g)` (negative: the barrier falls as the slack grows).
    #[inline]
    pub fn first_derivative(&self, g: f64) -> f64 {
        let d = self.threshold;
        let unweighted = if g >= d {
            -1.0 / g
        } else {
            (g - 2.0 * d) / (d * d)
        };
        self.weight * unweighted
    }

    /// `w B_δ″(g)` (positive).
    #[inline]
    pub fn second_derivative(&self, g: f64) -> f64 {
        let d = g.max(self.threshold);
        self.weight * (1.0 / (d * d))
    }

    /// The multiplier the barrier's own gradient implies, `w (−B_δ′(g))`.
    #[inline]
    pub fn primal_multiplier(&self, g: f64) -> f64 {
        -self.first_derivative(g)
    }

    /// The primal-dual curvature `max(z / s(g), w B_δ″(g))` of a row
    /// with multiplier `z` (see the module docs).
    #[inline]
    pub fn primal_dual_curvature(&self, g: f64, z: f64) -> f64 {
        (z / self.complementarity_slack(g)).max(self.second_derivative(g))
    }

    /// The slack the multiplier is divided by: `max(g, δ)` where the row
    /// holds, `δ − g` where it is violated (continuous at 0). At the primal
    /// multiplier `z = w (2δ − g)/δ²` of a violated row, `z/(δ − g)` tends to
    /// the barrier's own curvature `w/δ²` as `g` falls, where `z/δ` was up
    /// to `(2δ − g)/δ` times it: a solve whose rows start far outside (the
    /// rows inside the intervals) crept at a fraction of the Newton step.
    #[inline]
    fn complementarity_slack(&self, g: f64) -> f64 {
        g.max(self.threshold) - g.min(0.0)
    }

    /// The multiplier after a step of this (the step's) barrier moved the
    /// row from `g0` to `g1`; `after` is the barrier in force at `g1` (see
    /// the module docs). A step of length zero (a stage change) leaves an
    /// unmoved row's multiplier as it was.
    #[inline]
    pub fn updated_multiplier(
        &self,
        g0: f64,
        z0: f64,
        step: StepLengths,
        g1: f64,
        after: &RelaxedLogBarrier,
    ) -> f64 {
        let sigma = self.primal_dual_curvature(g0, z0);
        // The row change scaled to the dual step (by exactly 1 when the two
        // steps are equal, and for a step of length zero).
        let row_change = if step.primal > 0.0 {
            (g1 - g0) * (step.dual / step.primal)
        } else {
            g1 - g0
        };
        let newton = z0 + step.dual * (self.primal_multiplier(g0) - z0) - sigma * row_change;
        let primal = after.primal_multiplier(g1);
        newton
            .max((1.0 - FRACTION_TO_BOUNDARY) * z0)
            .clamp(primal / MULTIPLIER_SPREAD, primal * MULTIPLIER_SPREAD)
    }
}

/// Eight rows of one barrier at once ([`RelaxedLogBarrier::lanes`]): the
/// slope, the curvature and the multiplier update of [`RelaxedLogBarrier`]
/// lane by lane, in the same operations in the same order, so each lane
/// has the bits of the scalar method for every finite row (the solver's
/// linearisation of a knot with many rows; a non-finite row fails the
/// linearisation either way).
#[derive(Debug, Clone, Copy)]
pub(crate) struct BarrierLanes {
    weight: f64x8,
    threshold: f64x8,
    twice_threshold: f64x8,
    threshold_sq: f64x8,
}

impl RelaxedLogBarrier {
    /// This barrier for eight rows at once.
    pub(crate) fn lanes(&self) -> BarrierLanes {
        let d = self.threshold;
        BarrierLanes {
            weight: f64x8::splat(self.weight),
            threshold: f64x8::splat(d),
            twice_threshold: f64x8::splat(2.0 * d),
            threshold_sq: f64x8::splat(d * d),
        }
    }
}

impl BarrierLanes {
    /// [`RelaxedLogBarrier::first_derivative`].
    #[inline]
    pub(crate) fn first_derivative(&self, g: f64x8) -> f64x8 {
        let above = f64x8::splat(-1.0) / g;
        let below = (g - self.twice_threshold) / self.threshold_sq;
        self.weight * g.simd_ge(self.threshold).select(above, below)
    }

    /// [`RelaxedLogBarrier::second_derivative`].
    #[inline]
    pub(crate) fn second_derivative(&self, g: f64x8) -> f64x8 {
        let d = g.max(self.threshold);
        self.weight * (f64x8::ONE / (d * d))
    }

    /// [`RelaxedLogBarrier::primal_multiplier`].
    #[inline]
    pub(crate) fn primal_multiplier(&self, g: f64x8) -> f64x8 {
        -self.first_derivative(g)
    }

    /// [`RelaxedLogBarrier::primal_dual_curvature`].
    #[inline]
    pub(crate) fn primal_dual_curvature(&self, g: f64x8, z: f64x8) -> f64x8 {
        let slack = g.max(self.threshold) - g.min(f64x8::ZERO);
        (z / slack).max(self.second_derivative(g))
    }

    /// [`RelaxedLogBarrier::updated_multiplier`], `after_multiplier` the
    /// primal multiplier at `g1` of the barrier in force there.
    #[inline]
    pub(crate) fn updated_multiplier(
        &self,
        (g0, z0): (f64x8, f64x8),
        step: StepLengths,
        g1: f64x8,
        after_multiplier: f64x8,
    ) -> f64x8 {
        let sigma = self.primal_dual_curvature(g0, z0);
        let row_change = if step.primal > 0.0 {
            (g1 - g0) * f64x8::splat(step.dual / step.primal)
        } else {
            g1 - g0
        };
        let newton =
            z0 + f64x8::splat(step.dual) * (self.primal_multiplier(g0) - z0) - sigma * row_change;
        let primal = after_multiplier;
        // `clamp` as `max` then `min`: the same for every non-NaN value.
        newton
            .max(f64x8::splat(1.0 - FRACTION_TO_BOUNDARY) * z0)
            .max(primal / f64x8::splat(MULTIPLIER_SPREAD))
            .min(primal * f64x8::splat(MULTIPLIER_SPREAD))
    }
}

/// The barrier terms of a knot's rows ([`StageBarrier::rows_value`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RowsValue {
    /// `Σ w B_δ(g)` over the rows in.
    pub cost: f64,
    /// The smallest row in (`+∞` without one).
    pub smallest: f64,
    /// Whether every row, in or not, is finite.
    pub finite: bool,
}

impl RowsValue {
    /// No rows.
    pub const NONE: Self = Self {
        cost: 0.0,
        smallest: f64::INFINITY,
        finite: true,
    };

    /// These rows and `other`'s together.
    fn and(self, other: Self) -> Self {
        Self {
            cost: self.cost + other.cost,
            smallest: self.smallest.min(other.smallest),
            finite: self.finite && other.finite,
        }
    }
}

/// `Σ ln x` over positive finite lanes, as the logarithm of a product:
/// each `x = m 2^e` with `m ∈ [1, 2)` (a subnormal scaled up first), the
/// exponents summed exactly and the mantissas multiplied lane by lane, so
/// the sum takes one libm `log` in all, with no overflow or underflow
/// ([`Self::RENORMALIZE`]). A lane that holds 1 adds nothing.
#[derive(Debug, Clone, Copy)]
struct LogSum {
    mantissas: f64x8,
    exponents: f64x8,
    since_renormalized: usize,
}

impl LogSum {
    /// Products in a lane since its exponent was last taken out: each
    /// factor is below 2, so the mantissa stays below `2^512`.
    const RENORMALIZE: usize = 512;
    /// `2^52`: a biased exponent `b < 2^52` or-ed into its bits is `2^52 + b`.
    const TWO_52: f64 = (1u64 << 52) as f64;
    /// Subnormals are scaled by `2^64` before they are split.
    const SUBNORMAL_SCALE: f64 = 18_446_744_073_709_551_616.0;

    const EMPTY: Self = Self {
        mantissas: f64x8::ONE,
        exponents: f64x8::ZERO,
        since_renormalized: 0,
    };

    /// `x = m 2^e` lane by lane, `m ∈ [1, 2)` and `e` exact, for positive
    /// finite `x` (subnormals included).
    #[inline]
    fn split(x: f64x8) -> (f64x8, f64x8) {
        let subnormal = x.simd_lt(f64x8::splat(f64::MIN_POSITIVE));
        let scaled = subnormal.select(x * f64x8::splat(Self::SUBNORMAL_SCALE), x);
        let bits = scaled.to_bits();
        let biased = bits.unbounded_shr_scalar(52);
        let exponent = f64x8::from_bits(biased | f64x8::splat(Self::TWO_52).to_bits())
            - f64x8::splat(Self::TWO_52 + 1023.0);
        let exponent = exponent - subnormal.select(f64x8::splat(64.0), f64x8::ZERO);
        let mantissa_bits = (bits & wide::u64x8::splat((1 << 52) - 1)) | f64x8::ONE.to_bits();
        (f64x8::from_bits(mantissa_bits), exponent)
    }

    /// Adds `Σ ln x` of eight positive finite lanes.
    #[inline]
    fn add(&mut self, x: f64x8) {
        let (mantissa, exponent) = Self::split(x);
        self.mantissas *= mantissa;
        self.exponents += exponent;
        self.since_renormalized += 1;
        if self.since_renormalized == Self::RENORMALIZE {
            self.renormalize();
        }
    }

    /// Takes the lanes' exponents out of their mantissas.
    fn renormalize(&mut self) {
        let (mantissa, exponent) = Self::split(self.mantissas);
        self.mantissas = mantissa;
        self.exponents += exponent;
        self.since_renormalized = 0;
    }

    /// `Σ ln x` of every lane added.
    fn total(mut self) -> f64 {
        self.renormalize();
        // Eight mantissas below 2: their product is below 2^8.
        let product = self.mantissas.reduce_mul();
        self.exponents.reduce_add() * std::f64::consts::LN_2 + product.ln()
    }
}

/// The terms of the rows of one barrier eight at a time: the logarithms'
/// sum and the quadratic branch's terms `½ s² − ½ − ln δ`.
#[derive(Debug, Clone, Copy)]
struct BarrierSum {
    threshold: f64x8,
    twice_threshold: f64x8,
    log_threshold: f64x8,
    logs: LogSum,
    quadratic: f64x8,
}

impl BarrierSum {
    fn new(b: &RelaxedLogBarrier) -> Self {
        let d = b.threshold;
        Self {
            threshold: f64x8::splat(d),
            twice_threshold: f64x8::splat(2.0 * d),
            log_threshold: f64x8::splat(d.ln()),
            logs: LogSum::EMPTY,
            quadratic: f64x8::ZERO,
        }
    }

    /// Adds eight finite rows (a non-finite row leaves the sum meaningless).
    #[inline]
    fn add(&mut self, g: f64x8) {
        let logarithmic = g.simd_ge(self.threshold);
        self.logs.add(logarithmic.select(g, f64x8::ONE));
        let s = (g - self.twice_threshold) / self.threshold;
        let quadratic = f64x8::splat(0.5) * s * s - f64x8::splat(0.5) - self.log_threshold;
        self.quadratic += logarithmic.select(f64x8::ZERO, quadratic);
    }

    /// `Σ B_δ(g)` over the rows added.
    fn total(self) -> f64 {
        self.quadratic.reduce_add() - self.logs.total()
    }
}

/// The barriers of one stage: the rows' and the late rows' (those
/// [`crate::Problem::late_constraint_row`] names). Before their stage
/// ([`crate::BarrierSettings::late_rows_stage`]) the late rows are inactive
/// placeholders: no cost, no slope, no curvature, left out of the smallest
/// row; from it on they have the stage's weight and their own threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageBarrier {
    /// The barrier of every row that is not late.
    pub rows: RelaxedLogBarrier,
    /// The late rows' barrier, `None` before they enter.
    pub late: Option<RelaxedLogBarrier>,
}

impl StageBarrier {
    /// The barrier of a row (`late`: a late row), `None` for a late row not yet in.
    #[inline]
    pub fn of_row(&self, late: bool) -> Option<&RelaxedLogBarrier> {
        if late {
            self.late.as_ref()
        } else {
            Some(&self.rows)
        }
    }

    /// The barrier terms of a knot's rows `g` (`late[i]`: row `i` is late),
    /// one row at a time in row order: the sums the frozen figures of the
    /// knots with few rows were measured with.
    pub(crate) fn rows_value(&self, g: &[f64], late: &[bool]) -> RowsValue {
        let mut value = RowsValue::NONE;
        for (&g, &late) in g.iter().zip(late) {
            // `min` ignores NaN: catch it here.
            value.finite &= g.is_finite();
            if let Some(b) = self.of_row(late) {
                value.cost += b.value(g);
                value.smallest = value.smallest.min(g);
            }
        }
        value
    }

    /// [`Self::rows_value`] eight rows at a time where they are all late or
    /// all not (the others one at a time): no branch and no libm `log` per
    /// row ([`LogSum`]). The sum is taken in another order and through the
    /// logarithm of a product, so its last bits differ from
    /// [`Self::rows_value`]'s (its relative error is of the same order,
    /// about the number of rows times the unit roundoff).
    pub(crate) fn rows_value_lanes(&self, g: &[f64], late: &[bool]) -> RowsValue {
        const LANES: usize = 8;
        let mut rows = BarrierSum::new(&self.rows);
        let mut late_sum = self.late.as_ref().map(BarrierSum::new);
        let mut smallest = f64x8::splat(f64::INFINITY);
        let mut finite = f64x8::splat(0.0);
        let mut rest = RowsValue::NONE;
        let chunks = g.chunks_exact(LANES).zip(late.chunks_exact(LANES));
        for (g_chunk, late_chunk) in chunks {
            let kind = late_chunk[0];
            if late_chunk.iter().any(|&l| l != kind) {
                rest = rest.and(self.rows_value(g_chunk, late_chunk));
                continue;
            }
            let lane = f64x8::new(g_chunk.try_into().expect("eight rows"));
            // `0 g` is ±0 for finite rows, NaN otherwise.
            finite += lane * f64x8::ZERO;
            let sum = if kind {
                late_sum.as_mut()
            } else {
                Some(&mut rows)
            };
            if let Some(sum) = sum {
                sum.add(lane);
                smallest = smallest.min(lane);
            }
        }
        let tail = g.len() / LANES * LANES;
        let tail = self.rows_value(&g[tail..], &late[tail..]);
        let weighted = |sum: BarrierSum, b: &RelaxedLogBarrier| b.weight * sum.total();
        let late_cost = late_sum
            .zip(self.late.as_ref())
            .map_or(0.0, |(sum, b)| weighted(sum, b));
        RowsValue {
            cost: weighted(rows, &self.rows) + late_cost + rest.cost + tail.cost,
            smallest: (smallest.to_array().into_iter())
                .fold(rest.smallest.min(tail.smallest), f64::min),
            finite: finite.reduce_add() == 0.0 && rest.finite && tail.finite,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The placeholder `g = 1` skips the logarithm with the logarithm's
    /// bits; a threshold above 1 keeps the quadratic branch there.
    #[test]
    fn the_placeholder_value_is_the_logarithms_bits() {
        let one = std::hint::black_box(1.0_f64);
        let b = RelaxedLogBarrier::new(0.3, 1e-3);
        assert_eq!(b.unweighted(1.0).to_bits(), (-one.ln()).to_bits());
        assert_eq!(b.value(1.0).to_bits(), (0.3 * -one.ln()).to_bits());
        let wide = RelaxedLogBarrier::new(1.0, 2.0);
        let quadratic = 0.5 * 1.5 * 1.5 - 0.5 - 2.0_f64.ln();
        assert_eq!(wide.unweighted(1.0).to_bits(), quadratic.to_bits());
    }

    #[test]
    fn branches_meet_with_equal_value_slope_and_curvature() {
        let d = 1e-4;
        let b = RelaxedLogBarrier::new(1.0, d);
        let below = d * (1.0 - 1e-12);
        assert!((b.value(d) - b.value(below)).abs() < 1e-9);
        assert!((b.first_derivative(d) - b.first_derivative(below)).abs() / 1e4 < 1e-9);
        assert!((b.second_derivative(d) - b.second_derivative(below)).abs() / 1e8 < 1e-9);
    }

    #[test]
    fn derivatives_match_finite_differences_on_both_branches() {
        let b = RelaxedLogBarrier::new(0.3, 0.1);
        for &g in &[-0.5, 0.0, 0.05, 0.3, 2.0] {
            let h = 1e-6;
            let fd1 = (b.value(g + h) - b.value(g - h)) / (2.0 * h);
            let fd2 = (b.first_derivative(g + h) - b.first_derivative(g - h)) / (2.0 * h);
            assert!(
                (fd1 - b.first_derivative(g)).abs() < 1e-5 * (1.0 + fd1.abs()),
                "g={g}"
            );
            assert!(
                (fd2 - b.second_derivative(g)).abs() < 1e-4 * (1.0 + fd2.abs()),
                "g={g}"
            );
        }
    }

    /// Eight rows at once give each row the bits of the scalar methods:
    /// slope, curvature, primal-dual curvature and the multiplier update,
    /// on both branches, at the threshold, for violated rows, zero
    /// multipliers and steps of length zero.
    #[test]
    fn the_lanes_give_the_scalar_bits() {
        let b = RelaxedLogBarrier::new(3e-3, 2e-4);
        let after = RelaxedLogBarrier::new(1e-3, 5e-5);
        let rows = [-0.7, -1e-9, 0.0, 1e-4, 2e-4, 3e-4, 0.25, 40.0];
        let previous = [0.1, 2e-4, -3e-3, 5e-5, 1.0, 1e-6, 0.3, 0.0];
        let multipliers = [0.0, 1e-3, 2.5, 7e-9, 0.04, 1e3, 3e-5, 0.2];
        let (g, g0, z0) = (
            f64x8::new(rows),
            f64x8::new(previous),
            f64x8::new(multipliers),
        );
        let (lanes, after_lanes) = (b.lanes(), after.lanes());
        let same = |lane: f64x8, scalar: &dyn Fn(usize) -> f64, what: &str| {
            for (i, v) in lane.to_array().into_iter().enumerate() {
                assert_eq!(v.to_bits(), scalar(i).to_bits(), "{what}, row {i}");
            }
        };
        same(
            lanes.first_derivative(g),
            &|i| b.first_derivative(rows[i]),
            "slope",
        );
        same(
            lanes.second_derivative(g),
            &|i| b.second_derivative(rows[i]),
            "curvature",
        );
        same(
            lanes.primal_dual_curvature(g, z0),
            &|i| b.primal_dual_curvature(rows[i], multipliers[i]),
            "primal-dual curvature",
        );
        let steps = [
            StepLengths {
                primal: 1.0,
                dual: 1.0,
            },
            StepLengths {
                primal: 0.125,
                dual: 0.125,
            },
            StepLengths {
                primal: 1.0 / 32.0,
                dual: 1.0,
            },
            StepLengths::NONE,
        ];
        for step in steps {
            let lane =
                lanes.updated_multiplier((g0, z0), step, g, after_lanes.primal_multiplier(g));
            let scalar =
                |i: usize| b.updated_multiplier(previous[i], multipliers[i], step, rows[i], &after);
            same(lane, &scalar, "multiplier");
        }
    }

    /// Eight-lane chunks of `values` into a [`LogSum`], padded with ones.
    fn log_sum(values: &[f64]) -> f64 {
        let mut sum = LogSum::EMPTY;
        for chunk in values.chunks(8) {
            let mut lane = [1.0; 8];
            lane[..chunk.len()].copy_from_slice(chunk);
            sum.add(f64x8::new(lane));
        }
        sum.total()
    }

    /// The logarithm of the product is the sum of the logarithms to the
    /// sum's own rounding, over the whole positive range (subnormals, the
    /// largest finite value, 1, mantissas next to 2), past renormalisations,
    /// and exactly `e ln 2` for powers of two.
    #[test]
    fn the_log_sum_is_the_sum_of_logarithms() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(29);
        let mut values: Vec<f64> = (0..4000)
            .map(|_| f64::from_bits(rng.random_range(1..0x7FF0_0000_0000_0000_u64)))
            .collect();
        values.extend([
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 3.0,
            f64::from_bits(1),
            f64::MAX,
            1.0,
            1.0 - f64::EPSILON / 2.0,
            2.0 - f64::EPSILON,
        ]);
        let near_two = vec![2.0 - f64::EPSILON; 8 * (2 * LogSum::RENORMALIZE + 3)];
        for v in [values, near_two] {
            let reference: f64 = v.iter().map(|x| x.ln()).sum();
            let size: f64 = v.iter().map(|x| x.ln().abs()).sum();
            let error = (log_sum(&v) - reference).abs();
            assert!(
                error <= 2.0 * v.len() as f64 * f64::EPSILON * size,
                "error {error:e} of {reference}"
            );
        }
        let exponents = [-1074, -1073, -1022, -1, 0, 1, 52, 1023];
        // 2^e from its bits (`powi` is not exact on every build at the subnormals).
        let power = |e: i32| {
            if e >= -1022 {
                f64::from_bits(((e + 1023) as u64) << 52)
            } else {
                f64::from_bits(1 << (e + 1074))
            }
        };
        let powers: Vec<f64> = exponents.iter().map(|&e| power(e)).collect();
        assert_eq!(powers[0].to_bits(), 1);
        assert_eq!(powers[7].to_bits(), f64::MAX.to_bits() - ((1 << 52) - 1));
        let exact = exponents.iter().sum::<i32>() as f64 * std::f64::consts::LN_2;
        assert_eq!(log_sum(&powers).to_bits(), exact.to_bits());
    }

    /// Eight rows at a time give the row-by-row barrier value to its
    /// rounding, and the same smallest row and finiteness: on both branches,
    /// at the threshold, placeholders, huge rows, late rows in and not yet
    /// in, a chunk that mixes the two and a tail of fewer than eight rows.
    #[test]
    fn the_lanes_value_is_the_rows_value() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(32);
        let rows = RelaxedLogBarrier::new(3e-3, 2e-4);
        let late = RelaxedLogBarrier::new(1e-5, 1e-3);
        let mut g: Vec<f64> = (0..293)
            .map(|i| match i % 7 {
                0 => 1.0,
                1 => rng.random_range(-0.5..2e-4),
                2 => 2e-4,
                3 => 10.0_f64.powf(rng.random_range(-3.0..6.0)),
                _ => rng.random_range(1e-4..3.0),
            })
            .collect();
        g[40] = 1e300;
        g[41] = 1e-3;
        let is_late: Vec<bool> = (0..g.len()).map(|i| i >= 37).collect();
        for stage in [
            StageBarrier { rows, late: None },
            StageBarrier {
                rows,
                late: Some(late),
            },
        ] {
            let (lanes, reference) = (
                stage.rows_value_lanes(&g, &is_late),
                stage.rows_value(&g, &is_late),
            );
            let size: f64 = (g.iter().zip(&is_late))
                .filter_map(|(&g, &l)| Some(stage.of_row(l)?.value(g).abs()))
                .sum();
            let error = (lanes.cost - reference.cost).abs();
            assert!(
                error <= 4.0 * g.len() as f64 * f64::EPSILON * size,
                "{error:e}"
            );
            assert_eq!(lanes.smallest.to_bits(), reference.smallest.to_bits());
            assert!(lanes.finite && reference.finite);
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for row in [3, 100, 291] {
                    let mut g = g.clone();
                    g[row] = bad;
                    assert!(
                        !stage.rows_value_lanes(&g, &is_late).finite,
                        "{bad} at {row}"
                    );
                }
            }
        }
    }

    #[test]
    fn violated_constraints_keep_a_restoring_gradient() {
        let b = RelaxedLogBarrier::new(1.0, 1e-4);
        assert!(b.value(-1.0).is_finite());
        assert!(b.first_derivative(-1.0) < 0.0);
        assert!(b.second_derivative(-1.0) > 0.0);
    }

    #[test]
    fn primal_dual_curvature_is_the_barrier_curvature_at_the_primal_multiplier() {
        let b = RelaxedLogBarrier::new(1e-3, 1e-4);
        for &g in &[1e-4, 0.01, 3.0] {
            let z = b.primal_multiplier(g);
            let rel = (b.primal_dual_curvature(g, z) / b.second_derivative(g) - 1.0).abs();
            assert!(rel < 1e-12, "g={g}");
        }
        // A row violated far beyond δ gets about the barrier's curvature too
        // (within (2δ − g)/(δ − g)), not (2δ − g)/δ times it.
        for &g in &[-0.3, -1.0] {
            let z = b.primal_multiplier(g);
            let ratio = b.primal_dual_curvature(g, z) / b.second_derivative(g);
            assert!((1.0..1.001).contains(&ratio), "g={g}: {ratio}");
        }
        // A multiplier larger than the primal estimate (the weight was lowered) keeps the curvature.
        assert!(b.primal_dual_curvature(0.01, 2.0) > 10.0 * b.second_derivative(0.01));
    }

    #[test]
    fn a_multiplier_at_the_barrier_optimum_stays_there() {
        // A step of zero length that leaves g alone leaves the primal multiplier alone.
        let b = RelaxedLogBarrier::new(1e-3, 1e-4);
        let g = 0.02;
        let z = b.primal_multiplier(g);
        let full = StepLengths {
            primal: 1.0,
            dual: 1.0,
        };
        assert!((b.updated_multiplier(g, z, full, g, &b) - z).abs() < 1e-15);
        // A full step to a new weight moves z to the new weight's estimate at the old g.
        let lower = RelaxedLogBarrier::new(1e-4, 1e-5);
        let z1 = lower.updated_multiplier(g, z, full, g, &lower);
        assert!((z1 - lower.primal_multiplier(g)).abs() < 1e-15);
        // A row that opens releases its multiplier, but by at most the fraction to the boundary.
        let z2 = b.updated_multiplier(g, z, full, 10.0 * g, &b);
        assert!(z2 < z && z2 >= (1.0 - FRACTION_TO_BOUNDARY) * z);
    }

    #[test]
    fn the_full_dual_step_takes_the_newton_multiplier_of_a_short_primal_step() {
        // A row whose full step would take it from 1e-5 to −2.9e-4, cut to
        // α = 1/32: the damped update moves z by α of the Newton change,
        // the full dual step by all of it.
        let b = RelaxedLogBarrier::new(1e-8, 1e-10);
        let (g0, full_change) = (1e-5, -3e-4);
        let z0 = b.primal_multiplier(g0);
        let newton = z0 - b.primal_dual_curvature(g0, z0) * full_change;
        let alpha = 1.0 / 32.0;
        let g1 = g0 + alpha * full_change;
        let step = |dual| StepLengths {
            primal: alpha,
            dual,
        };
        let damped = b.updated_multiplier(g0, z0, step(alpha), g1, &b);
        let full = b.updated_multiplier(g0, z0, step(1.0), g1, &b);
        assert!((damped - (z0 + alpha * (newton - z0))).abs() < 1e-9 * newton);
        assert!((full - newton).abs() < 1e-9 * newton);
        assert!(full > 10.0 * damped);
        // A stage change (no step) leaves an unmoved row's multiplier alone.
        let kept = b.updated_multiplier(g0, 0.3, StepLengths::NONE, g0, &b);
        assert_eq!(kept.to_bits(), 0.3_f64.to_bits());
    }
}
