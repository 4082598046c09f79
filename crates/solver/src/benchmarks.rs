//! The two standard benchmark problems of the DDP literature, defined
//! exactly as the reference library Crocoddyl (3.2.1) ships them, so that
//! this solver can be checked against known optima and timed on identical
//! work.
//!
//! # LQR(nx, nu)
//!
//! ```text
//! x_{k+1} = A x_k + B u_k + f
//! running cost  ½ xᵀQx + ½ uᵀRu + xᵀN u + qᵀx + rᵀu
//! terminal cost ½ xᵀQx + qᵀx
//! ```
//!
//! with `A = I` (nx × nx), `B` the nx × nu matrix with ones on its main
//! diagonal (only the first min(nx, nu) states are actuated), `Q = I`,
//! `R = I`, `N = 0`, `q = 1`, `r = 1` (vectors of ones), `f = 0`; `x_0 = 0`,
//! the same model at every knot, initial guess `xs = 0`, `us = 0`.
//! Known optima (Crocoddyl FDDP, 2 iterations, the second confirming):
//! LQR(25, 27) N = 24 → J = −349; N = 100 → −1375; N = 384 → −5209;
//! LQR(37, 12) N = 100 → −612; LQR(9, 12) N = 100 → −609. Any exact Newton
//! method solves it in one step.
//!
//! # Unicycle
//!
//! ```text
//! state (x, y, θ), input (v, w), dt = 0.1
//! x⁺ = x + cos θ · v · dt    y⁺ = y + sin θ · v · dt    θ⁺ = θ + w · dt
//! running cost  ½ (w_x² ‖(x, y, θ)‖² + w_u² ‖(v, w)‖²),  (w_x, w_u) = (10, 1)
//! terminal cost ½ w_T² ‖(x, y, θ)‖²,  w_T = 100
//! ```
//!
//! N = 200, `x_0 = (−1, −1, 1)`. From `xs = x_0` at every knot and `us = 0`,
//! Crocoddyl's DDP and FDDP stop after 9 iterations at J = 250.1265198
//! (stopping test: expected improvement < 1e-9).
//!
//! # Flops of a backward pass, and the core's peak
//!
//! [`riccati_flops`] counts one backward pass as a square-root Riccati
//! factorisation does its work (HPIPM's count; `n = ndx`, `m = nu`, `g`
//! the knot's constraint rows, whose Gauss-Newton terms `Gᵀ Σ G` are folded
//! into the Hessian), summed over the knots `k < N`:
//!
//! ```text
//! dense:       (n+m)·n²     + (n+m)²·(n+g)             + (n+m)³/3
//!              Lᵀ[F_x F_u]    syrk of [Lᵀ F; Σ^½ G]      Cholesky
//! structural:  n·nnz(F)     + n·c² + Σ_rows nnz(row)²   + (n+m)³/3
//! ```
//!
//! where a flop is an addition or a multiplication (a fused multiply-add is
//! two), `nnz(F)` counts the non-zeros of `[F_x F_u]` (its pattern's, when
//! the problem states one), `c` its non-zero
//! columns (those of every row of `Lᵀ F`) and `nnz(row)` the non-zeros of a
//! constraint row `[G_x G_u]`: the same operations restricted to the
//! entries that are not zero. [`fma_peak`] measures the core's peak with
//! independent fused multiply-adds on 4 and 8 lanes (AVX2, AVX-512), so a
//! pass's Gflop/s can be read as a fraction of the machine's.

use std::hint::black_box;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use crate::dense::{Isa, Kernel, KernelPath, run_on};
use crate::problem::{KnotDerivatives, Problem};
use crate::status::SolverError;

/// The matrices of one LQR knot model (the same at every knot).
#[derive(Debug, Clone, PartialEq)]
pub struct LqrModel {
    /// State transition matrix `A` (nx × nx).
    pub a: DMatrix<f64>,
    /// Input matrix `B` (nx × nu).
    pub b: DMatrix<f64>,
    /// Drift `f` (nx).
    pub f: DVector<f64>,
    /// State weight `Q` (nx × nx, symmetric positive semidefinite).
    pub q: DMatrix<f64>,
    /// Input weight `R` (nu × nu, symmetric positive definite).
    pub r: DMatrix<f64>,
    /// Cross weight `N` (nx × nu).
    pub n: DMatrix<f64>,
    /// Linear state term `q` (nx).
    pub q_lin: DVector<f64>,
    /// Linear input term `r` (nu).
    pub r_lin: DVector<f64>,
}

