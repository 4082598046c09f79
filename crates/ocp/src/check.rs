//! Finite-difference checks of the OCP's hand-derived derivatives: the cost
//! gradients and Gauss-Newton Hessians, and the constraint Jacobians.
//!
//! Each sample builds a one-interval problem with a random surface (any
//! normal), random contacts per end, random references and weights, and
//! evaluates it at a point of [`TransitionSampler`] (flight, one and two
//! ends loaded, any orientations). Gradients and constraint Jacobians are
//! compared with [`fd_jacobian`] of the values, perturbing states on the
//! manifold. The Gauss-Newton Hessian is exact where every residual is
//! linear in the perturbation; the orientation residuals `Log(q q_ref⁻¹)`
//! are linear to second order at `q = q_ref`, so Hessians are compared with
//! the finite-difference Jacobian of the analytic gradient at a point whose
//! orientations equal the reference's.
//!
//! The clearance rows need a swing, which a one-interval problem does not
//! hold: each sample also makes its problem a swing of three intervals with
//! a tread and a wall placed at hard points of end 0's lifted path at one
//! clearance sample (near the plane, an edge, a vertex, inside the solid),
//! and compares that sample's rows in the middle interval.
//!
//! The orientation error `Log(q q_ref⁻¹)` flips sign where the rotation
//! between `q` and `q_ref` passes π, so the tracking cost has a ridge there
//! (its gradient jumps; the value is continuous). The check's domain keeps
//! every orientation error at most [`MAX_ORIENTATION_ERROR`] from the
//! reference: references are redrawn until they are.

use nalgebra::{DMatrix, DVector, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sbcd_solver::{CompactJacobian, KnotDerivatives, Problem};

use crate::{
    BarrierParams, ContactSequence, EndLimits, Extent, Limits, OcpDefinition, SbcdKnotData,
    SbcdProblem, Surface, Weights,
};
use sbcd_model::check::{DEFAULT_STEP, DerivativeReport, TransitionSampler, fd_jacobian};
use sbcd_model::layout::{Layout, input, point};

/// Largest rotation angle between a sampled orientation and its reference
/// (rad): the cost is not differentiable at π (see the module docs).
pub const MAX_ORIENTATION_ERROR: f64 = std::f64::consts::PI - 0.01;

/// Whether every orientation of `x` is within [`MAX_ORIENTATION_ERROR`] of `reference`'s.
fn orientations_near(layout: &Layout, x: &[f64], reference: &[f64]) -> bool {
    let angle = |at: usize| {
        let q = sbcd_model::layout::read_quat(x, at);
        let r = sbcd_model::layout::read_quat(reference, at);
        sbcd_model::so3::log(&(q * r.inverse())).norm()
    };
    std::iter::once(point::BASE)
        .chain((0..layout.n_ends).map(|l| layout.point_end(l) + point::END_ORIENTATION))
        .all(|at| angle(at) <= MAX_ORIENTATION_ERROR)
}

fn random_problem(
    rng: &mut StdRng,
    sampler: &mut TransitionSampler,
    layout: &Layout,
) -> (SbcdProblem, DVector<f64>, DVector<f64>) {
    let at = sampler.next_sample();
    let mut draw_reference = || loop {
        let r = sampler.next_sample();
        if orientations_near(layout, &at.x, &r.x) {
            return r;
        }
    };
    let reference = draw_reference();
    let terminal = draw_reference();
    let normal = Vector3::new(
        rng.random_range(-0.5..0.5),
        rng.random_range(-0.5..0.5),
        1.0,
    )
    .normalize();
    // A rectangle around the origin, most of the time, so that the extent
    // rows are checked too.
    let (half_x, half_y) = (rng.random_range(0.1..2.0), rng.random_range(0.1..2.0));
    let extent = rng.random_bool(0.8).then(|| Extent {
        vertices: vec![
            Vector2::new(-half_x, -half_y),
            Vector2::new(half_x, -half_y),
            Vector2::new(half_x, half_y),
            Vector2::new(-half_x, half_y),
        ],
        margin: rng.random_range(0.0..0.05),
    });
    let surface = Surface {
        origin: Vector3::new(
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.2..0.2),
        ),
        normal,
        extent,
    };
    let contacts = ContactSequence {
        rows: vec![
            (0..layout.n_ends)
                .map(|_| rng.random_bool(0.6).then_some(0))
                .collect(),
        ],
    };
    let ends = (0..layout.n_ends)
        .map(|l| EndLimits {
            name: format!("end{l}"),
            box_min: Vector3::new(-0.4, -0.35, -0.9),
            box_max: Vector3::new(0.4, 0.35, -0.5),
            cop_x: [-0.1, 0.1],
            cop_y: [-0.05, 0.05],
        })
        .collect();
    let mut random_weights = |n: usize| DVector::from_fn(n, |_, _| rng.random_range(0.1..10.0));
    let weights = Weights {
        state: random_weights(layout.ndx()),
        input: random_weights(layout.nu()),
        terminal_state: random_weights(layout.ndx()),
    };
    let definition = OcpDefinition {
        robot: at.robot,
        params: at.params,
        surfaces: vec![surface],
        ends,
        limits: Limits {
            duration: [0.4, 10.0],
            stiffness_max: 50.0,
            friction: rng.random_range(0.3..1.0),
            torsion: 0.6,
            friction_smoothing: 1e-3,
        },
        barrier: BarrierParams::fixed(1.0, 1e-4),
        complementarity_weight: rng.random_range(1.0..30.0),
        contacts,
        initial_state: DVector::from_column_slice(&at.x),
        reference_states: vec![
            DVector::from_column_slice(&reference.x),
            DVector::from_column_slice(&terminal.x),
        ],
        reference_inputs: vec![DVector::from_column_slice(&reference.u)],
        weights,
    };
    let mut problem = SbcdProblem::new(definition).expect("sampled problems are valid");
    problem.set_interior_rows(true);
    // Half the samples are a remainder, a replan inside its phase: its
    // hull pieces are the phase's, clipped (`sbcd_model::hull`), before
    // and past the phase's midpoint (`e < τ`, `e > τ` with two pieces),
    // twice the differences' first step (`4 DEFAULT_STEP`) from the kink
    // `e = τ`, where a piece boundary leaves the start.
    if rng.random_bool(0.5) {
        let tau = at.u[input::DURATION];
        let gap = 8.0 * DEFAULT_STEP;
        let elapsed = if tau > 2.0 * gap && rng.random_bool(0.5) {
            rng.random_range(0.01 * tau..tau - gap)
        } else {
            tau + gap + rng.random_range(0.0..2.0 * tau)
        };
        problem
            .set_first_interval_elapsed(elapsed)
            .expect("a finite, positive phase clock");
    }
    (
        problem,
        DVector::from_column_slice(&at.x),
        DVector::from_column_slice(&at.u),
    )
}

