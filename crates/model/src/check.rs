//! Finite-difference checks of every hand-derived derivative, used by the
//! tests and by `sbcd check-derivatives`.
//!
//! # Method
//!
//! [`fd_jacobian`] differentiates a map `g: δ ↦ out` (both in tangent
//! coordinates, so manifold functions are checked as `δ ↦ f(x ⊕ δ) ⊖ f(x)`)
//! by central differences `D(h) = (g(h e_j) − g(−h e_j))/(2h)` extrapolated
//! by Ridders' method: a Richardson tableau over steps shrinking by 1.4,
//! keeping the estimate whose estimated error (relative to max(1, |entry|))
//! is smallest, so that neither truncation nor rounding dominates. The
//! tableau of column `j` starts at `4 h_j / max(1, ‖D_j‖∞)`, where `h_j` is
//! the caller's step and `D_j` a pilot difference at `h_j`: every column then
//! moves the output by a few `h_j` whatever the local gain (`∂f/∂τ` grows
//! like `cosh(λ̄τ)`).
//!
//! An entry's error is `|analytic − fd| / max(1, min(|analytic|, |fd|))`,
//! and a block's error is the largest over its entries and all samples. A
//! non-finite error counts as infinite, never as a pass.
//!
//! # Sampled domain ([`TransitionSampler`])
//!
//! Physically meaningful states and inputs, and nothing else: the closed
//! form grows like `cosh(λ̄τ)`, so at `λ = 50 s⁻¹, τ = 3 s` (`λ̄τ ≈ 150`,
//! values ~1e65) no finite-difference reference can resolve the small
//! entries of a Jacobian whose other entries are ~1e65, and a base spinning
//! at thousands of rad/s turns by so many radians that rounding in `Exp`
//! alone exceeds the tolerance. Each sample draws:
//!
//! - a random robot: mass log-uniform in [1, 100] kg, inertia `Q diag(e) Qᵀ`
//!   with random `Q` and `e_i ∈ m · [0.005, 0.05]` kg m², momentum offset
//!   components in `±0.05 m`; `ε = 1e-6`; `n_div` 1 and 10 with each
//!   rotation scheme (midpoint, first order), in turn;
//! - a contact pattern, each with probability ¼: flight (all `λ_l = 0`,
//!   exactly), one end in contact, all ends, a random subset;
//! - `τ` log-uniform in [1e-4, 3] s; each contact stiffness log-uniform in
//!   [0.1, 50] s⁻¹, or with probability ¼ in [1e-6, 0.1] s⁻¹ (an end
//!   unloading, `λ → 0`), and capped so that `λ̄τ ≤ 8`;
//! - a length scale `s ≤ min(1.2, 60/Σλ_l²)` m (log-uniform over two
//!   decades; short legs for stiff springs, so spring forces stay within a
//!   few g): CoM `s·(±0.5, ±0.5, [0.5, 1.2])`, ends `s·(±0.5, ±0.5, ±0.1)`,
//!   CMP offsets `s·(±0.1)` per component, scaled moments `s·(±0.1)`;
//! - in half of the draws with `Σλ_l² ≥ 4`, the CoM placed where the springs
//!   nearly hold it (`|a₀| ≤ 0.02 λ̄`), the only way `λ̄τ` near 8 stays
//!   physical;
//! - CoM velocity `s_v·(±1)` m/s per component with `s_v` log-uniform in
//!   [1e-3, 1], momentum `±0.1 m` per component, end
//!   velocities `±1` m/s, end angular velocities `±3` rad/s, base and end
//!   orientations uniform on SO(3).
//!
//! A draw is kept only if the motion it produces is physical: `|a₀| ≤ 100`
//! m/s², `|v(τ)| ≤ 30` m/s and the base turns at `|ω_i| ≤ 30` rad/s at
//! every sub-step; otherwise it is redrawn. [`SampleCoverage`] reports what
//! the kept samples spanned.

