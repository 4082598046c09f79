//! The closed-form SBCD transition `x_{k+1} = f(x_k, u_k)` (docs/problem.md, section 4)
//! and its hand-derived Jacobians.
//!
//! # Derivative structure
//!
//! The CoM, momentum and base outputs depend on the state and input only
//! through the intermediates `y = (p, v, L, a₀, r̄, η̄, λ̄², τ)` (and the base
//! rotation `θ`). The derivative pass therefore builds `G = ∂(p', θ', v', L')/∂(θ, y)`
//! (12 × 23, dense) and then chains it once through the sparse
//! `∂y/∂(x, u)`:
//!
//! ```text
//! ∂a₀/∂p = λ̄² I      ∂a₀/∂p_l = ∂a₀/∂r_l = −λ_l² I      ∂a₀/∂λ_l = 2λ_l (p − p_l − r_l)
//! ∂λ̄²/∂λ_l = 2λ_l    ∂r̄/∂r_l = (λ_l²/λ̄²) I              ∂r̄/∂λ_l = 2λ_l (r_l − r̄)/λ̄²
//! ∂η̄/∂p_l = λ_l² ([r_l×] − [r̄×])    ∂η̄/∂η̂_l = λ_l² I
//! ∂η̄/∂r_l = (λ_l²/λ̄²) [P×] − λ_l² [p_l×]
//! ∂η̄/∂λ_l = 2λ_l (p_l × (r̄ − r_l) + η̂_l) + [P×] ∂r̄/∂λ_l
//! ```
//!
//! With `s₁ = S/λ̄`, `c₂ = (C − 1)/λ̄²` (functions of `λ̄²` and `Δ`), and
//! `∂C/∂Δ = λ̄² s₁`, `∂s₁/∂Δ = C`, `∂c₂/∂Δ = s₁`, `∂C/∂λ̄² = Δ s₁/2`,
//! `∂s₁/∂λ̄² = (Δ C − s₁)/(2λ̄²)`, `∂c₂/∂λ̄² = (Δ s₁/2 − c₂)/λ̄²` (series
//! for small `λ̄²Δ²`), the rows of `G` for `p' = p + s₁ v + c₂ a₀`,
//! `v' = C v + s₁ a₀` and `L' = L + m (Δv × r̄ + τ η̄)` follow directly; the
//! explicit `λ̄²` columns are what carry `∂p/∂λ_l`, `∂v/∂λ_l` beyond `a₀`.
//!
//! The base rotation is differentiated forward through every stage of every
//! sub-step. A stage evaluates the rate `ω_e = ω(q_e, L(κτ))` at an
//! orientation `q_e` and applies `a = ω_e · span τ` to the sub-step's start
//! `q'_i` (first order: one stage, `q_e = q'_i`, `κ = i/n`, `span = 1/n`;
//! midpoint: a half stage to `q_m = Exp(ω_i τ'/2) ⊗ q'_i`, then the full
//! stage with `q_e = q_m`, `κ = (i + ½)/n`). For world-frame perturbations
//! `δ_i` of `q'_i` and `δ_e` of `q_e`:
//!
//! ```text
//! δω_e  = (I_w⁻¹ [L×] − [ω_e×]) δ_e + I_w⁻¹ δL(κτ)          I_w⁻¹ = R_e I⁻¹ R_eᵀ
//! δ'    = R(Exp(a)) δ_i + span τ J_l(a) δω_e + span ω_e δτ
//! ```
//!
//! where `δL(κτ) = ∂L(κτ)/∂y δy` (its `τ` column carries the factor `κ`,
//! since every stage time moves with `τ`), and `J_l(a) ω_e = ω_e`.
//!
//! A stage is affine in the perturbations, `δ' = turn δ_i + rate δ_e + B`
//! (`B` its direct terms in `y`; `δ_e = δ_i` but in the midpoint's full
//! stage). `D = ∂δ/∂(θ, y)` of every stage's orientation follows forward as
//! a 3 × 23 matrix from `D_0 = [I 0]`: what the sub-step boundaries'
//! Jacobians need ([`Sbcd::boundary_jacobian`]). `F_x`, `F_u` need only
//! the end's `D_n = Σ_k P_{k+1} B_k + P_0 [I 0]`, with `P_k` the 3 × 3
//! product of the later stages' maps: accumulated in reverse, `P` starts
//! at `I` after the last stage and each stage adds `P B_k` and maps `P`
//! back through `turn` and `rate` (3 × 3 products where the forward mode's
//! are 3 × 3 by 3 × 23). Both take a stage's local partials from one
//! function.

use nalgebra::{DMatrix, Matrix3, SMatrix, UnitQuaternion, Vector3};

use crate::layout::{InputView, Layout, StateView, input, point, tangent, write_quat, write_vec3};
use crate::pattern::JacobianPattern;
use crate::robot::{ModelError, ModelParams, Robot, RotationScheme};
use crate::so3::{self, INV_FACTORIAL, skew};
use crate::state::{validate_flat_input, validate_flat_state};
use crate::wrench::Aggregates;

/// Columns of the intermediate Jacobians: base rotation, then `y`.
mod col {
    pub const THETA: usize = 0;
    pub const P: usize = 3;
    pub const V: usize = 6;
    pub const L: usize = 9;
    pub const A0: usize = 12;
    pub const RBAR: usize = 15;
    pub const ETA: usize = 18;
    pub const LAMBDA_SQ: usize = 21;
    pub const TAU: usize = 22;
    pub const N: usize = 23;
}

/// Rows of `G`: the CoM/base part of the tangent (p, θ, v, L), in the flat ordering.
const NG: usize = 12;

type SubstepJacobian = SMatrix<f64, 3, { col::N }>;
type CentroidalJacobian = SMatrix<f64, NG, { col::N }>;

/// `a [v×]`: the product `a * skew(v)` without the skew matrix's three
/// zero entries. Each entry sums its two other terms in the order the full
/// product does (whose zero term changes no non-zero sum), so the result
/// is bitwise the same up to the sign of a zero.
#[inline]
fn times_skew(a: &Matrix3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let s = skew(v);
    Matrix3::from_fn(|i, j| match j {
        0 => a[(i, 1)] * s[(1, 0)] + a[(i, 2)] * s[(2, 0)],
        1 => a[(i, 0)] * s[(0, 1)] + a[(i, 2)] * s[(2, 1)],
        _ => a[(i, 0)] * s[(0, 2)] + a[(i, 1)] * s[(1, 2)],
    })
}

/// `a d` (plus `b e` when given) for sub-step Jacobians `d`, `e` on the
/// columns that can be non-zero: all but the CoM position's, which no
/// orientation depends on (`D_0 = [I 0]` and no stage adds to them), and
/// which stay zero. Each column is nalgebra's product of that column,
/// bitwise; the columns left out would only sum zeros (to `−0` where a row
/// of `a` is all negative, `+0` here: a sign no sum with a non-zero term
/// keeps).
#[inline]
fn rotation_product(
    a: &Matrix3<f64>,
    d: &SubstepJacobian,
    be: Option<(&Matrix3<f64>, &SubstepJacobian)>,
) -> SubstepJacobian {
    const { assert!(col::THETA + 3 == col::P && col::P + 3 == col::V) };
    let mut out = SubstepJacobian::zeros();
    product_columns::<3>(&mut out, col::THETA, a, d, be);
    product_columns::<{ col::N - col::V }>(&mut out, col::V, a, d, be);
    out
}

/// Columns `first .. first + C` of [`rotation_product`].
#[inline(always)]
fn product_columns<const C: usize>(
    out: &mut SubstepJacobian,
    first: usize,
    a: &Matrix3<f64>,
    d: &SubstepJacobian,
    be: Option<(&Matrix3<f64>, &SubstepJacobian)>,
) {
    let p = a * d.fixed_columns::<C>(first);
    let p = match be {
        None => p,
        Some((b, e)) => p + b * e.fixed_columns::<C>(first),
    };
    out.fixed_columns_mut::<C>(first).copy_from(&p);
}