/// Copies the orientations of `from` into `x` (so orientation errors vanish).
fn copy_orientations(layout: &Layout, from: &DVector<f64>, x: &mut DVector<f64>) {
    let mut copy = |at: usize| {
        for i in 0..4 {
            x[at + i] = from[at + i];
        }
    };
    copy(point::BASE);
    for l in 0..layout.n_ends {
        copy(layout.point_end(l) + point::END_ORIENTATION);
    }
}

/// A random terminal value: the centre's offset from the reference
/// (rotations up to 0.5 rad), a gradient, and a symmetric positive
/// definite Hessian `A Aᵀ / ndx + 0.1 I`.
fn random_terminal_value(
    rng: &mut StdRng,
    layout: &Layout,
) -> (DVector<f64>, DVector<f64>, DMatrix<f64>) {
    let ndx = layout.ndx();
    let offset = DVector::from_fn(ndx, |_, _| rng.random_range(-0.3..0.3));
    let gradient = DVector::from_fn(ndx, |_, _| rng.random_range(-2.0..2.0));
    let a = DMatrix::from_fn(ndx, ndx, |_, _| rng.random_range(-1.0..1.0));
    let hessian = &a * a.transpose() / ndx as f64 + DMatrix::identity(ndx, ndx) * 0.1;
    (offset, gradient, hessian)
}

/// Base finite-difference step of the friction rows.
const FRICTION_STEP: f64 = 1e-5;

/// Largest `λ̄τ` at which the friction rows inside the interval are
/// compared: their force moves with the state by up to `cosh(λ̄τ)` times
/// more than at the start (≈ 1.5e3 at the sampler's `λ̄τ = 8`), and near
/// the apex (curvature `1/ς`) no finite-difference step resolves that
/// (at `λ̄τ` up to 8 the best step, 1e-5, leaves 7.6e-6; 1e-6 leaves 5e-5).
/// Their moment rows, linear in the same force, are compared everywhere.
const INTERIOR_FRICTION_MAX_LAMBDA_TAU: f64 = 4.0;

