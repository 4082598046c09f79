//! The inequality constraints `g(x_k, u_k) ≥ 0` of one interval (docs/problem.md,
//! section 5) and their Jacobians.
//!
//! Rows, in order: the duration range (2), then per end the kinematic box in
//! the base frame (6), the stiffness range (2), the friction cone (1) and the
//! sole's moment bounds (6); then, when a surface has an extent, per end `E`
//! extent rows (`E` the most edges of any surface). All but the box concern
//! an end in contact; for an end in the air they are inactive (`g = 1`, zero
//! Jacobian), and so are the extent rows beyond its surface's edges.
//!
//! An extent row keeps the end inside edge `i` of its surface's polygon:
//! with `q = (x̂ᵀ(p_l − o), ŷᵀ(p_l − o))` the end in the surface frame, `n_i`
//! the edge's inward normal and `a_i` its first vertex,
//! `g = n_iᵀ (q − a_i) − margin ≥ 0`.
//!
//! Wrench rows use the world-frame wrench of end `l` at the interval's start,
//! `f = m λ² (p − p_l − r)`, `η = m λ² η̂`, expressed in the contact
//! surface's frame `S` (columns: tangent x, tangent y, normal):
//!
//! ```text
//! friction:  μ f_z − sqrt(f_x² + f_y² + ς²)                   ≥ 0
//! moments:   η_x − c_y,min f_z,  c_y,max f_z − η_x,
//!            η_y + c_x,max f_z, −c_x,min f_z − η_y,
//!            η_z + μ_z f_z,      μ_z f_z − η_z                 ≥ 0
//! ```
//!
//! where `η = c × f` for a centre of pressure `c` on the sole gives
//! `η_x = c_y f_z` and `η_y = −c_x f_z`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use sbcd_solver::KnotDerivatives;

use crate::contact::{ContactSequence, Surface};
use crate::definition::{EndLimits, Limits};
use sbcd_model::layout::{InputView, Layout, StateView, input, tangent};
use sbcd_model::so3;
use sbcd_model::wrench::{Wrench, WrenchJacobians, end_wrench, end_wrench_jacobians};

/// Rows for the duration range.
pub const DURATION_ROWS: usize = 2;
/// Rows per end: box 6, stiffness 2, friction 1, moments 6.
pub const ROWS_PER_END: usize = 15;
/// First box row within an end's block.
pub const BOX: usize = 0;
/// First stiffness row within an end's block.
pub const STIFFNESS: usize = 6;
/// The friction row within an end's block.
pub const FRICTION: usize = 8;
/// First moment row within an end's block.
pub const MOMENT: usize = 9;

/// Number of rows of an interval with `n_ends` ends and `extent_rows`
/// extent rows per end.
pub const fn rows(n_ends: usize, extent_rows: usize) -> usize {
    DURATION_ROWS + (ROWS_PER_END + extent_rows) * n_ends
}

/// First extent row of end `l` (after every end's block).
pub const fn extent_row(n_ends: usize, extent_rows: usize, l: usize) -> usize {
    DURATION_ROWS + ROWS_PER_END * n_ends + extent_rows * l
}

/// First row of end `l`'s block.
pub const fn end_row(l: usize) -> usize {
    DURATION_ROWS + ROWS_PER_END * l
}

/// The fixed data the rows need.
pub struct ConstraintContext<'a> {
    /// Layout of the state and input.
    pub layout: Layout,
    /// Robot mass (kg).
    pub mass: f64,
    /// Per-end kinematic and sole limits.
    pub ends: &'a [EndLimits],
    /// Duration, stiffness and contact limits.
    pub limits: &'a Limits,
    /// Contact sequence.
    pub contacts: &'a ContactSequence,
    /// Each surface's frame (columns: tangent x, tangent y, normal).
    pub surface_frames: &'a [Matrix3<f64>],
    /// The surfaces (their extents).
    pub surfaces: &'a [Surface],
    /// Extent rows per end: the most edges of any surface.
    pub extent_rows: usize,
    /// Seconds of interval 0 that ran before its knot (the phase clock,
    /// [`crate::SbcdProblem::set_first_interval_elapsed`]).
    pub first_interval_elapsed: f64,
}