/// Below this `z = λ̄² Δ²` the hyperbolic functions use their series.
const SERIES_Z: f64 = 0.25;

/// `C = cosh(λ̄Δ)`, `C − 1`, `s₁ = S/λ̄`, `c₂ = (C − 1)/λ̄²` and their
/// derivatives with respect to `λ̄²`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hyperbolic {
    pub(crate) c: f64,
    pub(crate) cm1: f64,
    pub(crate) s1: f64,
    pub(crate) c2: f64,
    pub(crate) dc_dls: f64,
    pub(crate) ds1_dls: f64,
    pub(crate) dc2_dls: f64,
}

impl Hyperbolic {
    #[inline]
    pub(crate) fn new(lambda_sq: f64, delta: f64) -> Self {
        HyperbolicValues::new(lambda_sq, delta).with_slopes()
    }
}

/// The values of [`Hyperbolic`] alone, with the point they were taken at:
/// what a step needs. The slopes follow from them ([`Self::with_slopes`]),
/// bitwise those [`Hyperbolic::new`] would give, so that a value-only pass
/// (a line search's trial) skips them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct HyperbolicValues {
    lambda_sq: f64,
    delta: f64,
    pub(crate) c: f64,
    pub(crate) cm1: f64,
    pub(crate) s1: f64,
    pub(crate) c2: f64,
}

impl HyperbolicValues {
    /// Whether `z = λ̄² Δ²` takes the series.
    #[inline]
    fn series(lambda_sq: f64, delta: f64) -> bool {
        lambda_sq * (delta * delta) < SERIES_Z
    }

    #[inline]
    pub(crate) fn new(lambda_sq: f64, delta: f64) -> Self {
        Self::with_lambda(lambda_sq, lambda_sq.sqrt(), delta)
    }

    /// [`Self::new`] given `λ̄ = √λ̄²`, which the stages of one interval share.
    #[inline]
    fn with_lambda(lambda_sq: f64, lambda: f64, delta: f64) -> Self {
        let d2 = delta * delta;
        let z = lambda_sq * d2;
        let (c, cm1, s1, c2) = if Self::series(lambda_sq, delta) {
            // Series in z: z^9/19! < 1e-22 at z = 0.25, all sums converge fast.
            let (mut s, mut c2) = (0.0, 0.0);
            let mut zk = 1.0;
            for k in 0..9 {
                s += zk * INV_FACTORIAL[2 * k + 1];
                c2 += zk * INV_FACTORIAL[2 * k + 2];
                zk *= z;
            }
            let cm1 = z * c2;
            (1.0 + cm1, cm1, delta * s, d2 * c2)
        } else {
            let e = (lambda * delta).exp();
            let ie = 1.0 / e;
            let c = 0.5 * (e + ie);
            let cm1 = c - 1.0;
            (c, cm1, 0.5 * (e - ie) / lambda, cm1 / lambda_sq)
        };
        Self {
            lambda_sq,
            delta,
            c,
            cm1,
            s1,
            c2,
        }
    }

    /// The values with their slopes in `λ̄²`: from the values where the
    /// closed form holds, from the derivative's series below [`SERIES_Z`].
    #[inline]
    pub(crate) fn with_slopes(&self) -> Hyperbolic {
        let Self {
            lambda_sq,
            delta,
            c,
            cm1,
            s1,
            c2,
        } = *self;
        let d2 = delta * delta;
        let (ds1_dls, dc2_dls) = if Self::series(lambda_sq, delta) {
            let z = lambda_sq * d2;
            let (mut ds, mut dc2) = (0.0, 0.0);
            let mut zk = 1.0;
            for k in 0..9 {
                let w = (k + 1) as f64;
                ds += w * zk * INV_FACTORIAL[2 * k + 3];
                dc2 += w * zk * INV_FACTORIAL[2 * k + 4];
                zk *= z;
            }
            (d2 * delta * ds, d2 * d2 * dc2)
        } else {
            (
                (delta * c - s1) / (2.0 * lambda_sq),
                (0.5 * delta * s1 - c2) / lambda_sq,
            )
        };
        Hyperbolic {
            c,
            cm1,
            s1,
            c2,
            dc_dls: 0.5 * delta * s1,
            ds1_dls,
            dc2_dls,
        }
    }
}

/// CoM position, velocity and angular momentum at some time in an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Centroidal {
    /// CoM position `p(Δ)`.
    pub com: Vector3<f64>,
    /// CoM velocity `v(Δ)`.
    pub com_velocity: Vector3<f64>,
    /// Angular momentum `L(Δ)`.
    pub angular_momentum: Vector3<f64>,
}

/// The CoM and the base orientation at sub-step boundary `i`, `s = i τ / n_div`:
/// the interval's own closed form and rotation sub-steps, not a transition
/// over `s` ([`Sbcd::boundary`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Boundary {
    /// `s / τ = i / n_div`.
    pub fraction: f64,
    /// CoM position `p(s)`.
    pub com: Vector3<f64>,
    /// Base orientation `q'_i`.
    pub base: UnitQuaternion<f64>,
}

/// `∂(p(s), θ(s))/∂(x_k, u_k)` at a sub-step boundary (rows: the CoM's 3,
/// then the base's world-frame rotation 3), on the only columns that can be
/// non-zero: those of the CoM and base rows of `F_x`, `F_u`
/// ([`Sbcd::boundary_jacobian`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryJacobian {
    /// The state tangent's columns `p, θ, v, L` (its first 12).
    pub centre: SMatrix<f64, 6, 12>,
    /// The input's `τ` column.
    pub duration: SMatrix<f64, 6, 1>,
    /// Per end, the tangent's columns of its position `p_l`.
    pub end_position: Vec<SMatrix<f64, 6, 3>>,
    /// Per end, the input's columns `λ_l, r_l, η̂_l` (7, from `input::STIFFNESS`).
    pub end_input: Vec<SMatrix<f64, 6, 7>>,
}

/// The end and the column within its input block (from the stiffness on)
/// of input column `c` of an end.
fn end_input_column(c: usize) -> (usize, usize) {
    let within = (c - input::ENDS) % input::PER_END;
    (
        (c - input::ENDS) / input::PER_END,
        within - input::STIFFNESS,
    )
}

impl BoundaryJacobian {
    /// Zeros, for a model with `n_ends` ends.
    pub fn new(n_ends: usize) -> Self {
        Self {
            centre: SMatrix::zeros(),
            duration: SMatrix::zeros(),
            end_position: vec![SMatrix::zeros(); n_ends],
            end_input: vec![SMatrix::zeros(); n_ends],
        }
    }
}

/// A column block of a Jacobian that [`Sbcd::chain`] writes.
#[derive(Debug, Clone, Copy)]
enum Column {
    /// The state tangent's column.
    State(usize),
    /// The input's column.
    Input(usize),
}

/// Where [`Sbcd::chain`] writes the column blocks of an `R`-row Jacobian.
trait ChainSink<const R: usize> {
    fn put3(&mut self, at: Column, block: &SMatrix<f64, R, 3>);
    fn put1(&mut self, at: Column, block: &SMatrix<f64, R, 1>);
}

/// The CoM/base rows (the first [`NG`]) of dense `F_x`, `F_u`.
struct DenseRows<'a> {
    fx: &'a mut DMatrix<f64>,
    fu: &'a mut DMatrix<f64>,
}

impl ChainSink<NG> for DenseRows<'_> {
    fn put3(&mut self, at: Column, block: &SMatrix<f64, NG, 3>) {
        match at {
            Column::State(c) => put_block(self.fx, 0, c, block),
            Column::Input(c) => put_block(self.fu, 0, c, block),
        }
    }
    fn put1(&mut self, at: Column, block: &SMatrix<f64, NG, 1>) {
        match at {
            Column::State(c) => put_block(self.fx, 0, c, block),
            Column::Input(c) => put_block(self.fu, 0, c, block),
        }
    }
}