impl LqrModel {
    /// The benchmark model LQR(nx, nu) defined in the module docs.
    pub fn benchmark(nx: usize, nu: usize) -> Self {
        let mut b = DMatrix::zeros(nx, nu);
        for i in 0..nx.min(nu) {
            b[(i, i)] = 1.0;
        }
        Self {
            a: DMatrix::identity(nx, nx),
            b,
            f: DVector::zeros(nx),
            q: DMatrix::identity(nx, nx),
            r: DMatrix::identity(nu, nu),
            n: DMatrix::zeros(nx, nu),
            q_lin: DVector::from_element(nx, 1.0),
            r_lin: DVector::from_element(nu, 1.0),
        }
    }
}

/// A linear-quadratic problem over `horizon` intervals (vector-space state).
#[derive(Debug, Clone)]
pub struct LqrProblem {
    model: LqrModel,
    horizon: usize,
}

/// Scratch of one LQR knot.
#[derive(Debug, Clone)]
pub struct LqrKnotData {
    qx: DVector<f64>,
    ru: DVector<f64>,
    nu_: DVector<f64>,
}

impl LqrProblem {
    /// The benchmark LQR(nx, nu) over `horizon` intervals.
    pub fn benchmark(nx: usize, nu: usize, horizon: usize) -> Self {
        Self {
            model: LqrModel::benchmark(nx, nu),
            horizon,
        }
    }

    /// An LQR problem with the given model; checks that the sizes agree.
    pub fn new(horizon: usize, model: LqrModel) -> Result<Self, SolverError> {
        let nx = model.a.nrows();
        let nu = model.b.ncols();
        let checks = [
            ("a.ncols", model.a.ncols(), nx),
            ("b.nrows", model.b.nrows(), nx),
            ("f.len", model.f.len(), nx),
            ("q.nrows", model.q.nrows(), nx),
            ("q.ncols", model.q.ncols(), nx),
            ("r.nrows", model.r.nrows(), nu),
            ("r.ncols", model.r.ncols(), nu),
            ("n.nrows", model.n.nrows(), nx),
            ("n.ncols", model.n.ncols(), nu),
            ("q_lin.len", model.q_lin.len(), nx),
            ("r_lin.len", model.r_lin.len(), nu),
        ];
        for (what, got, expected) in checks {
            if got != expected {
                return Err(SolverError::ProblemMismatch {
                    what,
                    expected,
                    got,
                });
            }
        }
        Ok(Self { model, horizon })
    }

    /// The knot model.
    pub fn model(&self) -> &LqrModel {
        &self.model
    }

    /// The benchmark's initial state and guess: `x_0 = 0`, `xs = 0`, `us = 0`.
    pub fn initial_guess(&self) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
        let nx = self.model.a.nrows();
        let nu = self.model.b.ncols();
        (
            vec![DVector::zeros(nx); self.horizon + 1],
            vec![DVector::zeros(nu); self.horizon],
        )
    }
}

impl Problem for LqrProblem {
    type KnotData = LqrKnotData;

    fn horizon(&self) -> usize {
        self.horizon
    }
    fn state_size(&self) -> usize {
        self.model.a.nrows()
    }
    fn tangent_size(&self) -> usize {
        self.model.a.nrows()
    }
    fn input_size(&self) -> usize {
        self.model.b.ncols()
    }
    fn num_constraints(&self, _knot: usize) -> usize {
        0
    }
    fn create_knot_data(&self, _knot: usize) -> LqrKnotData {
        LqrKnotData {
            qx: DVector::zeros(self.state_size()),
            ru: DVector::zeros(self.input_size()),
            nu_: DVector::zeros(self.state_size()),
        }
    }
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x);
        *out += dx;
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        out.copy_from(x1);
        *out -= x0;
    }
    fn step(
        &self,
        _knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _data: &mut LqrKnotData,
        x_next: &mut DVector<f64>,
    ) {
        let m = &self.model;
        x_next.copy_from(&m.f);
        x_next.gemv(1.0, &m.a, x, 1.0);
        x_next.gemv(1.0, &m.b, u, 1.0);
    }
    fn cost(&self, knot: usize, x: &DVector<f64>, u: &DVector<f64>, data: &mut LqrKnotData) -> f64 {
        let m = &self.model;
        data.qx.gemv(1.0, &m.q, x, 0.0);
        let mut c = 0.5 * x.dot(&data.qx) + m.q_lin.dot(x);
        if knot < self.horizon {
            data.ru.gemv(1.0, &m.r, u, 0.0);
            data.nu_.gemv(1.0, &m.n, u, 0.0);
            c += 0.5 * u.dot(&data.ru) + m.r_lin.dot(u) + x.dot(&data.nu_);
        }
        c
    }
    fn constraints(
        &self,
        _: usize,
        _: &DVector<f64>,
        _: &DVector<f64>,
        _: &mut LqrKnotData,
        _: &mut DVector<f64>,
    ) {
    }
    fn linearize(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _data: &mut LqrKnotData,
        out: &mut KnotDerivatives,
    ) {
        let m = &self.model;
        // Slice copies: nalgebra's `copy_from` walks dynamic matrices entry by entry.
        out.cost_x
            .as_mut_slice()
            .copy_from_slice(m.q_lin.as_slice());
        out.cost_x.gemv(1.0, &m.q, x, 1.0);
        out.cost_xx.as_mut_slice().copy_from_slice(m.q.as_slice());
        if knot < self.horizon {
            out.fx.as_mut_slice().copy_from_slice(m.a.as_slice());
            out.fu.as_mut_slice().copy_from_slice(m.b.as_slice());
            out.cost_x.gemv(1.0, &m.n, u, 1.0);
            out.cost_u
                .as_mut_slice()
                .copy_from_slice(m.r_lin.as_slice());
            out.cost_u.gemv(1.0, &m.r, u, 1.0);
            out.cost_u.gemv_tr(1.0, &m.n, x, 1.0);
            out.cost_uu.as_mut_slice().copy_from_slice(m.r.as_slice());
            m.n.transpose_to(&mut out.cost_ux);
        }
    }
}