/// Whether the block `name` is compared: every block but the box samples
/// other than the first two, the middle one and the last (the same code
/// at another sub-step boundary, whose Jacobians the model's check compares
/// at the first, the middle and the end).
fn is_checked_box_sample(name: &str) -> bool {
    let Some(j) = name
        .split_once(".box_at[")
        .and_then(|(_, rest)| rest.strip_suffix(']'))
        .and_then(|j| j.parse::<usize>().ok())
    else {
        return true;
    };
    let m = crate::constraint::BOX_SAMPLES;
    j <= 1 || j == m / 2 || j + 1 == m
}

/// Base finite-difference step of the clearance rows: their hard points
/// lie at least [`CLEARANCE_NEAREST`] from a kink of the solid's distance,
/// which no step of Ridders' tableau then straddles.
const CLEARANCE_STEP: f64 = 1e-5;

/// How near the clearance check's hard points come to a surface, an edge
/// or a vertex (m), and to the kink `a = b` inside a solid.
const CLEARANCE_NEAREST: f64 = 2e-3;

/// A distance in `±[CLEARANCE_NEAREST, 0.05]` m, either sign.
fn near_distance(rng: &mut StdRng) -> f64 {
    let d = rng.random_range(CLEARANCE_NEAREST..0.05);
    if rng.random_bool(0.5) { d } else { -d }
}

/// A surface of normal `normal` placed so that `point` lies at a hard point
/// of its solid ([`Surface::solid_distance`]): within 5 cm of the plane,
/// and over the polygon's face, beside one of its edges or beside a vertex,
/// within 5 cm of it, on either side (inside the solid too).
fn surface_near(rng: &mut StdRng, normal: Vector3<f64>, point: &Vector3<f64>) -> Surface {
    let (half_x, half_y) = (rng.random_range(0.1..0.5), rng.random_range(0.1..0.5));
    let height = near_distance(rng);
    let (u, w) = match rng.random_range(0..3) {
        // Over the face (or inside the solid away from its kink a = b).
        0 => loop {
            let b = -rng.random_range(CLEARANCE_NEAREST..0.05);
            if (height - b).abs() >= CLEARANCE_NEAREST {
                break (half_x + b, rng.random_range(-0.5..0.5) * half_y);
            }
        },
        // Beside the +x edge.
        1 => (
            half_x + rng.random_range(CLEARANCE_NEAREST..0.05),
            rng.random_range(-0.5..0.5) * half_y,
        ),
        // Beside the (+x, +y) vertex.
        _ => (
            half_x + rng.random_range(CLEARANCE_NEAREST..0.05),
            half_y + rng.random_range(CLEARANCE_NEAREST..0.05),
        ),
    };
    let mut surface = Surface {
        origin: Vector3::zeros(),
        normal: normal.normalize(),
        extent: Some(Extent {
            vertices: vec![
                Vector2::new(-half_x, -half_y),
                Vector2::new(half_x, -half_y),
                Vector2::new(half_x, half_y),
                Vector2::new(-half_x, half_y),
            ],
            margin: 0.0,
        }),
    };
    let frame = surface.frame();
    surface.origin = point - frame.column(2) * height - frame.column(0) * u - frame.column(1) * w;
    surface
}