impl ChainSink<6> for BoundaryJacobian {
    fn put3(&mut self, at: Column, block: &SMatrix<f64, 6, 3>) {
        match at {
            Column::State(c) if c < tangent::TIME => {
                self.centre.fixed_view_mut::<6, 3>(0, c).copy_from(block)
            }
            Column::State(c) => {
                let e = (c - tangent::ENDS) / tangent::PER_END;
                self.end_position[e].copy_from(block);
            }
            Column::Input(c) => {
                let (e, within) = end_input_column(c);
                self.end_input[e]
                    .fixed_view_mut::<6, 3>(0, within)
                    .copy_from(block);
            }
        }
    }
    fn put1(&mut self, at: Column, block: &SMatrix<f64, 6, 1>) {
        match at {
            Column::Input(input::DURATION) => self.duration.copy_from(block),
            Column::Input(c) => {
                let (e, within) = end_input_column(c);
                self.end_input[e]
                    .fixed_view_mut::<6, 1>(0, within)
                    .copy_from(block);
            }
            Column::State(_) => unreachable!("the chain writes no single state column"),
        }
    }
}

/// `D_i` and the place of `D_{i+1}` among the sub-step Jacobians.
fn start_and_next(
    jacobians: &mut [SubstepJacobian],
    i: usize,
) -> (&SubstepJacobian, &mut SubstepJacobian) {
    let (before, after) = jacobians.split_at_mut(i + 1);
    (&before[i], &mut after[0])
}

/// Writes `block` into `m` at row `r`, column `c`, a column slice at a
/// time (nalgebra's copy into a view of a dynamic matrix steps an element
/// iterator).
#[inline]
fn put_block<const R: usize, const C: usize>(
    m: &mut DMatrix<f64>,
    r: usize,
    c: usize,
    block: &SMatrix<f64, R, C>,
) {
    let rows = m.nrows();
    let data = m.as_mut_slice();
    for (j, column) in block.column_iter().enumerate() {
        let at = (c + j) * rows + r;
        data[at..at + R].copy_from_slice(column.as_slice());
    }
}

/// Columns `c .. c + C` of `g`, copied as one slice (nalgebra's copy of a
/// view steps an element iterator).
#[inline]
fn columns<const R: usize, const C: usize>(
    g: &SMatrix<f64, R, { col::N }>,
    c: usize,
) -> SMatrix<f64, R, C> {
    SMatrix::from_column_slice(&g.as_slice()[c * R..(c + C) * R])
}

/// Zeroes `F_x` and `F_u`: through the slices, a memset, where nalgebra's
/// element iterator is slow.
fn zero_jacobians(fx: &mut DMatrix<f64>, fu: &mut DMatrix<f64>) {
    fx.as_mut_slice().fill(0.0);
    fu.as_mut_slice().fill(0.0);
}

/// One evaluation of the base rate `ω(q, L(κτ))` and the rotation
/// `Exp(ω · span τ)` it drives from the sub-step's start, kept for the
/// derivative pass.
#[derive(Debug, Clone, Copy)]
struct Stage {
    h: HyperbolicValues,
    dv: Vector3<f64>,
    l: Vector3<f64>,
    iw_inv: Matrix3<f64>,
    omega: Vector3<f64>,
    rotation: Vector3<f64>,
    exp: UnitQuaternion<f64>,
    /// The evaluation time as a fraction of `τ`.
    kappa: f64,
    /// The rotation's time span as a fraction of `τ`.
    span: f64,
}

/// The local partials of one stage ([`Sbcd::stage_partials`]): `turn =
/// R(Exp(a))`, `rate = J_l(a) (I_w⁻¹ [L×] − [ω×]) span τ` and `b = J_l(a)
/// I_w⁻¹ span τ` as their factors.
struct StagePartials {
    turn: Matrix3<f64>,
    jl: Matrix3<f64>,
    rate_factor: Matrix3<f64>,
    span_time: f64,
}

/// `Σ_k W_k (b_k ∂L(κ_k τ)/∂y + ω_k span_k e_τᵀ)` over stages `k`, for
/// `W_k` what maps stage `k`'s output on (`I` forward, the adjoint `P` in
/// reverse), kept as sums of `W_k b_k` weighted by the stage's scalars: the
/// interval's `r̄`, `v`, `a₀` are the same in every stage, and `Δv = C₋₁ v
/// + s₁ a₀`, so each block of `∂L/∂y` is one of these sums times a
/// constant ([`Self::add_into`]).
#[derive(Default)]
struct DirectTerms {
    /// `Σ W b`: the `L` block.
    wb: Matrix3<f64>,
    /// `Σ (C − 1) W b`.
    wb_cm1: Matrix3<f64>,
    /// `Σ s₁ W b`.
    wb_s1: Matrix3<f64>,
    /// `Σ κτ W b`.
    wb_delta: Matrix3<f64>,
    /// `Σ W b (r̄ × ∂Δv/∂λ̄²)`.
    lambda_sq: Vector3<f64>,
    /// `Σ κ W b ((λ̄² s₁ v + C a₀) × r̄ + η̄)`: `L(κτ)`'s part of the `τ` column, over `m`.
    tau_momentum: Vector3<f64>,
    /// `Σ span W ω`: the rotation's own part of the `τ` column.
    tau_rate: Vector3<f64>,
}

impl DirectTerms {
    /// Adds stage `st` given `wb = W b` and `w_omega = W ω`.
    #[inline]
    fn add(
        &mut self,
        v: Vector3<f64>,
        tau: f64,
        agg: &Aggregates,
        st: &Stage,
        wb: &Matrix3<f64>,
        w_omega: &Vector3<f64>,
    ) {
        let (a0, rbar) = (agg.com_acceleration, agg.cmp_offset);
        let h = &st.h;
        // ∂C/∂λ̄² = Δ s₁/2 and ∂s₁/∂λ̄² (Hyperbolic::with_slopes).
        let slopes = h.with_slopes();
        let dv_dls = v * slopes.dc_dls + a0 * slopes.ds1_dls;
        let dv_dtau = v * (agg.stiffness_sq * h.s1) + a0 * h.c;
        self.wb += wb;
        self.wb_cm1 += wb * h.cm1;
        self.wb_s1 += wb * h.s1;
        self.wb_delta += wb * (tau * st.kappa);
        self.lambda_sq += wb * rbar.cross(&dv_dls);
        self.tau_momentum += wb * ((dv_dtau.cross(&rbar) + agg.moment) * st.kappa);
        self.tau_rate += w_omega * st.span;
    }

    /// Adds the sums' blocks of `∂δ/∂(θ, y)` into `out` (robot mass `m`):
    /// `L: Σ W b`, `V: −m Σ C₋₁ W b [r̄×]`, `a₀: −m Σ s₁ W b [r̄×]`,
    /// `r̄: m Σ W b [Δv×]`, `η̄: m Σ κτ W b`, and the `λ̄²`, `τ` columns.
    #[inline]
    fn add_into(&self, m: f64, v: Vector3<f64>, agg: &Aggregates, out: &mut SubstepJacobian) {
        let (a0, rbar) = (agg.com_acceleration, agg.cmp_offset);
        let mut add = |c: usize, blk: &Matrix3<f64>| {
            let mut view = out.fixed_view_mut::<3, 3>(0, c);
            view += blk;
        };
        add(col::L, &self.wb);
        add(col::V, &(times_skew(&self.wb_cm1, &rbar) * (-m)));
        add(col::A0, &(times_skew(&self.wb_s1, &rbar) * (-m)));
        add(
            col::RBAR,
            &((times_skew(&self.wb_cm1, &v) + times_skew(&self.wb_s1, &a0)) * m),
        );
        add(col::ETA, &(self.wb_delta * m));
        let mut c_ls = out.column_mut(col::LAMBDA_SQ);
        c_ls += self.lambda_sq * (-m);
        let mut c_tau = out.column_mut(col::TAU);
        c_tau += self.tau_momentum * m + self.tau_rate;
    }
}

/// What every stage of one interval reads of its start: `v`, `L`, `τ`, the
/// aggregates and `λ̄ = √λ̄²`.
struct IntervalStart<'a> {
    v: Vector3<f64>,
    l: Vector3<f64>,
    tau: f64,
    agg: &'a Aggregates,
    lambda: f64,
}