/// The unicycle benchmark defined in the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unicycle {
    /// Number of intervals `N`.
    pub horizon: usize,
    /// Time step, seconds.
    pub dt: f64,
    /// Running state weight `w_x`.
    pub state_weight: f64,
    /// Running input weight `w_u`.
    pub input_weight: f64,
    /// Terminal state weight `w_T`.
    pub terminal_weight: f64,
}

impl Unicycle {
    /// The benchmark: dt = 0.1, (w_x, w_u) = (10, 1), w_T = 100.
    pub fn benchmark(horizon: usize) -> Self {
        Self {
            horizon,
            dt: 0.1,
            state_weight: 10.0,
            input_weight: 1.0,
            terminal_weight: 100.0,
        }
    }

    /// The benchmark's initial state `(−1, −1, 1)`.
    pub fn initial_state() -> DVector<f64> {
        DVector::from_column_slice(&[-1.0, -1.0, 1.0])
    }

    /// The benchmark's initial guess: `xs = x_0` at every knot, `us = 0`.
    pub fn initial_guess(&self) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
        (
            vec![Self::initial_state(); self.horizon + 1],
            vec![DVector::zeros(2); self.horizon],
        )
    }
}

impl Problem for Unicycle {
    type KnotData = ();

    fn horizon(&self) -> usize {
        self.horizon
    }
    fn state_size(&self) -> usize {
        3
    }
    fn tangent_size(&self) -> usize {
        3
    }
    fn input_size(&self) -> usize {
        2
    }
    fn num_constraints(&self, _knot: usize) -> usize {
        0
    }
    fn create_knot_data(&self, _knot: usize) {}
    fn integrate(&self, x: &DVector<f64>, dx: &DVector<f64>, out: &mut DVector<f64>) {
        for i in 0..3 {
            out[i] = x[i] + dx[i];
        }
    }
    fn difference(&self, x0: &DVector<f64>, x1: &DVector<f64>, out: &mut DVector<f64>) {
        for i in 0..3 {
            out[i] = x1[i] - x0[i];
        }
    }
    fn step(
        &self,
        _knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _data: &mut (),
        x_next: &mut DVector<f64>,
    ) {
        let (s, c) = x[2].sin_cos();
        x_next[0] = x[0] + c * u[0] * self.dt;
        x_next[1] = x[1] + s * u[0] * self.dt;
        x_next[2] = x[2] + u[1] * self.dt;
    }
    fn cost(&self, knot: usize, x: &DVector<f64>, u: &DVector<f64>, _data: &mut ()) -> f64 {
        let xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        if knot < self.horizon {
            let wx = self.state_weight * self.state_weight;
            let wu = self.input_weight * self.input_weight;
            0.5 * (wx * xx + wu * (u[0] * u[0] + u[1] * u[1]))
        } else {
            0.5 * self.terminal_weight * self.terminal_weight * xx
        }
    }
    fn constraints(
        &self,
        _: usize,
        _: &DVector<f64>,
        _: &DVector<f64>,
        _: &mut (),
        _: &mut DVector<f64>,
    ) {
    }
    fn linearize(
        &self,
        knot: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
        _data: &mut (),
        out: &mut KnotDerivatives,
    ) {
        let wx = if knot < self.horizon {
            self.state_weight * self.state_weight
        } else {
            self.terminal_weight * self.terminal_weight
        };
        out.cost_xx.as_mut_slice().fill(0.0);
        for i in 0..3 {
            out.cost_x[i] = wx * x[i];
            out.cost_xx[(i, i)] = wx;
        }
        if knot < self.horizon {
            let wu = self.input_weight * self.input_weight;
            let (s, c) = x[2].sin_cos();
            let dt = self.dt;
            out.fx.fill_with_identity();
            out.fx[(0, 2)] = -s * u[0] * dt;
            out.fx[(1, 2)] = c * u[0] * dt;
            out.fu.as_mut_slice().fill(0.0);
            out.fu[(0, 0)] = c * dt;
            out.fu[(1, 0)] = s * dt;
            out.fu[(2, 1)] = dt;
            out.cost_uu.as_mut_slice().fill(0.0);
            for i in 0..2 {
                out.cost_u[i] = wu * u[i];
                out.cost_uu[(i, i)] = wu;
            }
            out.cost_ux.as_mut_slice().fill(0.0);
        }
    }
}