impl ConstraintContext<'_> {
    /// Rows of one interval.
    pub fn rows(&self) -> usize {
        rows(self.layout.n_ends, self.extent_rows)
    }
}

/// Writes the rows of interval `interval` into `g` and, when given, their
/// Jacobians into `jacobians` (`∂g/∂x` is `rows × ndx`, `∂g/∂u` is
/// `rows × nu`; both are overwritten).
pub fn evaluate(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    x: &[f64],
    u: &[f64],
    g: &mut DVector<f64>,
    mut jacobians: Option<(&mut DMatrix<f64>, &mut DMatrix<f64>)>,
) {
    let layout = ctx.layout;
    let state = StateView::new(x);
    let inputs = InputView::new(u);
    if let Some((gx, gu)) = jacobians.as_mut() {
        gx.as_mut_slice().fill(0.0);
        gu.as_mut_slice().fill(0.0);
    }

    let tau = inputs.duration();
    let elapsed = if interval == 0 {
        ctx.first_interval_elapsed
    } else {
        0.0
    };
    let [tau_min, tau_max] = crate::problem::duration_range(ctx.limits.duration, elapsed);
    g[0] = tau - tau_min;
    g[1] = tau_max - tau;
    if let Some((_, gu)) = jacobians.as_mut() {
        gu[(0, input::DURATION)] = 1.0;
        gu[(1, input::DURATION)] = -1.0;
    }

    let com = state.com();
    let rotation = state.base().to_rotation_matrix().into_inner();
    for l in 0..layout.n_ends {
        let row = end_row(l);
        let limits = &ctx.ends[l];
        let end_position = state.end_position(l);
        let tg_end = layout.tangent_end(l) + tangent::END_POSITION;
        let iu = layout.input_end(l);

        // Kinematic box: box_min ≤ Rᵀ (p_l − p) ≤ box_max.
        let offset = end_position - com;
        let local = rotation.transpose() * offset;
        // Left perturbation of the base: ∂(Rᵀ d)/∂θ = Rᵀ [d×].
        let d_local_d_theta = rotation.transpose() * so3::skew(&offset);
        for i in 0..3 {
            g[row + BOX + i] = local[i] - limits.box_min[i];
            g[row + BOX + 3 + i] = limits.box_max[i] - local[i];
        }
        if let Some((gx, _)) = jacobians.as_mut() {
            for i in 0..3 {
                for j in 0..3 {
                    let rt = rotation[(j, i)];
                    gx[(row + BOX + i, tangent::COM + j)] = -rt;
                    gx[(row + BOX + i, tg_end + j)] = rt;
                    gx[(row + BOX + i, tangent::BASE + j)] = d_local_d_theta[(i, j)];
                    gx[(row + BOX + 3 + i, tangent::COM + j)] = rt;
                    gx[(row + BOX + 3 + i, tg_end + j)] = -rt;
                    gx[(row + BOX + 3 + i, tangent::BASE + j)] = -d_local_d_theta[(i, j)];
                }
            }
        }

        extent_rows(
            ctx,
            interval,
            l,
            &end_position,
            g,
            jacobians.as_mut().map(|(gx, _)| &mut **gx),
        );
        let Some(surface) = ctx.contacts.surface(interval, l) else {
            for i in STIFFNESS..ROWS_PER_END {
                g[row + i] = 1.0;
            }
            continue;
        };
        let frame = &ctx.surface_frames[surface];

        // Stiffness range.
        let stiffness = inputs.stiffness(l);
        let i_stiffness = iu + input::STIFFNESS;
        g[row + STIFFNESS] = stiffness;
        g[row + STIFFNESS + 1] = ctx.limits.stiffness_max - stiffness;
        if let Some((_, gu)) = jacobians.as_mut() {
            gu[(row + STIFFNESS, i_stiffness)] = 1.0;
            gu[(row + STIFFNESS + 1, i_stiffness)] = -1.0;
        }

        // The wrench at the interval's start, in the surface frame.
        let (wrench, d) = wrench_at_start(ctx.mass, &state, &inputs, l);
        let force = frame.transpose() * wrench.force;
        let moment = frame.transpose() * wrench.moment;

        // Friction cone, smoothed at its apex by ς.
        let mu = ctx.limits.friction;
        let radius = (force.x * force.x
            + force.y * force.y
            + ctx.limits.friction_smoothing * ctx.limits.friction_smoothing)
            .sqrt();
        g[row + FRICTION] = mu * force.z - radius;
        let dg_dforce_local = Vector3::new(-force.x / radius, -force.y / radius, mu);

        // Moments: each row is a·η_local + b·f_z.
        let [cx_min, cx_max] = limits.cop_x;
        let [cy_min, cy_max] = limits.cop_y;
        let mu_z = ctx.limits.torsion;
        let moment_rows: [(Vector3<f64>, f64); 6] = [
            (Vector3::x(), -cy_min),
            (-Vector3::x(), cy_max),
            (Vector3::y(), cx_max),
            (-Vector3::y(), -cx_min),
            (Vector3::z(), mu_z),
            (-Vector3::z(), mu_z),
        ];
        for (i, (a, b)) in moment_rows.iter().enumerate() {
            g[row + MOMENT + i] = a.dot(&moment) + b * force.z;
        }

        if let Some((gx, gu)) = jacobians.as_mut() {
            // ∂f/∂p = −∂f/∂p_l = −∂f/∂r = m λ² I and ∂η/∂η̂ = m λ² I.
            let mut put_force_row =
                |r: usize, dg_dforce: Vector3<f64>, dg_dmoment: Vector3<f64>| {
                    for j in 0..3 {
                        let along_force = d.force_position_gain * dg_dforce[j];
                        gx[(r, tangent::COM + j)] = along_force;
                        gx[(r, tg_end + j)] = -along_force;
                        gu[(r, iu + input::CMP_OFFSET + j)] = -along_force;
                        gu[(r, iu + input::MOMENT + j)] = d.moment_gain * dg_dmoment[j];
                    }
                    gu[(r, i_stiffness)] =
                        dg_dforce.dot(&d.force_stiffness) + dg_dmoment.dot(&d.moment_stiffness);
                };
            put_force_row(row + FRICTION, frame * dg_dforce_local, Vector3::zeros());
            let normal = frame.column(2).into_owned();
            for (i, (a, b)) in moment_rows.iter().enumerate() {
                put_force_row(row + MOMENT + i, normal * *b, frame * a);
            }
        }
    }
}