use nalgebra::{DMatrix, Matrix3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::layout::{InputView, Layout, input, point, write_quat, write_vec3};
use crate::manifold;
use crate::robot::{ModelParams, Robot, RotationScheme};
use crate::so3;
use crate::transition::{BoundaryJacobian, Sbcd};

/// Default base step of [`fd_jacobian`].
pub const DEFAULT_STEP: f64 = 1e-3;

/// Step ratio between successive rows of the Ridders tableau.
const RIDDERS_RATIO: f64 = 1.4;
/// Largest number of step sizes tried per column.
const RIDDERS_STEPS: usize = 10;

/// Central-difference Jacobian of `g` at 0, extrapolated by Ridders'
/// method (Richardson on a decreasing sequence of steps, keeping the
/// estimate with the smallest estimated error).
///
/// `g(δ, out)` maps a perturbation `δ` (length `steps.len()`) to an output
/// of length `out.nrows()`; `steps[j]` is the base step of coordinate `j`
/// (see the module docs for the adaptive shrink). `out` must be
/// `n_out × steps.len()`.
pub fn fd_jacobian(steps: &[f64], mut g: impl FnMut(&[f64], &mut [f64]), out: &mut DMatrix<f64>) {
    let (n_out, n_in) = (out.nrows(), steps.len());
    assert_eq!(
        out.ncols(),
        n_in,
        "fd_jacobian: out has the wrong number of columns"
    );
    let mut delta = vec![0.0; n_in];
    let (mut plus, mut minus) = (vec![0.0; n_out], vec![0.0; n_out]);
    let mut central = |j: usize, h: f64, col: &mut [f64], g: &mut dyn FnMut(&[f64], &mut [f64])| {
        delta[j] = h;
        g(&delta, &mut plus);
        delta[j] = -h;
        g(&delta, &mut minus);
        delta[j] = 0.0;
        for i in 0..n_out {
            col[i] = (plus[i] - minus[i]) / (2.0 * h);
        }
    };
    // Error of one extrapolated column relative to max(1, |entry|).
    let scaled_diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .fold(0.0f64, |e, (x, y)| e.max((x - y).abs() / x.abs().max(1.0)))
    };
    // tableau[i][k]: extrapolation order i at step k.
    let mut tableau = vec![vec![vec![0.0; n_out]; RIDDERS_STEPS]; RIDDERS_STEPS];
    let mut best = vec![0.0; n_out];
    let ratio_sq = RIDDERS_RATIO * RIDDERS_RATIO;
    for j in 0..n_in {
        let mut h = steps[j];
        central(j, h, &mut tableau[0][0], &mut g);
        let gain = tableau[0][0].iter().fold(0.0f64, |a, c| a.max(c.abs()));
        if gain > 1.0 && gain.is_finite() {
            h /= gain;
        }
        // Start a little above the adapted step; the tableau walks down.
        h *= 4.0;
        central(j, h, &mut tableau[0][0], &mut g);
        best.copy_from_slice(&tableau[0][0]);
        let mut err = f64::INFINITY;
        for k in 1..RIDDERS_STEPS {
            h /= RIDDERS_RATIO;
            central(j, h, &mut tableau[0][k], &mut g);
            let mut fac = ratio_sq;
            for i in 1..=k {
                let (lo, hi) = tableau.split_at_mut(i);
                let (prev, cur) = (&lo[i - 1], &mut hi[0]);
                for r in 0..n_out {
                    cur[k][r] = (prev[k][r] * fac - prev[k - 1][r]) / (fac - 1.0);
                }
                fac *= ratio_sq;
                let e = scaled_diff(&cur[k], &prev[k]).max(scaled_diff(&cur[k], &prev[k - 1]));
                if e <= err {
                    err = e;
                    best.copy_from_slice(&cur[k]);
                }
            }
            // Higher orders got worse by a wide margin: rounding dominates.
            if scaled_diff(&tableau[k][k], &tableau[k - 1][k - 1]) >= 2.0 * err {
                break;
            }
        }
        for i in 0..n_out {
            out[(i, j)] = best[i];
        }
    }
}

/// The error of one entry: `|a − b| / max(1, min(|a|, |b|))`, infinite if
/// either is not finite.
pub fn entry_error(analytic: f64, reference: f64) -> f64 {
    if !(analytic.is_finite() && reference.is_finite()) {
        return f64::INFINITY;
    }
    (analytic - reference).abs() / analytic.abs().min(reference.abs()).max(1.0)
}