/// The problem of `base` made a swing of three intervals (every end in
/// contact with surface 0, in the air, in contact again), with two more
/// surfaces, a tread (normal near world z) and a wall (horizontal normal),
/// placed at hard points of end 0's lifted path at a random clearance
/// sample `j` of the middle interval, where `(x, u)` is then evaluated;
/// returns the problem and `j`.
fn swing_problem(
    rng: &mut StdRng,
    base: &SbcdProblem,
    x: &[f64],
    u: &[f64],
) -> (SbcdProblem, usize) {
    use crate::constraint::{CLEARANCE_SAMPLES, clearance_fraction};
    let layout = base.layout();
    let mut definition = base.definition().clone();
    let n = layout.n_ends;
    definition.contacts = ContactSequence {
        rows: vec![vec![Some(0); n], vec![None; n], vec![Some(0); n]],
    };
    let (state, inputs) = (
        sbcd_model::layout::StateView::new(x),
        sbcd_model::layout::InputView::new(u),
    );
    let j = rng.random_range(0..CLEARANCE_SAMPLES);
    let r = clearance_fraction(j);
    let swing = sbcd_model::SwingInterval::of_knots(1, 2, 1);
    let lifted = state.end_position(0)
        + inputs.end_velocity(0) * (r * inputs.duration())
        + Vector3::z() * swing.lift(definition.params.swing_height, r);
    let tilt = Vector3::new(
        rng.random_range(-0.3..0.3),
        rng.random_range(-0.3..0.3),
        1.0,
    );
    let angle = rng.random_range(0.0..std::f64::consts::TAU);
    let wall = Vector3::new(angle.cos(), angle.sin(), 0.0);
    definition.surfaces.push(surface_near(rng, tilt, &lifted));
    definition.surfaces.push(surface_near(rng, wall, &lifted));
    definition.reference_states = vec![definition.reference_states[0].clone(); 4];
    definition.reference_inputs = vec![definition.reference_inputs[0].clone(); 3];
    let mut problem = SbcdProblem::new(definition).expect("sampled problems are valid");
    problem.set_interior_rows(true);
    (problem, j)
}

/// Compares the Jacobian of the clearance rows at the hard point of
/// [`swing_problem`] (end 0, its sample `j`, every surface) with finite
/// differences. The other samples' points lie anywhere, and may come
/// closer to a kink than any step resolves.
fn check_clearance(
    report: &mut DerivativeReport,
    rng: &mut StdRng,
    base: &SbcdProblem,
    x: &DVector<f64>,
    u: &DVector<f64>,
) {
    let (problem, hard) = swing_problem(rng, base, x.as_slice(), u.as_slice());
    let hard = format!("ends[0].clearance[{hard}]");
    let layout = problem.layout();
    let (nx, ndx, nu, nc) = (
        layout.nx(),
        layout.ndx(),
        layout.nu(),
        problem.num_constraints(1),
    );
    let mut data = problem.create_knot_data(1);
    let mut d = KnotDerivatives::zeros(ndx, nu, nc);
    problem.linearize(1, x, u, &mut data, &mut d);
    let (mut g, mut xp, mut up) = (DVector::zeros(nc), DVector::zeros(nx), u.clone());
    let rows = problem.constraint_context().row_layout();
    let (tangent_fields, input_fields) = (layout.tangent_fields(), layout.input_fields());
    for block in rows
        .blocks()
        .into_iter()
        .filter(|b| b.kind == crate::constraint::RowKind::Clearance && b.name == hard)
    {
        let span = block.first..block.first + block.count;
        let group = vec![(block.name.clone(), 0, block.count)];
        let mut fd = DMatrix::zeros(block.count, ndx);
        fd_jacobian(
            &vec![CLEARANCE_STEP; ndx],
            |delta, out| {
                problem.integrate(x, &DVector::from_column_slice(delta), &mut xp);
                problem.constraints(1, &xp, u, &mut data, &mut g);
                out.copy_from_slice(&g.as_slice()[span.clone()]);
            },
            &mut fd,
        );
        let analytic = d.constraint_x.rows(block.first, block.count).into_owned();
        report.record_blocks("constraint_x", &analytic, &fd, &group, &tangent_fields);
        let mut fd = DMatrix::zeros(block.count, nu);
        fd_jacobian(
            &vec![CLEARANCE_STEP; nu],
            |delta, out| {
                for i in 0..nu {
                    up[i] = u[i] + delta[i];
                }
                problem.constraints(1, x, &up, &mut data, &mut g);
                out.copy_from_slice(&g.as_slice()[span.clone()]);
            },
            &mut fd,
        );
        let analytic = d.constraint_u.rows(block.first, block.count).into_owned();
        report.record_blocks("constraint_u", &analytic, &fd, &group, &input_fields);
    }
}

/// Named runs of constraint rows, those inside the interval included:
/// `(name, first row, count)`, with `extent_rows` extent rows per end.
pub fn constraint_fields(
    n_ends: usize,
    extent_rows: usize,
    surfaces: usize,
) -> Vec<(String, usize, usize)> {
    crate::constraint::RowLayout {
        n_ends,
        extent_rows,
        interior: true,
        surfaces,
    }
    .blocks()
    .into_iter()
    .map(|b| (b.name, b.first, b.count))
    .collect()
}