/// Flops of one backward pass by the count in the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiFlops {
    /// Every entry of `F` and of the constraint rows counted.
    pub dense: f64,
    /// Only the non-zero entries of `F` and of the constraint rows counted.
    pub structural: f64,
}

/// The flops of one backward pass at `(states, inputs)` (module docs): the
/// sizes, the non-zeros of each knot's `F_x`, `F_u` (the problem's
/// [`Problem::dynamics_pattern`] where it states one, else as the
/// linearisation writes them at that point) and of its constraint
/// Jacobians as the linearisation writes them (entries that happen to be
/// zero there count as zeros). Allocates: a
/// measurement to run beside a benchmark, not inside it.
///
/// # Panics
/// If `states` or `inputs` do not have the problem's horizon and sizes.
pub fn riccati_flops<P: Problem>(
    problem: &P,
    states: &[DVector<f64>],
    inputs: &[DVector<f64>],
) -> RiccatiFlops {
    let (ndx, nu) = (problem.tangent_size(), problem.input_size());
    let (n, m) = (ndx as f64, nu as f64);
    let nm = n + m;
    let mut x_next = DVector::zeros(problem.state_size());
    let mut total = RiccatiFlops {
        dense: 0.0,
        structural: 0.0,
    };
    for k in 0..problem.horizon() {
        let nc = problem.num_constraints(k);
        let mut data = problem.create_knot_data(k);
        let mut d = KnotDerivatives::zeros(ndx, nu, nc);
        problem.step(k, &states[k], &inputs[k], &mut data, &mut x_next);
        problem.linearize(k, &states[k], &inputs[k], &mut data, &mut d);
        let nonzero = |v: &f64| *v != 0.0;
        let (f_nonzeros, f_columns) = match problem.dynamics_pattern(k) {
            Some(p) => (
                p.fx.nonzeros() + p.fu.nonzeros(),
                p.fx.nonzero_columns() + p.fu.nonzero_columns(),
            ),
            None => (
                d.fx.iter()
                    .chain(d.fu.iter())
                    .filter(|v| nonzero(v))
                    .count(),
                d.fx.column_iter()
                    .chain(d.fu.column_iter())
                    .filter(|c| c.iter().any(nonzero))
                    .count(),
            ),
        };
        let row_squares: f64 = (0..nc)
            .map(|i| {
                let r = d.constraint_x.row(i).iter().filter(|v| nonzero(v)).count()
                    + d.constraint_u.row(i).iter().filter(|v| nonzero(v)).count();
                (r * r) as f64
            })
            .sum();
        let cholesky = nm * nm * nm / 3.0;
        total.dense += nm * n * n + nm * nm * (n + nc as f64) + cholesky;
        let c = f_columns as f64;
        total.structural += n * f_nonzeros as f64 + n * c * c + row_squares + cholesky;
    }
    total
}

/// The core's peak rate of fused multiply-adds, in flop/s (two per lane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FmaPeak {
    /// On 4 lanes of doubles (256-bit vectors: the AVX2 path where the CPU
    /// has AVX2 and FMA, else the portable one, see `isa_256`).
    pub lanes_4: f64,
    /// On 8 lanes (512-bit, the AVX-512 path), when the CPU has AVX-512;
    /// `None` otherwise.
    pub lanes_8: Option<f64>,
    /// The path the 4-lane loop ran on ([`KernelPath::name`]).
    pub isa_256: &'static str,
    /// Whether the CPU running this has AVX-512 (x86-64-v4, detected at run
    /// time).
    pub cpu_has_avx512: bool,
    /// The path the solver's dense kernels run on ([`KernelPath::detected`]).
    pub kernel_path: &'static str,
}