/// What the samples of a check spanned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleCoverage {
    /// Samples with every stiffness exactly 0.
    pub flight: usize,
    /// Samples with exactly one end in contact.
    pub single_contact: usize,
    /// Samples with two or more ends in contact.
    pub multi_contact: usize,
    /// Samples with `n_div = 1`.
    pub one_substep: usize,
    /// Samples with `n_div > 1`.
    pub many_substeps: usize,
    /// Samples with the midpoint rotation scheme.
    pub midpoint: usize,
    /// Samples with the first-order rotation scheme.
    pub first_order: usize,
    /// Smallest nonzero stiffness of any end (s⁻¹; 0 if none).
    pub min_stiffness: f64,
    /// Smallest duration (s).
    pub min_duration: f64,
    /// Largest duration (s).
    pub max_duration: f64,
    /// Largest stiffness of any end (s⁻¹).
    pub max_stiffness: f64,
    /// Largest `λ̄τ`.
    pub max_lambda_tau: f64,
}

impl SampleCoverage {
    fn add(&mut self, s: &TransitionSample) {
        let us = InputView::new(&s.u);
        let n_contact = (0..us.n_ends()).filter(|&l| us.stiffness(l) != 0.0).count();
        match n_contact {
            0 => self.flight += 1,
            1 => self.single_contact += 1,
            _ => self.multi_contact += 1,
        }
        if s.params.rotation_substeps == 1 {
            self.one_substep += 1;
        } else {
            self.many_substeps += 1;
        }
        match s.params.rotation_scheme {
            RotationScheme::Midpoint => self.midpoint += 1,
            RotationScheme::FirstOrder => self.first_order += 1,
        }
        let tau = us.duration();
        let total = self.flight + self.single_contact + self.multi_contact;
        if total == 1 {
            self.min_duration = tau;
            self.max_duration = tau;
        }
        self.min_duration = self.min_duration.min(tau);
        self.max_duration = self.max_duration.max(tau);
        let mut ls = s.params.epsilon * s.params.epsilon;
        for l in 0..us.n_ends() {
            self.max_stiffness = self.max_stiffness.max(us.stiffness(l).abs());
            let lambda = us.stiffness(l).abs();
            if lambda > 0.0 && (self.min_stiffness == 0.0 || lambda < self.min_stiffness) {
                self.min_stiffness = lambda;
            }
            ls += us.stiffness(l) * us.stiffness(l);
        }
        self.max_lambda_tau = self.max_lambda_tau.max(ls.sqrt() * tau);
    }

    fn merge(&mut self, o: &SampleCoverage) {
        let first = self.flight + self.single_contact + self.multi_contact == 0;
        self.flight += o.flight;
        self.single_contact += o.single_contact;
        self.multi_contact += o.multi_contact;
        self.one_substep += o.one_substep;
        self.many_substeps += o.many_substeps;
        self.midpoint += o.midpoint;
        self.first_order += o.first_order;
        if o.min_stiffness > 0.0
            && (self.min_stiffness == 0.0 || o.min_stiffness < self.min_stiffness)
        {
            self.min_stiffness = o.min_stiffness;
        }
        if first {
            self.min_duration = o.min_duration;
            self.max_duration = o.max_duration;
        } else if o.flight + o.single_contact + o.multi_contact > 0 {
            self.min_duration = self.min_duration.min(o.min_duration);
            self.max_duration = self.max_duration.max(o.max_duration);
        }
        self.max_stiffness = self.max_stiffness.max(o.max_stiffness);
        self.max_lambda_tau = self.max_lambda_tau.max(o.max_lambda_tau);
    }
}

/// The result of a derivative check: the largest error per named block.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DerivativeReport {
    /// Number of sample points evaluated.
    pub samples: usize,
    /// `(block name, largest error)`, in first-seen order; names look like
    /// `F_u[com, ends[0].stiffness]` (rows, then columns).
    pub blocks: Vec<(String, f64)>,
    /// The largest error over all blocks.
    pub max_rel_error: f64,
    /// The block holding [`DerivativeReport::max_rel_error`].
    pub worst_block: String,
    /// What the transition samples spanned (empty for checks without them).
    pub coverage: SampleCoverage,
}