/// Records how far the compact Jacobians of `problem`'s knot 0
/// ([`Problem::compact_rows`], what the solver asks `linearize` for) are
/// from the rows of its full Jacobian `full` (block
/// `constraint_compact[box samples]`), and how far the rest is from the
/// full Jacobian, with zeros in the compact rows and their mirrored upper
/// rows, and zeros in the full rows off the compact columns
/// (`constraint_compact[rest]`). Both are the same numbers: 0.
fn check_compact_rows(
    report: &mut DerivativeReport,
    problem: &SbcdProblem,
    x: &DVector<f64>,
    u: &DVector<f64>,
    full: &KnotDerivatives,
) {
    let Some(compact) = problem.compact_rows(0) else {
        return;
    };
    let (ndx, nu, nc) = (full.cost_x.len(), full.cost_u.len(), full.constraint.len());
    let (nr, ncols) = (compact.rows.len(), compact.columns.len());
    let mut d = KnotDerivatives {
        compact: CompactJacobian::with_capacity(nr, ncols),
        ..KnotDerivatives::zeros(ndx, nu, nc)
    };
    d.compact.set_shape(Some(compact));
    let mut data = problem.create_knot_data(0);
    let mut next = DVector::zeros(problem.state_size());
    problem.step(0, x, u, &mut data, &mut next);
    problem.linearize(0, x, u, &mut data, &mut d);
    let entry = |d: &KnotDerivatives, r: usize, c: usize| {
        if c < ndx {
            d.constraint_x[(r, c)]
        } else {
            d.constraint_u[(r, c - ndx)]
        }
    };
    let analytic = DMatrix::from_fn(nr, ncols, |i, j| d.compact.get(i, j));
    let reference = DMatrix::from_fn(nr, ncols, |i, j| {
        entry(full, compact.rows[i], compact.columns[j])
    });
    let rows = [("box samples".to_string(), 0, nr)];
    let cols = [("columns".to_string(), 0, ncols)];
    report.record_blocks("constraint_compact", &analytic, &reference, &rows, &cols);
    let upper = |r: usize| {
        problem
            .mirrored_rows(0)
            .iter()
            .find(|p| (p.first + p.count..p.first + 2 * p.count).contains(&r))
            .map(|p| r - p.count)
    };
    let is_compact = |r: usize| compact.rows.binary_search(&r).is_ok();
    let mut rest = 0.0f64;
    for r in 0..nc {
        let left_out = is_compact(r) || upper(r).is_some_and(is_compact);
        for c in 0..ndx + nu {
            let want = if left_out { 0.0 } else { entry(full, r, c) };
            rest = rest.max((entry(&d, r, c) - want).abs());
            if left_out && compact.columns.binary_search(&c).is_err() {
                rest = rest.max(entry(full, r, c).abs());
            }
        }
    }
    report.record("constraint_compact[rest]", rest);
}

/// The terminal cost's gradient at `x`, analytic and by central
/// differences on the manifold (row vectors).
fn terminal_gradient(
    problem: &SbcdProblem,
    x: &DVector<f64>,
    u: &DVector<f64>,
    data: &mut SbcdKnotData,
    derivatives: &mut KnotDerivatives,
    xp: &mut DVector<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (knot, ndx) = (problem.horizon(), problem.tangent_size());
    problem.linearize(knot, x, u, data, derivatives);
    let mut fd = DMatrix::zeros(1, ndx);
    fd_jacobian(
        &vec![DEFAULT_STEP; ndx],
        |delta, out| {
            problem.integrate(x, &DVector::from_column_slice(delta), xp);
            out[0] = problem.cost(knot, xp, u, data);
        },
        &mut fd,
    );
    (
        DMatrix::from_row_slice(1, ndx, derivatives.cost_x.as_slice()),
        fd,
    )
}