/// The extent rows of end `l` (inactive in the air, or beyond its surface's edges).
fn extent_rows(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    l: usize,
    end_position: &Vector3<f64>,
    g: &mut DVector<f64>,
    gx: Option<&mut DMatrix<f64>>,
) {
    if ctx.extent_rows == 0 {
        return;
    }
    let first = extent_row(ctx.layout.n_ends, ctx.extent_rows, l);
    for i in 0..ctx.extent_rows {
        g[first + i] = 1.0;
    }
    let Some(s) = ctx.contacts.surface(interval, l) else {
        return;
    };
    let Some(extent) = &ctx.surfaces[s].extent else {
        return;
    };
    let frame = &ctx.surface_frames[s];
    let (x_axis, y_axis) = (frame.column(0), frame.column(1));
    let relative = end_position - ctx.surfaces[s].origin;
    let local = nalgebra::Vector2::new(x_axis.dot(&relative), y_axis.dot(&relative));
    let tg_end = ctx.layout.tangent_end(l) + tangent::END_POSITION;
    let mut gx = gx;
    for i in 0..extent.vertices.len() {
        let (normal, point) = extent.edge(i);
        g[first + i] = normal.dot(&(local - point)) - extent.margin;
        if let Some(gx) = gx.as_deref_mut() {
            let gradient = x_axis * normal.x + y_axis * normal.y;
            for j in 0..3 {
                gx[(first + i, tg_end + j)] = gradient[j];
            }
        }
    }
}

/// End `l`'s world-frame wrench at the interval's start and its partials.
fn wrench_at_start(
    mass: f64,
    state: &StateView<'_>,
    inputs: &InputView<'_>,
    l: usize,
) -> (Wrench, WrenchJacobians) {
    let (com, end_position) = (state.com(), state.end_position(l));
    let (stiffness, cmp_offset, moment) =
        (inputs.stiffness(l), inputs.cmp_offset(l), inputs.moment(l));
    (
        end_wrench(mass, &com, &end_position, stiffness, &cmp_offset, &moment),
        end_wrench_jacobians(mass, &com, &end_position, stiffness, &cmp_offset, &moment),
    )
}