impl DerivativeReport {
    /// Records `error` for block `name` (keeping the largest).
    pub fn record(&mut self, name: &str, error: f64) {
        let error = if error.is_nan() { f64::INFINITY } else { error };
        match self.blocks.iter_mut().find(|(n, _)| n == name) {
            Some((_, e)) => *e = e.max(error),
            None => self.blocks.push((name.to_string(), error)),
        }
        if self.worst_block.is_empty() || error > self.max_rel_error {
            self.max_rel_error = error;
            self.worst_block = name.to_string();
        }
    }

    /// Compares `analytic` with `reference` block by block and records each
    /// block as `{prefix}[{row field}, {column field}]`; fields are
    /// `(name, start, length)` runs as given by
    /// [`Layout::tangent_fields`] and [`Layout::input_fields`].
    pub fn record_blocks(
        &mut self,
        prefix: &str,
        analytic: &DMatrix<f64>,
        reference: &DMatrix<f64>,
        rows: &[(String, usize, usize)],
        cols: &[(String, usize, usize)],
    ) {
        for (rn, r0, nr) in rows {
            for (cn, c0, nc) in cols {
                let mut err = 0.0f64;
                for i in *r0..r0 + nr {
                    for j in *c0..c0 + nc {
                        err = err.max(entry_error(analytic[(i, j)], reference[(i, j)]));
                    }
                }
                self.record(&format!("{prefix}[{rn}, {cn}]"), err);
            }
        }
    }

    /// Folds another report into this one (samples add, errors take the max).
    pub fn merge(&mut self, other: &DerivativeReport) {
        self.samples += other.samples;
        for (n, e) in &other.blocks {
            self.record(n, *e);
        }
        self.coverage.merge(&other.coverage);
    }

    /// The error recorded for block `name`, if any.
    pub fn block(&self, name: &str) -> Option<f64> {
        self.blocks.iter().find(|(n, _)| n == name).map(|(_, e)| *e)
    }
}

/// One sampled evaluation point of the transition.
#[derive(Debug, Clone)]
pub struct TransitionSample {
    /// The robot of this sample.
    pub robot: Robot,
    /// The model parameters of this sample.
    pub params: ModelParams,
    /// Flat state.
    pub x: Vec<f64>,
    /// Flat input.
    pub u: Vec<f64>,
}

/// Seeded sampler of physically meaningful `(robot, x, u)` (the domain of
/// the module docs).
#[derive(Debug, Clone)]
pub struct TransitionSampler {
    rng: StdRng,
    layout: Layout,
    count: usize,
}

fn log_uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    (rng.random_range(lo.ln()..=hi.ln())).exp()
}

fn sym(rng: &mut StdRng, a: f64) -> f64 {
    rng.random_range(-a..=a)
}

fn sym3(rng: &mut StdRng, a: f64) -> Vector3<f64> {
    Vector3::new(sym(rng, a), sym(rng, a), sym(rng, a))
}

/// A rotation uniform on SO(3) (Shoemake's method).
fn random_rotation(rng: &mut StdRng) -> UnitQuaternion<f64> {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ))
}