/// Checks the OCP's derivatives at `samples` random points drawn from `seed`.
pub fn check_ocp(samples: usize, seed: u64) -> DerivativeReport {
    let layout = Layout::new(2);
    let (nx, ndx, nu) = (layout.nx(), layout.ndx(), layout.nu());
    let mut rng = StdRng::seed_from_u64(seed ^ 0x05bc_d0c9);
    let mut sampler = TransitionSampler::new(seed.wrapping_add(17), layout.n_ends);
    let mut report = DerivativeReport::default();
    let tangent_fields = layout.tangent_fields();
    let input_fields = layout.input_fields();
    let value_field = vec![("value".to_string(), 0, 1)];
    let mut d_terminal = KnotDerivatives::zeros(ndx, nu, 0);
    let mut xp = DVector::zeros(nx);
    let mut up = DVector::zeros(nu);
    for _ in 0..samples {
        let (problem, x, u) = random_problem(&mut rng, &mut sampler, &layout);
        // The rows of this sample's problem (a surface without an extent
        // has no extent rows, which moves the rows after them).
        let nc = problem.num_constraints(0);
        let extent_rows = problem.extent_rows();
        let row_fields = constraint_fields(
            layout.n_ends,
            extent_rows,
            problem.definition().surfaces.len(),
        );
        let mut d = KnotDerivatives::zeros(ndx, nu, nc);
        let mut g = DVector::zeros(nc);
        let lambda_tau = problem
            .model()
            .aggregates(x.as_slice(), u.as_slice())
            .stiffness
            * u[0];
        let mut data = problem.create_knot_data(0);
        let mut next = DVector::zeros(nx);
        problem.step(0, &x, &u, &mut data, &mut next);
        problem.linearize(0, &x, &u, &mut data, &mut d);

        // Gradients.
        let mut fd = DMatrix::zeros(1, ndx);
        fd_jacobian(
            &vec![DEFAULT_STEP; ndx],
            |delta, out| {
                problem.integrate(&x, &DVector::from_column_slice(delta), &mut xp);
                out[0] = problem.cost(0, &xp, &u, &mut data);
            },
            &mut fd,
        );
        let analytic = DMatrix::from_row_slice(1, ndx, d.cost_x.as_slice());
        report.record_blocks("cost_x", &analytic, &fd, &value_field, &tangent_fields);
        let mut fd = DMatrix::zeros(1, nu);
        fd_jacobian(
            &vec![DEFAULT_STEP; nu],
            |delta, out| {
                for i in 0..nu {
                    up[i] = u[i] + delta[i];
                }
                out[0] = problem.cost(0, &x, &up, &mut data);
            },
            &mut fd,
        );
        let analytic = DMatrix::from_row_slice(1, nu, d.cost_u.as_slice());
        report.record_blocks("cost_u", &analytic, &fd, &value_field, &input_fields);

        // Constraint Jacobians, one group of rows at a time so that each
        // group's step adapts to its own gain. The friction cone's apex is
        // rounded over only ς = 1e-3 N: its step moves forces by far less.
        for (name, first, count) in &row_fields {
            let interior_friction = name.contains("hull") && name.ends_with("friction");
            if interior_friction && lambda_tau > INTERIOR_FRICTION_MAX_LAMBDA_TAU {
                continue;
            }
            // The clearance rows are compared in a swing, at hard points
            // placed for them ([`check_clearance`]).
            if !is_checked_box_sample(name) || name.contains(".clearance[") {
                continue;
            }
            let step = if name.ends_with("friction") {
                FRICTION_STEP
            } else {
                DEFAULT_STEP
            };
            let rows = *first..first + count;
            let group = vec![(name.clone(), 0, *count)];
            let mut fd = DMatrix::zeros(*count, ndx);
            fd_jacobian(
                &vec![step; ndx],
                |delta, out| {
                    problem.integrate(&x, &DVector::from_column_slice(delta), &mut xp);
                    problem.constraints(0, &xp, &u, &mut data, &mut g);
                    out.copy_from_slice(&g.as_slice()[rows.clone()]);
                },
                &mut fd,
            );
            let analytic = d.constraint_x.rows(*first, *count).into_owned();
            report.record_blocks("constraint_x", &analytic, &fd, &group, &tangent_fields);
            let mut fd = DMatrix::zeros(*count, nu);
            fd_jacobian(
                &vec![step; nu],
                |delta, out| {
                    for i in 0..nu {
                        up[i] = u[i] + delta[i];
                    }
                    problem.constraints(0, &x, &up, &mut data, &mut g);
                    out.copy_from_slice(&g.as_slice()[rows.clone()]);
                },
                &mut fd,
            );
            let analytic = d.constraint_u.rows(*first, *count).into_owned();
            report.record_blocks("constraint_u", &analytic, &fd, &group, &input_fields);
        }

        // The box samples' compact Jacobians, which the solver takes.
        check_compact_rows(&mut report, &problem, &x, &u, &d);

        // The clearance rows, in a swing, at hard points of the solids.
        check_clearance(&mut report, &mut rng, &problem, &x, &u);

        // Gauss-Newton Hessians, where they are exact. They are the cost's,
        // which the rows do not enter: the rows inside the interval are
        // turned off here, so that no difference linearises them.
        let mut problem = problem;
        problem.set_interior_rows(false);
        let nc = problem.num_constraints(0);
        let mut d = KnotDerivatives::zeros(ndx, nu, nc);
        let mut x_aligned = x.clone();
        copy_orientations(
            &layout,
            &problem.definition().reference_states[0],
            &mut x_aligned,
        );
        problem.linearize(0, &x_aligned, &u, &mut data, &mut d);
        let mut gradient = KnotDerivatives::zeros(ndx, nu, nc);
        let mut fd = DMatrix::zeros(ndx, ndx);
        fd_jacobian(
            &vec![DEFAULT_STEP; ndx],
            |delta, out| {
                problem.integrate(&x_aligned, &DVector::from_column_slice(delta), &mut xp);
                problem.linearize(0, &xp, &u, &mut data, &mut gradient);
                out.copy_from_slice(gradient.cost_x.as_slice());
            },
            &mut fd,
        );
        report.record_blocks("cost_xx", &d.cost_xx, &fd, &tangent_fields, &tangent_fields);
        let mut fd = DMatrix::zeros(nu, nu);
        fd_jacobian(
            &vec![DEFAULT_STEP; nu],
            |delta, out| {
                for i in 0..nu {
                    up[i] = u[i] + delta[i];
                }
                problem.linearize(0, &x_aligned, &up, &mut data, &mut gradient);
                out.copy_from_slice(gradient.cost_u.as_slice());
            },
            &mut fd,
        );
        report.record_blocks("cost_uu", &d.cost_uu, &fd, &input_fields, &input_fields);

        // Terminal cost gradient.
        let (analytic, fd) =
            terminal_gradient(&problem, &x, &u, &mut data, &mut d_terminal, &mut xp);
        report.record_blocks(
            "terminal_cost_x",
            &analytic,
            &fd,
            &value_field,
            &tangent_fields,
        );

        // The terminal value (a quadratic model of a cost-to-go) in place
        // of the terminal tracking: its gradient and Gauss-Newton Hessian
        // at the sample.
        let hessian = loop {
            // Redrawn until the centre's orientations are near the sample's
            // (the cost has a ridge at π, see the module docs).
            let (offset, gradient, hessian) = random_terminal_value(&mut rng, &layout);
            problem
                .set_terminal_value(offset.as_slice(), gradient.as_slice(), &hessian)
                .expect("sampled terminal values are valid");
            let center = problem.terminal_value_center().expect("set");
            if orientations_near(&layout, x.as_slice(), center.as_slice()) {
                break hessian;
            }
        };
        let (analytic, fd) =
            terminal_gradient(&problem, &x, &u, &mut data, &mut d_terminal, &mut xp);
        report.record_blocks(
            "terminal_value_x",
            &analytic,
            &fd,
            &value_field,
            &tangent_fields,
        );
        // Its Gauss-Newton Hessian is `Jᵀ H J` with `J = ∂e/∂δx`, `e = x ⊖ centre`:
        // compared with `J` from finite differences of `e`.
        let center = problem
            .terminal_value_center()
            .expect("a terminal value is set")
            .clone();
        let mut error = DVector::zeros(ndx);
        let mut error_jacobian = DMatrix::zeros(ndx, ndx);
        fd_jacobian(
            &vec![DEFAULT_STEP; ndx],
            |delta, out| {
                problem.integrate(&x, &DVector::from_column_slice(delta), &mut xp);
                problem.difference(&center, &xp, &mut error);
                out.copy_from_slice(error.as_slice());
            },
            &mut error_jacobian,
        );
        let fd = error_jacobian.transpose() * &hessian * &error_jacobian;
        report.record_blocks(
            "terminal_value_xx",
            &d_terminal.cost_xx,
            &fd,
            &tangent_fields,
            &tangent_fields,
        );
        report.samples += 1;
    }
    report
}