/// Per-knot scratch of [`Sbcd`], created once by [`Sbcd::create_data`] and
/// sized for its model; no method allocates afterwards.
///
/// It caches the forward pass of the last `(x, u)` evaluated, so that
/// [`Sbcd::jacobians`] after [`Sbcd::step`] at the same (bitwise) point
/// skips it; at any other point it recomputes, so the cache is never stale.
/// The orientation Jacobians at every sub-step boundary, which
/// [`Sbcd::boundary_jacobian`] computes at its first call at a point, are
/// kept the same way.
#[derive(Debug, Clone)]
pub struct TransitionData {
    aggregates: Aggregates,
    substep_orientations: Vec<UnitQuaternion<f64>>,
    /// `D_i = ∂δ_i/∂(θ, y)` at every sub-step boundary `i = 0 … n_div`.
    substep_jacobians: Vec<SubstepJacobian>,
    stages: Vec<Stage>,
    end: HyperbolicValues,
    x: Vec<f64>,
    u: Vec<f64>,
    valid: bool,
    /// Whether `substep_jacobians` belong to the held `(x, u)`.
    substep_jacobians_valid: bool,
}

/// Receives the buffers of [`TransitionData::visit_value_buffers`].
pub trait BufferVisitor {
    /// One buffer, as a slice of its elements.
    fn visit<T>(&mut self, buffer: &[T]);
}

impl TransitionData {
    /// Hands `visitor` every buffer that [`Sbcd::step`] reads or writes,
    /// in the order it does (for a caller's prefetch hint on long
    /// horizons: the model knows its buffers, the caller the memory).
    pub fn visit_value_buffers(&self, visitor: &mut impl BufferVisitor) {
        visitor.visit(std::slice::from_ref(&self.aggregates));
        visitor.visit(&self.x);
        visitor.visit(&self.u);
        visitor.visit(&self.stages);
        visitor.visit(&self.substep_orientations);
    }

    /// The aggregates (`λ̄`, `r̄`, `η̄`, `a₀`, …) of the last evaluated `(x, u)`.
    pub fn aggregates(&self) -> &Aggregates {
        &self.aggregates
    }
    /// The base orientations `q'_0 … q'_{n_div}` at the sub-step boundaries
    /// of the last evaluated `(x, u)` (for logging and animation).
    pub fn substep_orientations(&self) -> &[UnitQuaternion<f64>] {
        &self.substep_orientations
    }
    /// Sub-step boundaries `i = 0 … n_div` (the start and the end included).
    pub fn boundaries(&self) -> usize {
        self.substep_orientations.len()
    }
    fn holds(&self, x: &[f64], u: &[f64]) -> bool {
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits());
        self.valid && same(&self.x, x) && same(&self.u, u)
    }
}

/// The SBCD model: immutable, shareable across threads.
#[derive(Debug, Clone)]
pub struct Sbcd {
    robot: Robot,
    params: ModelParams,
    layout: Layout,
    inertia_inv: Matrix3<f64>,
    /// The diagonal of `I⁻¹` when its other entries are zero (a robot's
    /// principal axes along the body's).
    inertia_inv_diagonal: Option<Vector3<f64>>,
    /// Whether the momentum offset `L̂` is zero.
    momentum_offset_zero: bool,
}

impl Sbcd {
    /// A model with `n_ends` ends; validates the robot and the parameters.
    pub fn new(robot: Robot, params: ModelParams, n_ends: usize) -> Result<Self, ModelError> {
        robot.validate()?;
        params.validate()?;
        let inertia_inv = robot
            .inertia
            .try_inverse()
            .ok_or_else(|| ModelError::Inertia {
                value: [0, 1, 2].map(|r| [0, 1, 2].map(|c| robot.inertia[(r, c)])),
                reason: "must be invertible",
            })?;
        let off_diagonal_zero =
            (0..3).all(|r| (0..3).all(|c| r == c || inertia_inv[(r, c)] == 0.0));
        Ok(Self {
            inertia_inv_diagonal: off_diagonal_zero.then(|| inertia_inv.diagonal()),
            momentum_offset_zero: robot.momentum_offset == Vector3::zeros(),
            robot,
            params,
            layout: Layout::new(n_ends),
            inertia_inv,
        })
    }

    /// Sizes and offsets of states, tangents and inputs.
    pub fn layout(&self) -> Layout {
        self.layout
    }
    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    /// The numerical parameters.
    pub fn params(&self) -> &ModelParams {
        &self.params
    }

    /// Which entries of `F_x` and `F_u` can be non-zero (the same at every
    /// point; see [`crate::pattern`]).
    pub fn jacobian_pattern(&self) -> JacobianPattern {
        JacobianPattern::new(self.layout)
    }

    /// Scratch for one knot, sized for this model.
    pub fn create_data(&self) -> TransitionData {
        let (x, u) = (vec![0.0; self.layout.nx()], vec![0.0; self.layout.nu()]);
        let h = HyperbolicValues::new(1.0, 0.0);
        let stage = Stage {
            h,
            dv: Vector3::zeros(),
            l: Vector3::zeros(),
            iw_inv: Matrix3::zeros(),
            omega: Vector3::zeros(),
            rotation: Vector3::zeros(),
            exp: UnitQuaternion::identity(),
            kappa: 0.0,
            span: 0.0,
        };
        let n = self.params.rotation_substeps;
        TransitionData {
            aggregates: Aggregates::new(&x, &u, self.params.epsilon, self.robot.gravity),
            substep_orientations: vec![UnitQuaternion::identity(); n + 1],
            substep_jacobians: vec![SubstepJacobian::zeros(); n + 1],
            stages: vec![stage; n * self.params.rotation_scheme.stages()],
            end: h,
            x,
            u,
            valid: false,
            substep_jacobians_valid: false,
        }
    }

    /// Checks a flat state (length, finite, unit quaternions), naming the field.
    pub fn validate_state(&self, x: &[f64]) -> Result<(), ModelError> {
        validate_flat_state(x, self.layout.n_ends)
    }
    /// Checks a flat input (length, finite, duration ≥ 0), naming the field.
    pub fn validate_input(&self, u: &[f64]) -> Result<(), ModelError> {
        validate_flat_input(u, self.layout.n_ends)
    }

    /// The aggregates of docs/problem.md, section 3 at `(x, u)`.
    pub fn aggregates(&self, x: &[f64], u: &[f64]) -> Aggregates {
        Aggregates::new(x, u, self.params.epsilon, self.robot.gravity)
    }

    /// CoM position, velocity and angular momentum at time `delta` after
    /// the start of the interval (closed form, any `delta`, not only `τ`).
    pub fn centroidal_at(&self, x: &[f64], u: &[f64], delta: f64) -> Centroidal {
        let agg = self.aggregates(x, u);
        let xs = StateView::new(x);
        let h = HyperbolicValues::new(agg.stiffness_sq, delta);
        let (p, v, l) = (xs.com(), xs.com_velocity(), xs.angular_momentum());
        let a0 = agg.com_acceleration;
        let dv = v * h.cm1 + a0 * h.s1;
        Centroidal {
            com: p + v * h.s1 + a0 * h.c2,
            com_velocity: v + dv,
            angular_momentum: l
                + (dv.cross(&agg.cmp_offset) + agg.moment * delta) * self.robot.mass,
        }
    }

    /// `x_next = f(x, u)`. Values are not validated here (see
    /// [`Sbcd::validate_state`]).
    ///
    /// # Panics
    /// If a slice or matrix does not have the layout's size (`nx`, `nu`,
    /// `ndx`): a programming error, not bad data. The same holds for
    /// [`Sbcd::jacobians`] and [`Sbcd::step_with_jacobians`].
    pub fn step(&self, x: &[f64], u: &[f64], data: &mut TransitionData, x_next: &mut [f64]) {
        self.forward(x, u, data);
        self.write_next(x, u, data, x_next);
    }