impl TransitionSampler {
    /// A sampler for models with `n_ends` ends, reproducible from `seed`.
    pub fn new(seed: u64, n_ends: usize) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            layout: Layout::new(n_ends),
            count: 0,
        }
    }

    /// The next kept sample.
    pub fn next_sample(&mut self) -> TransitionSample {
        // Each scheme with one and with ten sub-steps, in turn.
        let params = ModelParams {
            epsilon: 1e-6,
            rotation_substeps: if self.count.is_multiple_of(2) { 1 } else { 10 },
            rotation_scheme: if self.count % 4 < 2 {
                RotationScheme::Midpoint
            } else {
                RotationScheme::FirstOrder
            },
            ..ModelParams::default()
        };
        self.count += 1;
        loop {
            let s = self.draw(params);
            if self.is_physical(&s) {
                return s;
            }
        }
    }

    fn draw(&mut self, params: ModelParams) -> TransitionSample {
        let rng = &mut self.rng;
        let layout = self.layout;
        let n = layout.n_ends;
        let mass = log_uniform(rng, 1.0, 100.0);
        let q = so3::rotation_matrix(&random_rotation(rng));
        let e = Vector3::new(
            mass * rng.random_range(0.005..0.05),
            mass * rng.random_range(0.005..0.05),
            mass * rng.random_range(0.005..0.05),
        );
        let inertia: Matrix3<f64> = q * Matrix3::from_diagonal(&e) * q.transpose();
        let robot = Robot {
            mass,
            inertia: (inertia + inertia.transpose()) * 0.5,
            momentum_offset: sym3(rng, 0.05 * mass),
            gravity: 9.81,
        };
        let mut contact = vec![false; n];
        match rng.random_range(0..4) {
            0 => {}
            1 if n > 0 => contact[rng.random_range(0..n)] = true,
            2 => contact.iter_mut().for_each(|c| *c = true),
            _ => contact.iter_mut().for_each(|c| *c = rng.random_bool(0.5)),
        }
        let tau = log_uniform(rng, 1e-4, 3.0);
        let mut lambda = vec![0.0; n];
        for l in 0..n {
            if contact[l] {
                // One in four nearly unloaded (λ → 0), the rest loaded.
                lambda[l] = if rng.random_bool(0.25) {
                    log_uniform(rng, 1e-6, 0.1)
                } else {
                    log_uniform(rng, 0.1, 50.0)
                };
            }
        }
        let ls: f64 = lambda.iter().map(|l| l * l).sum();
        if ls.sqrt() * tau > 8.0 {
            let k = 8.0 / (ls.sqrt() * tau);
            lambda.iter_mut().for_each(|l| *l *= k);
        }
        let ls: f64 = lambda.iter().map(|l| l * l).sum();
        let s_max = if ls > 0.0 { (60.0 / ls).min(1.2) } else { 1.2 };
        let s = log_uniform(rng, 0.01 * s_max, s_max);

        let mut x = vec![0.0; layout.nx()];
        let mut com = Vector3::new(
            sym(rng, 0.5 * s),
            sym(rng, 0.5 * s),
            s * rng.random_range(0.5..1.2),
        );
        let balanced = ls >= 4.0 && rng.random_bool(0.5);
        let speed = log_uniform(rng, 1e-3, 1.0);
        write_quat(&mut x, point::BASE, &random_rotation(rng));
        write_vec3(&mut x, point::COM_VELOCITY, &sym3(rng, speed));
        write_vec3(&mut x, point::ANGULAR_MOMENTUM, &sym3(rng, 0.1 * mass));
        x[point::TIME] = sym(rng, 10.0);
        let mut u = vec![0.0; layout.nu()];
        u[input::DURATION] = tau;
        for l in 0..n {
            let o = layout.point_end(l);
            let pl = Vector3::new(sym(rng, 0.5 * s), sym(rng, 0.5 * s), sym(rng, 0.1 * s));
            write_vec3(&mut x, o + point::END_POSITION, &pl);
            write_quat(&mut x, o + point::END_ORIENTATION, &random_rotation(rng));
            let o = layout.input_end(l);
            write_vec3(&mut u, o + input::VELOCITY, &sym3(rng, 1.0));
            write_vec3(&mut u, o + input::ANGULAR_VELOCITY, &sym3(rng, 3.0));
            u[o + input::STIFFNESS] = lambda[l];
            write_vec3(&mut u, o + input::CMP_OFFSET, &sym3(rng, 0.1 * s));
            write_vec3(&mut u, o + input::MOMENT, &sym3(rng, 0.1 * s));
        }
        if balanced {
            // The CoM where the springs nearly hold it: a₀ small, so that
            // λ̄τ up to 8 stays physical.
            let us = InputView::new(&u);
            let xs = crate::layout::StateView::new(&x);
            let mut sum = Vector3::new(0.0, 0.0, 9.81) + sym3(rng, 0.01 * ls.sqrt());
            for l in 0..n {
                sum += (xs.end_position(l) + us.cmp_offset(l)) * lambda[l] * lambda[l];
            }
            com = sum / ls;
        }
        write_vec3(&mut x, point::COM, &com);
        TransitionSample {
            robot,
            params,
            x,
            u,
        }
    }

    fn is_physical(&self, s: &TransitionSample) -> bool {
        let Ok(model) = Sbcd::new(s.robot, s.params, self.layout.n_ends) else {
            return false;
        };
        let agg = model.aggregates(&s.x, &s.u);
        let tau = InputView::new(&s.u).duration();
        if agg.com_acceleration.norm() > 100.0
            || model.centroidal_at(&s.x, &s.u, tau).com_velocity.norm() > 30.0
        {
            return false;
        }
        // Base rate at every sub-step, from the sub-step orientations.
        let mut data = model.create_data();
        let mut x_next = vec![0.0; self.layout.nx()];
        model.step(&s.x, &s.u, &mut data, &mut x_next);
        let n = s.params.rotation_substeps;
        let inertia_inv = s.robot.inertia.try_inverse().unwrap_or_else(Matrix3::zeros);
        data.substep_orientations()[..n]
            .iter()
            .enumerate()
            .all(|(i, q)| {
                let li = model
                    .centroidal_at(&s.x, &s.u, tau * i as f64 / n as f64)
                    .angular_momentum;
                let r = so3::rotation_matrix(q);
                let omega = r * inertia_inv * (r.transpose() * li - s.robot.momentum_offset);
                omega.norm() <= 30.0
            })
            && x_next.iter().all(|v| v.is_finite())
    }
}