/// `rounds` rounds of `ACCUMULATORS` independent `acc = acc·a + b` on
/// `LANES` (4 or 8) lanes, as a dense kernel: timed inside the path's
/// target-feature call.
struct FmaLoop<const LANES: usize, const ACCUMULATORS: usize> {
    rounds: usize,
}

impl<const LANES: usize, const ACCUMULATORS: usize> Kernel for FmaLoop<LANES, ACCUMULATORS> {
    /// Seconds taken.
    type Output = f64;

    #[inline(always)]
    fn run<I: Isa>(self, isa: I) -> f64 {
        let (a, b, one) = (black_box(0.999_999), black_box(1e-6), black_box(1.0));
        let start = Instant::now();
        let sum = if LANES == 8 {
            let (a, b) = (isa.splat8(a), isa.splat8(b));
            let mut acc = [isa.splat8(one); ACCUMULATORS];
            for _ in 0..self.rounds {
                for x in acc.iter_mut() {
                    *x = isa.mul_add8(*x, a, b);
                }
            }
            acc.iter()
                .map(|v| isa.array8(*v).iter().sum::<f64>())
                .sum::<f64>()
        } else {
            let (a, b) = (isa.splat4(a), isa.splat4(b));
            let mut acc = [isa.splat4(one); ACCUMULATORS];
            for _ in 0..self.rounds {
                for x in acc.iter_mut() {
                    *x = isa.mul_add4(*x, a, b);
                }
            }
            acc.iter()
                .map(|v| isa.array4(*v).iter().sum::<f64>())
                .sum::<f64>()
        };
        let seconds = start.elapsed().as_secs_f64();
        black_box(sum);
        seconds
    }
}

/// Flop/s of `rounds` rounds of `ACCUMULATORS` independent `acc = acc·a + b`
/// on `path`: more than a core's fused multiply-adds in flight (up to four
/// pipes × a latency of four cycles), few enough to stay in the vector
/// registers (16 with AVX2, 32 with AVX-512).
fn fma_rate<const LANES: usize, const ACCUMULATORS: usize>(path: KernelPath, rounds: usize) -> f64 {
    let seconds = run_on(path, FmaLoop::<LANES, ACCUMULATORS> { rounds });
    (rounds * ACCUMULATORS * LANES * 2) as f64 / seconds
}

/// The best of `tries` runs of about `seconds` each of the peak loop.
fn best_rate<const LANES: usize, const ACCUMULATORS: usize>(
    path: KernelPath,
    seconds: f64,
    tries: usize,
) -> f64 {
    // Calibrate the round count on a short run, then keep the fastest try
    // (a shared machine only ever slows a run down).
    let probe = 100_000;
    let rate = fma_rate::<LANES, ACCUMULATORS>(path, probe);
    let per_round = (ACCUMULATORS * LANES * 2) as f64;
    let rounds = ((seconds * rate / per_round) as usize).max(probe);
    (0..tries)
        .map(|_| fma_rate::<LANES, ACCUMULATORS>(path, rounds))
        .fold(0.0, f64::max)
}

/// Runs of the FMA loop per width; the fastest counts.
pub const PEAK_RUNS: usize = 50;
/// Length of one run (s): short, so that some run falls between the time
/// slices of a busy machine.
pub const PEAK_RUN_S: f64 = 0.002;

/// Measures the core's fused multiply-add peak: the fastest of
/// [`PEAK_RUNS`] runs of [`PEAK_RUN_S`] on each width, on the kernels'
/// own paths (AVX2 for 4 lanes, AVX-512 for 8, where the CPU has them).
pub fn fma_peak() -> FmaPeak {
    let available = KernelPath::available();
    let path_256 = if available.contains(&KernelPath::Avx2) {
        KernelPath::Avx2
    } else {
        KernelPath::Portable
    };
    let cpu_has_avx512 = available.contains(&KernelPath::Avx512);
    let lanes_8 =
        cpu_has_avx512.then(|| best_rate::<8, 24>(KernelPath::Avx512, PEAK_RUN_S, PEAK_RUNS));
    FmaPeak {
        lanes_4: best_rate::<4, 12>(path_256, PEAK_RUN_S, PEAK_RUNS),
        lanes_8,
        isa_256: path_256.name(),
        cpu_has_avx512,
        kernel_path: KernelPath::detected().name(),
    }
}