    /// `F_x = ∂f/∂x` (`ndx × ndx`) and `F_u = ∂f/∂u` (`ndx × nu`) in tangent
    /// coordinates (left perturbations on both sides), the flat orderings;
    /// both matrices are overwritten. Reuses the forward pass of a
    /// [`Sbcd::step`] at the same `(x, u)` held in `data`, and recomputes it
    /// otherwise, so any call order is correct.
    pub fn jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        data: &mut TransitionData,
        fx: &mut DMatrix<f64>,
        fu: &mut DMatrix<f64>,
    ) {
        zero_jacobians(fx, fu);
        self.jacobians_on_pattern(x, u, data, fx, fu);
    }

    /// [`Sbcd::jacobians`] into matrices that are zero outside
    /// [`Sbcd::jacobian_pattern`]: writes the pattern's entries (and, in the
    /// CoM and base rows, some outside it, with exact zeros), so that a
    /// caller who creates the matrices zero and lets nothing else write
    /// them zeroes them once, not at every call. The result is then
    /// bitwise that of [`Sbcd::jacobians`].
    ///
    /// # Panics
    /// As [`Sbcd::step`].
    pub fn jacobians_on_pattern(
        &self,
        x: &[f64],
        u: &[f64],
        data: &mut TransitionData,
        fx: &mut DMatrix<f64>,
        fu: &mut DMatrix<f64>,
    ) {
        if !data.holds(x, u) {
            self.forward(x, u, data);
        }
        self.derivatives(x, u, data, fx, fu);
    }

    /// [`Sbcd::step`] and [`Sbcd::jacobians`] in one pass.
    pub fn step_with_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        data: &mut TransitionData,
        x_next: &mut [f64],
        fx: &mut DMatrix<f64>,
        fu: &mut DMatrix<f64>,
    ) {
        self.forward(x, u, data);
        self.write_next(x, u, data, x_next);
        zero_jacobians(fx, fu);
        self.derivatives(x, u, data, fx, fu);
    }

    /// The CoM and base orientation at sub-step boundary `i` (`0 … n_div`,
    /// `s = i τ / n_div`) of the interval from `x` under `u`: the plan's own
    /// rotation, from the one forward pass that `data` holds (run here if
    /// it holds another point).
    ///
    /// # Panics
    /// If `i > n_div`, or the slices do not have the layout's sizes.
    pub fn boundary(&self, x: &[f64], u: &[f64], data: &mut TransitionData, i: usize) -> Boundary {
        if !data.holds(x, u) {
            self.forward(x, u, data);
        }
        self.held_boundary(x, data, i)
    }

    /// [`Sbcd::boundary`] at the `M` boundaries `at(j)`, `j < M`, with one
    /// test of what `data` holds (not one per boundary).
    ///
    /// # Panics
    /// As [`Sbcd::boundary`].
    pub fn boundaries<const M: usize>(
        &self,
        x: &[f64],
        u: &[f64],
        data: &mut TransitionData,
        at: impl Fn(usize) -> usize,
    ) -> [Boundary; M] {
        if !data.holds(x, u) {
            self.forward(x, u, data);
        }
        std::array::from_fn(|j| self.held_boundary(x, data, at(j)))
    }

    /// [`Sbcd::boundary`] from the forward pass `data` holds, at `x`.
    fn held_boundary(&self, x: &[f64], data: &TransitionData, i: usize) -> Boundary {
        let xs = StateView::new(x);
        let h = self.boundary_hyperbolic(data, i);
        let a0 = data.aggregates.com_acceleration;
        Boundary {
            fraction: i as f64 / self.params.rotation_substeps as f64,
            com: xs.com() + xs.com_velocity() * h.s1 + a0 * h.c2,
            base: data.substep_orientations[i],
        }
    }

    /// `∂(p(s), θ(s))/∂(x, u)` at sub-step boundary `i` (see
    /// [`Sbcd::boundary`]) into `out`, from the derivative pass's
    /// orientation Jacobians (those of [`Sbcd::jacobians`] at the same
    /// `(x, u)`, or computed here): `θ(s)`'s rows are `D_i` chained through
    /// `∂y/∂(x, u)`, `p(s)`'s the closed form's, its `τ` column `(i/n_div) v(s)`.
    ///
    /// # Panics
    /// As [`Sbcd::boundary`], and if `out` is not sized for this model's ends.
    pub fn boundary_jacobian(
        &self,
        x: &[f64],
        u: &[f64],
        data: &mut TransitionData,
        i: usize,
        out: &mut BoundaryJacobian,
    ) {
        assert_eq!(
            out.end_position.len(),
            self.layout.n_ends,
            "ends of the boundary Jacobian"
        );
        if !data.holds(x, u) {
            self.forward(x, u, data);
        }
        if !data.substep_jacobians_valid {
            self.substep_jacobians(x, u, data);
        }
        let xs = StateView::new(x);
        let (v, a0) = (xs.com_velocity(), data.aggregates.com_acceleration);
        let h = self.boundary_hyperbolic(data, i).with_slopes();
        let kappa = i as f64 / self.params.rotation_substeps as f64;
        let mut g = SMatrix::<f64, 6, { col::N }>::zeros();
        let eye = Matrix3::identity();
        g.fixed_view_mut::<3, 3>(0, col::P).copy_from(&eye);
        g.fixed_view_mut::<3, 3>(0, col::V).copy_from(&(eye * h.s1));
        g.fixed_view_mut::<3, 3>(0, col::A0)
            .copy_from(&(eye * h.c2));
        g.fixed_view_mut::<3, 1>(0, col::LAMBDA_SQ)
            .copy_from(&(v * h.ds1_dls + a0 * h.dc2_dls));
        g.fixed_view_mut::<3, 1>(0, col::TAU)
            .copy_from(&((v * h.c + a0 * h.s1) * kappa));
        g.fixed_view_mut::<3, { col::N }>(3, 0)
            .copy_from(&data.substep_jacobians[i]);
        self.chain(x, u, &data.aggregates, &g, out);
    }

    /// The hyperbolic functions at sub-step boundary `i`: those of the stage
    /// that starts there (every sub-step's first stage is evaluated at its
    /// start), or the interval end's.
    fn boundary_hyperbolic<'d>(&self, data: &'d TransitionData, i: usize) -> &'d HyperbolicValues {
        let n = self.params.rotation_substeps;
        assert!(i <= n, "sub-step boundary {i} of {n}");
        if i == n {
            &data.end
        } else {
            &data.stages[i * self.params.rotation_scheme.stages()].h
        }
    }

    /// Aggregates, every rotation sub-step and the end-of-interval
    /// hyperbolic functions, into `data`.
    fn forward(&self, x: &[f64], u: &[f64], data: &mut TransitionData) {
        let layout = self.layout;
        assert_eq!(x.len(), layout.nx(), "state length");
        assert_eq!(u.len(), layout.nu(), "input length");
        let xs = StateView::new(x);
        let agg = self.aggregates(x, u);
        data.aggregates = agg;
        let start = IntervalStart {
            v: xs.com_velocity(),
            l: xs.angular_momentum(),
            tau: InputView::new(u).duration(),
            agg: &agg,
            lambda: agg.stiffness_sq.sqrt(),
        };
        // Base rotation, sub-step by sub-step, R re-evaluated at each stage,
        // each stage written in place.
        let n = self.params.rotation_substeps;
        let inv_n = 1.0 / n as f64;
        let mut q = xs.base();
        data.substep_orientations[0] = q;
        let orientations = &mut data.substep_orientations[1..];
        match self.params.rotation_scheme {
            RotationScheme::FirstOrder => {
                for (i, (st, q_next)) in data.stages.iter_mut().zip(orientations).enumerate() {
                    self.stage(&start, &q, i as f64 * inv_n, inv_n, st);
                    q = st.exp * q;
                    *q_next = q;
                }
            }
            RotationScheme::Midpoint => {
                let pairs = data.stages.chunks_exact_mut(2);
                for (i, (pair, q_next)) in pairs.zip(orientations).enumerate() {
                    let [half, full] = pair else {
                        unreachable!("stages in pairs")
                    };
                    let kappa = i as f64 * inv_n;
                    self.stage(&start, &q, kappa, 0.5 * inv_n, half);
                    let q_mid = half.exp * q;
                    self.stage(&start, &q_mid, kappa + 0.5 * inv_n, inv_n, full);
                    q = full.exp * q;
                    *q_next = q;
                }
            }
        }
        data.substep_orientations[n].renormalize_fast();
        data.end = HyperbolicValues::new(agg.stiffness_sq, start.tau);
        data.x.copy_from_slice(x);
        data.u.copy_from_slice(u);
        data.valid = true;
        data.substep_jacobians_valid = false;
    }

    /// The rate `ω = R I⁻¹ (Rᵀ L − L̂)` at orientation `q_eval` and time
    /// `κτ`, and the rotation `Exp(ω · span τ)` that the caller applies to
    /// the sub-step's start, into `out`.
    #[inline]
    fn stage(
        &self,
        start: &IntervalStart<'_>,
        q_eval: &UnitQuaternion<f64>,
        kappa: f64,
        span: f64,
        out: &mut Stage,
    ) {
        let (agg, tau) = (start.agg, start.tau);
        let delta = tau * kappa;
        let h = HyperbolicValues::with_lambda(agg.stiffness_sq, start.lambda, delta);
        let dv = start.v * h.cm1 + agg.com_acceleration * h.s1;
        let l = start.l + (dv.cross(&agg.cmp_offset) + agg.moment * delta) * self.robot.mass;
        let (r_iinv, iw_inv) = self.world_inertia_inv(q_eval);
        let omega = if self.momentum_offset_zero {
            iw_inv * l
        } else {
            iw_inv * l - r_iinv * self.robot.momentum_offset
        };
        let rotation = omega * (tau * span);
        out.h = h;
        out.dv = dv;
        out.l = l;
        out.iw_inv = iw_inv;
        out.omega = omega;
        out.rotation = rotation;
        out.exp = so3::exp(&rotation);
        out.kappa = kappa;
        out.span = span;
    }

    /// `R I⁻¹` and `I_w⁻¹ = R I⁻¹ Rᵀ` at orientation `q`, `R = R(q)`. With a
    /// diagonal `I⁻¹`, `R I⁻¹` scales the columns of `R`: the full
    /// product's other two terms are exact zeros, so every entry has the
    /// same value (up to the sign of a zero), as has `ω` without the
    /// product with a zero `L̂`.
    #[inline]
    fn world_inertia_inv(&self, q: &UnitQuaternion<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
        let r = so3::rotation_matrix(q);
        let r_iinv = match &self.inertia_inv_diagonal {
            Some(d) => Matrix3::from_fn(|i, k| r[(i, k)] * d[k]),
            None => r * self.inertia_inv,
        };
        (r_iinv, r_iinv * r.transpose())
    }

    /// `x_{k+1}` from the forward pass in `data`.
    fn write_next(&self, x: &[f64], u: &[f64], data: &TransitionData, out: &mut [f64]) {
        let layout = self.layout;
        assert_eq!(out.len(), layout.nx(), "next-state length");
        let (xs, us) = (StateView::new(x), InputView::new(u));
        let (agg, h) = (&data.aggregates, &data.end);
        let tau = us.duration();
        let (p, v, a0) = (xs.com(), xs.com_velocity(), agg.com_acceleration);
        let dv = v * h.cm1 + a0 * h.s1;
        write_vec3(out, point::COM, &(p + v * h.s1 + a0 * h.c2));
        write_quat(
            out,
            point::BASE,
            &data.substep_orientations[self.params.rotation_substeps],
        );
        write_vec3(out, point::COM_VELOCITY, &(v + dv));
        let l = xs.angular_momentum()
            + (dv.cross(&agg.cmp_offset) + agg.moment * tau) * self.robot.mass;
        write_vec3(out, point::ANGULAR_MOMENTUM, &l);
        out[point::TIME] = xs.time() + tau;
        for e in 0..layout.n_ends {
            let o = layout.point_end(e);
            let pe = xs.end_position(e) + us.end_velocity(e) * tau;
            let qe = so3::exp(&(us.end_angular_velocity(e) * tau)) * xs.end_orientation(e);
            write_vec3(out, o + point::END_POSITION, &pe);
            write_quat(out, o + point::END_ORIENTATION, &qe);
        }
    }

    /// The local partials of one stage, `a = ω(q_e, L(κτ)) · span τ`,
    /// which both accumulations of `D` take (module docs):
    ///
    /// ```text
    /// δ' = R(Exp(a)) δ_i + J_l(a) (span τ δω + ω span δτ)       (J_l(a) ω = ω)
    /// δω = (I_w⁻¹ [L×] − [ω×]) δ_e + I_w⁻¹ δL(κτ)
    /// ```
    ///
    /// so `δ' = turn δ_i + rate δ_e + b δL(κτ) + ω span δτ`, with `rate`
    /// and `b` kept as their factors ([`StagePartials`]).
    #[inline]
    fn stage_partials(&self, tau: f64, st: &Stage) -> StagePartials {
        StagePartials {
            turn: so3::rotation_matrix(&st.exp),
            jl: so3::left_jacobian(&st.rotation),
            rate_factor: times_skew(&st.iw_inv, &st.l) - skew(&st.omega),
            span_time: tau * st.span,
        }
    }

    /// `∂δ'/∂(θ, y)` of the orientation `q' = Exp(a) ⊗ q'_i` that one stage
    /// produces ([`Self::stage_partials`]), from `d_start = ∂δ_i/∂(θ, y)`
    /// of the sub-step's start and `d_eval` of the orientation `q_e` where
    /// the rate was evaluated (`None`: the start itself).
    fn stage_jacobian(
        &self,
        v: Vector3<f64>,
        tau: f64,
        agg: &Aggregates,
        st: &Stage,
        d_start: &SubstepJacobian,
        d_eval: Option<&SubstepJacobian>,
    ) -> SubstepJacobian {
        let k = self.stage_partials(tau, st);
        let rate = k.jl * k.rate_factor * k.span_time;
        let mut dn = match d_eval {
            None => rotation_product(&(k.turn + rate), d_start, None),
            Some(d_e) => rotation_product(&k.turn, d_start, Some((&rate, d_e))),
        };
        let b = k.jl * st.iw_inv * k.span_time;
        let mut direct = DirectTerms::default();
        direct.add(v, tau, agg, st, &b, &st.omega);
        direct.add_into(self.robot.mass, v, agg, &mut dn);
        dn
    }

    /// `D_n = ∂δ_n/∂(θ, y)` of the interval's end alone, by reverse
    /// (adjoint) accumulation over the stages of the forward pass in `data`
    /// (module docs): `P = I` after the last stage; each stage adds `P B`
    /// and maps `P` back through `turn` and `rate`.
    fn final_substep_jacobian(
        &self,
        v: Vector3<f64>,
        tau: f64,
        data: &TransitionData,
    ) -> SubstepJacobian {
        let agg = &data.aggregates;
        let mut direct = DirectTerms::default();
        // `P` and the stage's partials give `P turn`, `P rate` and `P b`,
        // through `P J_l span τ` (`rate` and `b` share that factor).
        let mut stage_adjoint = |p: &Matrix3<f64>, st: &Stage| {
            let k = self.stage_partials(tau, st);
            let pj = p * k.jl * k.span_time;
            direct.add(v, tau, agg, st, &(pj * st.iw_inv), &(p * st.omega));
            (p * k.turn, pj * k.rate_factor)
        };
        let mut adjoint = Matrix3::identity();
        match self.params.rotation_scheme {
            RotationScheme::FirstOrder => {
                for st in data.stages.iter().rev() {
                    let (turn, rate) = stage_adjoint(&adjoint, st);
                    adjoint = turn + rate;
                }
            }
            RotationScheme::Midpoint => {
                for pair in data.stages.chunks_exact(2).rev() {
                    let [half, full] = pair else {
                        unreachable!("stages in pairs")
                    };
                    // `rate` maps the middle orientation q_m's perturbation.
                    let (turn, mid) = stage_adjoint(&adjoint, full);
                    let (mid_turn, mid_rate) = stage_adjoint(&mid, half);
                    adjoint = turn + mid_turn + mid_rate;
                }
            }
        }
        let mut sum = SubstepJacobian::zeros();
        direct.add_into(self.robot.mass, v, agg, &mut sum);
        // D_0 = [I 0]: no stage writes the θ columns, which are P_0.
        sum.fixed_view_mut::<3, 3>(0, col::THETA)
            .copy_from(&adjoint);
        sum
    }

    /// `D_i = ∂δ_i/∂(θ, y)` of every sub-step boundary, forward through the
    /// stages from `D_0 = [I 0]`, into `data` (which must hold `(x, u)`'s
    /// forward pass).
    fn substep_jacobians(&self, x: &[f64], u: &[f64], data: &mut TransitionData) {
        let v = StateView::new(x).com_velocity();
        let tau = InputView::new(u).duration();
        let agg = &data.aggregates;
        let jacobians = &mut data.substep_jacobians;
        jacobians[0] = SubstepJacobian::zeros();
        jacobians[0]
            .fixed_view_mut::<3, 3>(0, col::THETA)
            .fill_with_identity();
        // Each D_{i+1} is written in its place from D_i before it, not
        // through a copy (a copy of D per sub-step was 3 % of a linearisation).
        match self.params.rotation_scheme {
            RotationScheme::FirstOrder => {
                for (i, st) in data.stages.iter().enumerate() {
                    let (d, next) = start_and_next(jacobians, i);
                    *next = self.stage_jacobian(v, tau, agg, st, d, None);
                }
            }
            RotationScheme::Midpoint => {
                for (i, pair) in data.stages.chunks_exact(2).enumerate() {
                    let (d, next) = start_and_next(jacobians, i);
                    let d_mid = self.stage_jacobian(v, tau, agg, &pair[0], d, None);
                    *next = self.stage_jacobian(v, tau, agg, &pair[1], d, Some(&d_mid));
                }
            }
        }
        data.substep_jacobians_valid = true;
    }

    /// `∂/∂(x, u)` of `R` outputs whose Jacobian with respect to the base
    /// rotation and the intermediates is `g` (`R × 23`), through the sparse
    /// `∂y/∂(x, u)` of the module docs, as column blocks into `sink`: the
    /// state's `p, θ, v, L` and each end's `p_l`, the input's `τ` and each
    /// end's `λ_l, r_l, η̂_l` (no other column depends on `y`).
    fn chain<const R: usize>(
        &self,
        x: &[f64],
        u: &[f64],
        agg: &Aggregates,
        g: &SMatrix<f64, R, { col::N }>,
        sink: &mut impl ChainSink<R>,
    ) {
        let layout = self.layout;
        let (xs, us) = (StateView::new(x), InputView::new(u));
        let p = xs.com();
        let (rbar, ls) = (agg.cmp_offset, agg.stiffness_sq);
        let rbar_skew = skew(&rbar);
        let g_a = columns::<R, 3>(g, col::A0);
        let g_eta = columns::<R, 3>(g, col::ETA);
        let g_ls = columns::<R, 1>(g, col::LAMBDA_SQ);
        // r̄ enters directly and through η̄ = P × r̄ + …
        let g_r = columns::<R, 3>(g, col::RBAR) + g_eta * skew(&agg.weighted_position);
        sink.put3(
            Column::State(tangent::COM),
            &(columns::<R, 3>(g, col::P) + g_a * ls),
        );
        sink.put3(
            Column::State(tangent::BASE),
            &columns::<R, 3>(g, col::THETA),
        );
        sink.put3(
            Column::State(tangent::COM_VELOCITY),
            &columns::<R, 3>(g, col::V),
        );
        sink.put3(
            Column::State(tangent::ANGULAR_MOMENTUM),
            &columns::<R, 3>(g, col::L),
        );
        sink.put1(
            Column::Input(input::DURATION),
            &columns::<R, 1>(g, col::TAU),
        );
        for e in 0..layout.n_ends {
            let (tx, iu) = (layout.tangent_end(e), layout.input_end(e));
            let lam = us.stiffness(e);
            let lsq = lam * lam;
            let (pl, rl_, eta_l) = (xs.end_position(e), us.cmp_offset(e), us.moment(e));
            sink.put3(
                Column::State(tx + tangent::END_POSITION),
                &((g_eta * (skew(&rl_) - rbar_skew) - g_a) * lsq),
            );
            let d_lambda = (g_a * (p - pl - rl_)
                + g_ls
                + g_r * ((rl_ - rbar) / ls)
                + g_eta * (pl.cross(&(rbar - rl_)) + eta_l))
                * (2.0 * lam);
            sink.put1(Column::Input(iu + input::STIFFNESS), &d_lambda);
            sink.put3(
                Column::Input(iu + input::CMP_OFFSET),
                &(g_r * (lsq / ls) - (g_a + g_eta * skew(&pl)) * lsq),
            );
            sink.put3(Column::Input(iu + input::MOMENT), &(g_eta * lsq));
        }
    }

    /// `F_x`, `F_u` from the forward pass in `data` (which must hold `(x,
    /// u)`), on the entries of the pattern; the others are left as they are.
    fn derivatives(
        &self,
        x: &[f64],
        u: &[f64],
        data: &TransitionData,
        fx: &mut DMatrix<f64>,
        fu: &mut DMatrix<f64>,
    ) {
        let layout = self.layout;
        assert_eq!(fx.shape(), (layout.ndx(), layout.ndx()), "F_x shape");
        assert_eq!(fu.shape(), (layout.ndx(), layout.nu()), "F_u shape");
        let (xs, us) = (StateView::new(x), InputView::new(u));
        let m = self.robot.mass;
        let tau = us.duration();
        let (a0, rbar, etabar, ls) = (
            data.aggregates.com_acceleration,
            data.aggregates.cmp_offset,
            data.aggregates.moment,
            data.aggregates.stiffness_sq,
        );
        let v = xs.com_velocity();
        let rbar_skew = skew(&rbar);

        // D_n = ∂δ_n/∂(θ, y), backward through the stages (the sub-step
        // boundaries' D_i are the forward mode's, for `boundary_jacobian`).
        let d = &self.final_substep_jacobian(v, tau, data);
        let agg = &data.aggregates;

        // G = ∂(p', θ', v', L')/∂(θ, y).
        let h = &data.end.with_slopes();
        let dv = v * h.cm1 + a0 * h.s1;
        let v_next = v + dv;
        let mut g = CentroidalJacobian::zeros();
        let eye = Matrix3::identity();
        let (rp, rt, rv, rl) = (
            tangent::COM,
            tangent::BASE,
            tangent::COM_VELOCITY,
            tangent::ANGULAR_MOMENTUM,
        );
        let mut put =
            |r: usize, c: usize, blk: &Matrix3<f64>| g.fixed_view_mut::<3, 3>(r, c).copy_from(blk);
        put(rp, col::P, &eye);
        put(rp, col::V, &(eye * h.s1));
        put(rp, col::A0, &(eye * h.c2));
        put(rv, col::V, &(eye * h.c));
        put(rv, col::A0, &(eye * h.s1));
        put(rl, col::L, &eye);
        put(rl, col::V, &(rbar_skew * (-m * h.cm1)));
        put(rl, col::A0, &(rbar_skew * (-m * h.s1)));
        put(rl, col::RBAR, &(skew(&dv) * m));
        put(rl, col::ETA, &(eye * (m * tau)));
        let dv_dls = v * h.dc_dls + a0 * h.ds1_dls;
        let dv_dtau = v * (ls * h.s1) + a0 * h.c;
        let mut put_col =
            |r: usize, c: usize, w: &Vector3<f64>| g.fixed_view_mut::<3, 1>(r, c).copy_from(w);
        put_col(rp, col::LAMBDA_SQ, &(v * h.ds1_dls + a0 * h.dc2_dls));
        put_col(rp, col::TAU, &v_next);
        put_col(rv, col::LAMBDA_SQ, &dv_dls);
        put_col(rv, col::TAU, &dv_dtau);
        put_col(rl, col::LAMBDA_SQ, &(dv_dls.cross(&rbar) * m));
        put_col(rl, col::TAU, &((dv_dtau.cross(&rbar) + etabar) * m));
        g.fixed_view_mut::<3, { col::N }>(rt, 0).copy_from(d);

        // Chain through ∂y/∂(x, u), writing blocks of F_x, F_u (the zeros
        // outside the pattern are the caller's: `zero_jacobians`).
        self.chain(x, u, agg, &g, &mut DenseRows { fx, fu });
        fx[(tangent::TIME, tangent::TIME)] = 1.0;
        fu[(tangent::TIME, input::DURATION)] = 1.0;

        for e in 0..layout.n_ends {
            // End rows.
            let (tx, iu) = (layout.tangent_end(e), layout.input_end(e));
            let (ve, we) = (us.end_velocity(e), us.end_angular_velocity(e));
            let rp_l = tx + tangent::END_POSITION;
            let rq_l = tx + tangent::END_ORIENTATION;
            put_block(fx, rp_l, rp_l, &eye);
            put_block(fu, rp_l, iu + input::VELOCITY, &(eye * tau));
            put_block(fu, rp_l, input::DURATION, &ve);
            let rot = we * tau;
            put_block(fx, rq_l, rq_l, &so3::rotation_matrix(&so3::exp(&rot)));
            put_block(
                fu,
                rq_l,
                iu + input::ANGULAR_VELOCITY,
                &(so3::left_jacobian(&rot) * tau),
            );
            put_block(fu, rq_l, input::DURATION, &we);
        }
    }
}