/// `F_x` and `F_u` of `model`'s transition at `(x, u)` by [`fd_jacobian`]
/// (central differences on the manifold, [`DEFAULT_STEP`]), `next` the
/// transition's value there.
pub fn fd_transition_jacobians(
    model: &Sbcd,
    x: &[f64],
    u: &[f64],
    next: &[f64],
    fx: &mut DMatrix<f64>,
    fu: &mut DMatrix<f64>,
) {
    let layout = model.layout();
    let (nx, ndx, nu) = (layout.nx(), layout.ndx(), layout.nu());
    let mut data = model.create_data();
    let (mut f1, mut xp, mut up) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; nu]);
    fd_jacobian(
        &vec![DEFAULT_STEP; ndx],
        |d, out| {
            manifold::integrate(&layout, x, d, &mut xp);
            model.step(&xp, u, &mut data, &mut f1);
            manifold::difference(&layout, next, &f1, out);
        },
        fx,
    );
    fd_jacobian(
        &vec![DEFAULT_STEP; nu],
        |d, out| {
            for i in 0..nu {
                up[i] = u[i] + d[i];
            }
            model.step(x, &up, &mut data, &mut f1);
            manifold::difference(&layout, next, &f1, out);
        },
        fu,
    );
}

/// Compares [`Sbcd::boundary_jacobian`] with central differences of
/// [`Sbcd::boundary`] (the CoM's difference, and the base's `Log(q' q⁻¹)`)
/// at the first sub-step boundary inside the interval, the middle one and
/// the end, as blocks `boundary[first|middle|end]_x`, `…_u`; `data` holds
/// the sample's forward and derivative passes.
fn check_boundaries(
    model: &Sbcd,
    s: &TransitionSample,
    data: &mut crate::transition::TransitionData,
    report: &mut DerivativeReport,
) {
    let layout = model.layout();
    let (nx, ndx, nu) = (layout.nx(), layout.ndx(), layout.nu());
    let rows = [("com".to_string(), 0, 3), ("base".to_string(), 3, 3)];
    let n = s.params.rotation_substeps;
    let mut scratch = model.create_data();
    let (mut xp, mut up) = (vec![0.0; nx], vec![0.0; nu]);
    let mut jac = BoundaryJacobian::new(layout.n_ends);
    for (name, i) in [("first", 1), ("middle", n.div_ceil(2)), ("end", n)] {
        model.boundary_jacobian(&s.x, &s.u, data, i, &mut jac);
        let (jx, ju) = boundary_jacobian_dense(&layout, &jac);
        let at = model.boundary(&s.x, &s.u, data, i);
        let diff = |b: crate::transition::Boundary, out: &mut [f64]| {
            let dp = b.com - at.com;
            let dq = so3::log(&(b.base * at.base.inverse()));
            out[..3].copy_from_slice(dp.as_slice());
            out[3..].copy_from_slice(dq.as_slice());
        };
        let mut fd = DMatrix::zeros(6, ndx);
        fd_jacobian(
            &vec![DEFAULT_STEP; ndx],
            |d, out| {
                manifold::integrate(&layout, &s.x, d, &mut xp);
                diff(model.boundary(&xp, &s.u, &mut scratch, i), out);
            },
            &mut fd,
        );
        let prefix = format!("boundary[{name}]");
        report.record_blocks(
            &format!("{prefix}_x"),
            &jx,
            &fd,
            &rows,
            &layout.tangent_fields(),
        );
        let mut fd = DMatrix::zeros(6, nu);
        fd_jacobian(
            &vec![DEFAULT_STEP; nu],
            |d, out| {
                for k in 0..nu {
                    up[k] = s.u[k] + d[k];
                }
                diff(model.boundary(&s.x, &up, &mut scratch, i), out);
            },
            &mut fd,
        );
        report.record_blocks(
            &format!("{prefix}_u"),
            &ju,
            &fd,
            &rows,
            &layout.input_fields(),
        );
    }
}