/// Adds the friction rows' concave curvature, `Σ_l μ_l ∇²(−ρ_l)` with
/// `ρ = sqrt(f_x² + f_y² + ς²)` in the surface frame, to the cost Hessian
/// blocks (`μ_l ≤ 0` are the barrier multipliers of the friction rows, so
/// the added term is positive semidefinite).
///
/// `∂²ρ/∂f_t² = (I − f_t f_tᵀ/ρ²)/ρ` on the tangential components; it is
/// ~`1/ς` at the apex, where the optimum of a standing robot sits (forces
/// nearly normal), and a Gauss-Newton model without it overshoots there.
/// The force's own curvature (`f` is quadratic in `λ`) is left out: it is
/// small and of either sign.
pub fn add_friction_curvature(
    ctx: &ConstraintContext<'_>,
    interval: usize,
    x: &[f64],
    u: &[f64],
    multipliers: &[f64],
    out: &mut KnotDerivatives,
) {
    let (cost_xx, cost_uu, cost_ux) = (&mut out.cost_xx, &mut out.cost_uu, &mut out.cost_ux);
    let layout = ctx.layout;
    let state = StateView::new(x);
    let inputs = InputView::new(u);
    for l in 0..layout.n_ends {
        let Some(surface) = ctx.contacts.surface(interval, l) else {
            continue;
        };
        let weight = -multipliers[end_row(l) + FRICTION];
        if weight <= 0.0 {
            continue;
        }
        let frame = &ctx.surface_frames[surface];
        let (wrench, d) = wrench_at_start(ctx.mass, &state, &inputs, l);
        let tangential = [frame.column(0).into_owned(), frame.column(1).into_owned()];
        let ft = [
            tangential[0].dot(&wrench.force),
            tangential[1].dot(&wrench.force),
        ];
        let smoothing = ctx.limits.friction_smoothing;
        let rho = (ft[0] * ft[0] + ft[1] * ft[1] + smoothing * smoothing).sqrt();
        let rho3 = rho * rho * rho;
        // weight · ∂²ρ/∂f_t², 2 × 2.
        let h = [
            [
                weight * (1.0 / rho - ft[0] * ft[0] / rho3),
                -weight * ft[0] * ft[1] / rho3,
            ],
            [
                -weight * ft[0] * ft[1] / rho3,
                weight * (1.0 / rho - ft[1] * ft[1] / rho3),
            ],
        ];
        // Columns of ∂f_t/∂(x, u) as (index, value), with f_t = S₂ᵀ f.
        let tg_end = layout.tangent_end(l) + tangent::END_POSITION;
        let iu = layout.input_end(l);
        let mut x_columns = [(0usize, [0.0f64; 2]); 6];
        let mut u_columns = [(0usize, [0.0f64; 2]); 4];
        for j in 0..3 {
            let along = [
                tangential[0][j] * d.force_position_gain,
                tangential[1][j] * d.force_position_gain,
            ];
            x_columns[j] = (tangent::COM + j, along);
            x_columns[3 + j] = (tg_end + j, [-along[0], -along[1]]);
            u_columns[j] = (iu + input::CMP_OFFSET + j, [-along[0], -along[1]]);
        }
        u_columns[3] = (
            iu + input::STIFFNESS,
            [
                tangential[0].dot(&d.force_stiffness),
                tangential[1].dot(&d.force_stiffness),
            ],
        );
        let quadratic = |a: &[f64; 2], b: &[f64; 2]| {
            a[0] * (h[0][0] * b[0] + h[0][1] * b[1]) + a[1] * (h[1][0] * b[0] + h[1][1] * b[1])
        };
        for (i, a) in &x_columns {
            for (j, b) in &x_columns {
                cost_xx[(*i, *j)] += quadratic(a, b);
            }
        }
        for (i, a) in &u_columns {
            for (j, b) in &u_columns {
                cost_uu[(*i, *j)] += quadratic(a, b);
            }
            for (j, b) in &x_columns {
                cost_ux[(*i, *j)] += quadratic(a, b);
            }
        }
    }
}