#[cfg(test)]
mod tests {
    //! Guards: the stage Jacobian's structured products are bitwise
    //! nalgebra's full products (up to the sign of an exact zero) on the
    //! inputs the stages see: a zero CoM position block in `D`, non-zero
    //! entries elsewhere.

    use super::*;

    fn value(i: usize) -> f64 {
        ((i as f64) * 0.618_033_988_75 + 0.1).sin() * (1.0 + (i % 7) as f64)
    }

    fn matrix(seed: usize) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| value(seed + 3 * i + j))
    }

    fn jacobian(seed: usize) -> SubstepJacobian {
        SubstepJacobian::from_fn(|i, j| {
            if (col::P..col::P + 3).contains(&j) {
                0.0
            } else {
                value(seed + 100 + col::N * i + j)
            }
        })
    }

    #[test]
    fn the_structured_products_are_bitwise_the_full_ones() {
        // Bitwise, but for the sign of an exact zero (`-0.0 == 0.0`): the
        // full product's zero column sums to −0 where a row of `a` is negative.
        #[allow(clippy::float_cmp)]
        let same = |x: &[f64], y: &[f64]| {
            x.iter()
                .zip(y)
                .all(|(p, q)| p.to_bits() == q.to_bits() || (*p == 0.0 && *q == 0.0))
        };
        for seed in 0..200 {
            let (a, b) = (matrix(seed), matrix(seed + 50));
            let v = Vector3::new(value(seed + 7), value(seed + 11), value(seed + 13));
            assert!(same(
                times_skew(&a, &v).as_slice(),
                (a * skew(&v)).as_slice()
            ));
            let (d, e) = (jacobian(seed), jacobian(seed + 1));
            let one = rotation_product(&a, &d, None);
            assert!(same(one.as_slice(), (a * d).as_slice()), "a d, seed {seed}");
            let two = rotation_product(&a, &d, Some((&b, &e)));
            assert!(
                same(two.as_slice(), (a * d + b * e).as_slice()),
                "a d + b e, seed {seed}"
            );
        }
    }

    /// Guards the shortcuts for a diagonal `I⁻¹` and a zero `L̂`: the next
    /// state, `F_x` and `F_u` equal (value for value) those of the full
    /// products, at sampled points with the samples' robot made diagonal
    /// and its offset zero.
    #[test]
    fn the_diagonal_inertia_shortcut_changes_no_value() {
        use crate::check::TransitionSampler;
        let mut sampler = TransitionSampler::new(5, 2);
        for _ in 0..100 {
            let s = sampler.next_sample();
            let mut robot = s.robot;
            robot.inertia = Matrix3::from_diagonal(&robot.inertia.diagonal());
            robot.momentum_offset = Vector3::zeros();
            let fast = Sbcd::new(robot, s.params, 2).unwrap();
            assert!(fast.inertia_inv_diagonal.is_some() && fast.momentum_offset_zero);
            let full = Sbcd {
                inertia_inv_diagonal: None,
                momentum_offset_zero: false,
                ..fast.clone()
            };
            let layout = fast.layout();
            let run = |model: &Sbcd| {
                let mut data = model.create_data();
                let mut next = vec![0.0; layout.nx()];
                let mut fx = DMatrix::zeros(layout.ndx(), layout.ndx());
                let mut fu = DMatrix::zeros(layout.ndx(), layout.nu());
                model.step_with_jacobians(&s.x, &s.u, &mut data, &mut next, &mut fx, &mut fu);
                (next, fx, fu)
            };
            #[allow(clippy::float_cmp)]
            let same = |a: &[f64], b: &[f64]| a == b;
            let (a, b) = (run(&fast), run(&full));
            assert!(same(&a.0, &b.0), "next state");
            assert!(same(a.1.as_slice(), b.1.as_slice()), "F_x");
            assert!(same(a.2.as_slice(), b.2.as_slice()), "F_u");
        }
    }

    /// Guards the value-only evaluation: the slopes it leaves for the
    /// derivative pass match central differences of its values in `λ̄²`, on
    /// the series and on the closed form.
    #[test]
    fn the_hyperbolic_slopes_follow_the_values() {
        for (ls, delta) in [(9.0, 0.1), (9.0, 0.6), (30.0, 0.05), (30.0, 1.2)] {
            let h = HyperbolicValues::new(ls, delta).with_slopes();
            let e = 1e-6 * ls;
            let (p, m) = (
                HyperbolicValues::new(ls + e, delta),
                HyperbolicValues::new(ls - e, delta),
            );
            let close = |slope: f64, plus: f64, minus: f64| {
                let fd = (plus - minus) / (2.0 * e);
                (slope - fd).abs() <= 1e-6 * slope.abs().max(1e-3)
            };
            assert!(close(h.dc_dls, p.c, m.c), "∂C/∂λ̄² at {ls}, {delta}");
            assert!(close(h.ds1_dls, p.s1, m.s1), "∂s₁/∂λ̄² at {ls}, {delta}");
            assert!(close(h.dc2_dls, p.c2, m.c2), "∂c₂/∂λ̄² at {ls}, {delta}");
        }
    }

    /// Guards the reverse accumulation: `D_n` from the adjoint over the
    /// stages equals the forward mode's last `D_n` to 1e-13 (of the
    /// largest entry) at the derivative sampler's points, both schemes.
    #[test]
    fn the_reverse_and_the_forward_accumulation_agree() {
        use crate::check::TransitionSampler;
        // The sampler takes each scheme with one and with ten sub-steps in turn.
        let mut sampler = TransitionSampler::new(7, 2);
        for _ in 0..400 {
            let s = sampler.next_sample();
            let model = Sbcd::new(s.robot, s.params, 2).unwrap();
            let mut data = model.create_data();
            let mut next = vec![0.0; model.layout().nx()];
            model.step(&s.x, &s.u, &mut data, &mut next);
            let v = StateView::new(&s.x).com_velocity();
            let tau = InputView::new(&s.u).duration();
            let reverse = model.final_substep_jacobian(v, tau, &data);
            model.substep_jacobians(&s.x, &s.u, &mut data);
            let forward = data.substep_jacobians[s.params.rotation_substeps];
            let scale = forward.amax().max(1.0);
            let error = (reverse - forward).amax();
            assert!(
                error <= 1e-13 * scale,
                "{:?}, {} sub-steps: |reverse − forward| = {error:e} of {scale:e}",
                s.params.rotation_scheme,
                s.params.rotation_substeps
            );
        }
    }
}