/// A [`BoundaryJacobian`] as dense `6 × ndx` and `6 × nu` matrices.
fn boundary_jacobian_dense(
    layout: &Layout,
    jac: &BoundaryJacobian,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut jx = DMatrix::zeros(6, layout.ndx());
    let mut ju = DMatrix::zeros(6, layout.nu());
    jx.fixed_view_mut::<6, 12>(0, 0).copy_from(&jac.centre);
    ju.fixed_view_mut::<6, 1>(0, input::DURATION)
        .copy_from(&jac.duration);
    for e in 0..layout.n_ends {
        jx.fixed_view_mut::<6, 3>(0, layout.tangent_end(e))
            .copy_from(&jac.end_position[e]);
        ju.fixed_view_mut::<6, 7>(0, layout.input_end(e) + input::STIFFNESS)
            .copy_from(&jac.end_input[e]);
    }
    (jx, ju)
}

/// Checks `F_x` and `F_u` of the transition against [`fd_jacobian`] at
/// `samples` points of a model with two ends, drawn from `seed`.
pub fn check_transition(samples: usize, seed: u64) -> DerivativeReport {
    check_transition_with(samples, seed, 2)
}

/// [`check_transition`] for a model with `n_ends` ends.
pub fn check_transition_with(samples: usize, seed: u64, n_ends: usize) -> DerivativeReport {
    let layout = Layout::new(n_ends);
    let (nx, ndx, nu) = (layout.nx(), layout.ndx(), layout.nu());
    let (rows, xcols, ucols) = (
        layout.tangent_fields(),
        layout.tangent_fields(),
        layout.input_fields(),
    );
    let mut sampler = TransitionSampler::new(seed, n_ends);
    let mut report = DerivativeReport::default();
    let (mut fx, mut fu) = (DMatrix::zeros(ndx, ndx), DMatrix::zeros(ndx, nu));
    let (mut fx_fd, mut fu_fd) = (DMatrix::zeros(ndx, ndx), DMatrix::zeros(ndx, nu));
    let mut f0 = vec![0.0; nx];
    for _ in 0..samples {
        let s = sampler.next_sample();
        let model = Sbcd::new(s.robot, s.params, n_ends).expect("the sampler draws valid robots");
        let mut data = model.create_data();
        model.step_with_jacobians(&s.x, &s.u, &mut data, &mut f0, &mut fx, &mut fu);
        fd_transition_jacobians(&model, &s.x, &s.u, &f0, &mut fx_fd, &mut fu_fd);
        report.record_blocks("F_x", &fx, &fx_fd, &rows, &xcols);
        report.record_blocks("F_u", &fu, &fu_fd, &rows, &ucols);
        check_boundaries(&model, &s, &mut data, &mut report);
        report.samples += 1;
        report.coverage.add(&s);
    }
    report
}

/// Checks the Jacobians of [`manifold::integrate`] and
/// [`manifold::difference`] against [`fd_jacobian`] at `samples` random
/// points (two ends, any orientations, tangent steps up to 3 rad).
pub fn check_manifold(samples: usize, seed: u64) -> DerivativeReport {
    let layout = Layout::new(2);
    let (nx, ndx) = (layout.nx(), layout.ndx());
    let fields = layout.tangent_fields();
    let mut sampler = TransitionSampler::new(seed, 2);
    let mut rng = StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut report = DerivativeReport::default();
    let mut a = DMatrix::zeros(ndx, ndx);
    let mut b = DMatrix::zeros(ndx, ndx);
    let mut fd = DMatrix::zeros(ndx, ndx);
    let (mut y0, mut y1, mut xp, mut dp) =
        (vec![0.0; nx], vec![0.0; nx], vec![0.0; nx], vec![0.0; ndx]);
    let steps = vec![DEFAULT_STEP; ndx];
    for _ in 0..samples {
        let x0 = sampler.draw(ModelParams::default()).x;
        // Rotation parts of dx up to 3 rad (short of π, where Log wraps).
        let dx: Vec<f64> = (0..ndx).map(|_| sym(&mut rng, 1.0)).collect();
        let mut dx = dx;
        for (name, o, _) in &fields {
            if name == "base" || name.ends_with("orientation") {
                let v = Vector3::new(dx[*o], dx[o + 1], dx[o + 2]);
                let scaled = v * (rng.random_range(0.0..3.0) / v.norm().max(1e-12));
                dx[*o..o + 3].copy_from_slice(scaled.as_slice());
            }
        }
        let mut x1 = vec![0.0; nx];
        manifold::integrate(&layout, &x0, &dx, &mut x1);

        manifold::integrate_jacobians(&layout, &dx, &mut a, &mut b);
        manifold::integrate(&layout, &x0, &dx, &mut y0);
        fd_jacobian(
            &steps,
            |d, out| {
                manifold::integrate(&layout, &x0, d, &mut xp);
                manifold::integrate(&layout, &xp, &dx, &mut y1);
                manifold::difference(&layout, &y0, &y1, out);
            },
            &mut fd,
        );
        report.record_blocks("integrate/x", &a, &fd, &fields, &fields);
        fd_jacobian(
            &steps,
            |d, out| {
                for i in 0..ndx {
                    dp[i] = dx[i] + d[i];
                }
                manifold::integrate(&layout, &x0, &dp, &mut y1);
                manifold::difference(&layout, &y0, &y1, out);
            },
            &mut fd,
        );
        report.record_blocks("integrate/dx", &b, &fd, &fields, &fields);

        manifold::difference_jacobians(&layout, &x0, &x1, &mut a, &mut b);
        fd_jacobian(
            &steps,
            |d, out| {
                manifold::integrate(&layout, &x0, d, &mut xp);
                manifold::difference(&layout, &xp, &x1, out);
            },
            &mut fd,
        );
        report.record_blocks("difference/x0", &a, &fd, &fields, &fields);
        fd_jacobian(
            &steps,
            |d, out| {
                manifold::integrate(&layout, &x1, d, &mut xp);
                manifold::difference(&layout, &x0, &xp, out);
            },
            &mut fd,
        );
        report.record_blocks("difference/x1", &b, &fd, &fields, &fields);
        report.samples += 1;
    }
    report
}

/// Every derivative this crate derives by hand: [`check_transition`] and
/// [`check_manifold`], merged.
pub fn check_all(samples: usize, seed: u64) -> DerivativeReport {
    let mut report = check_transition(samples, seed);
    let manifold = check_manifold(samples.div_ceil(10).max(1), seed.wrapping_add(1));
    let samples_before = report.samples;
    report.merge(&manifold);
    report.samples = samples_before;
    report
}
