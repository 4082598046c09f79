//! The Riccati recursion with gaps, the second-order correction's
//! recursion, and the quadratic model along the full step (the maths is in
//! the crate documentation).

use crate::dense::{self, Part, Start};
use crate::knot::all_finite;
use crate::workspace::{Jacobian, Workspace};

/// The quadratic model along the search direction: the cost changes by
/// `α slope + ½ α² curvature`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Model {
    pub slope: f64,
    pub curvature: f64,
    pub feedforward_norm: f64,
}

impl Model {
    /// The decrease the model predicts for the full step.
    pub fn full_step_decrease(&self) -> f64 {
        -(self.slope + 0.5 * self.curvature)
    }
}

/// Why a backward pass stopped.
pub(crate) enum BackwardFailure {
    /// `Q_uu + ρI` is not positive definite at this knot.
    Factorization,
    /// The value function became non-finite at this knot.
    NonFinite(usize),
}

impl<D> Workspace<D> {
    /// The Riccati recursion with gaps, regularisation `reg` on `Q_uu`.
    pub(crate) fn backward(&mut self, reg: f64) -> Result<(), BackwardFailure> {
        let ws = self;
        let n = ws.horizon;
        let ndx = ws.ndx;
        {
            let d = &ws.knots[n].derivs;
            let vxx = &mut ws.vxx[n];
            // Symmetrise: the recursion relies on V_xx = V_xxᵀ exactly.
            for j in 0..ndx {
                for i in j..ndx {
                    let s = 0.5 * (d.cost_xx[(i, j)] + d.cost_xx[(j, i)]);
                    vxx[(i, j)] = s;
                    vxx[(j, i)] = s;
                }
            }
            ws.vx[n].as_mut_slice().copy_from_slice(d.cost_x.as_slice());
            ws.value_gradient[n]
                .as_mut_slice()
                .copy_from_slice(d.cost_x.as_slice());
            dense::gemv_acc(
                ws.vx[n].as_mut_slice(),
                1.0,
                vxx.as_slice(),
                ws.gaps[n].as_slice(),
            );
            if !all_finite(ws.vx[n].as_slice()) {
                return Err(BackwardFailure::NonFinite(n));
            }
        }
        for k in (0..n).rev() {
            ws.prefetch_backward(k);
            ws.knot_q_blocks(k);
            ws.factor_knot(k, reg)?;
        }
        Ok(())
    }

    /// Knot `k`'s `Q_xx`, `Q_ux` (scratch), `Q_uu`'s lower triangle (in the
    /// factor panel) and `Q_x`, `Q_u` from `V_{k+1}` and the knot's blocks.
    fn knot_q_blocks(&mut self, k: usize) {
        let ws = self;
        let (ndx, nu) = (ws.ndx, ws.nu);
        use Part::{Full, Lower};
        let small = dense::is_small(ndx, nu);
        let kw = &ws.knots[k];
        let d = &kw.derivs;
        let vxx_next = ws.vxx[k + 1].as_slice();
        let vx_next = ws.vx[k + 1].as_slice();
        let (fx, fu) = (d.fx.as_slice(), d.fu.as_slice());
        // The panel [Q_uu + ρI; Q_xu; q_uᵀ] (its lower part), of leading
        // dimension mp: the products write Q_uu's lower triangle into it.
        let mp = nu + ndx + 1;
        let panel = ws.factor_panel.as_mut_slice();
        // Mostly-zero F (see `linearize_knot`) runs the four F products
        // over its non-zeros: M = V'F_x and N = V'F_u as column axpys,
        // then Q_xx = MᵀF_x, Q_ux = NᵀF_x, Q_uu = NᵀF_u on the
        // transposes of M and N (V' symmetric, so Mᵀ = F_xᵀV').
        if kw.sparse_dynamics {
            let (sfx, sfu) = (&kw.fx_sparse, &kw.fu_sparse);
            let (m, nn) = (ws.vxx_fx.as_mut_slice(), ws.vxx_fu.as_mut_slice());
            dense::gemm_sparse_right(m, ndx, ndx, Start::Zero, vxx_next, sfx, Full);
            dense::gemm_sparse_right(nn, ndx, ndx, Start::Zero, vxx_next, sfu, Full);
            // F_xᵀ and F_uᵀ are not needed here: their buffers hold Mᵀ and Nᵀ.
            let (m_t, n_t) = (ws.fx_t.as_mut_slice(), ws.fu_t.as_mut_slice());
            dense::transpose(m_t, m, ndx, ndx);
            dense::transpose(n_t, nn, ndx, nu);
            // The symmetric Q_xx and Q_uu on their lower triangles, which
            // is all that the factorisation and V_xx read.
            let (qxx, qux) = (ws.qxx.as_mut_slice(), ws.qux.as_mut_slice());
            let (lxx, lux, luu) = (
                Start::From(d.cost_xx.as_slice()),
                Start::From(d.cost_ux.as_slice()),
                Start::From(d.cost_uu.as_slice()),
            );
            dense::gemm_sparse_right(qxx, ndx, ndx, lxx, m_t, sfx, Lower);
            dense::gemm_sparse_right(qux, nu, nu, lux, n_t, sfx, Full);
            dense::gemm_sparse_right(panel, mp, nu, luu, n_t, sfu, Lower);
        } else {
            // V'F (V' symmetric, so V'ᵀF = V'F): V' itself serves as its
            // own transpose for either kernel.
            let (vxx_fx, vxx_fu) = (ws.vxx_fx.as_mut_slice(), ws.vxx_fu.as_mut_slice());
            for (c, f, cols) in [(vxx_fx, fx, ndx), (vxx_fu, fu, nu)] {
                dense::gemm_tn_via_transpose(
                    small, c, ndx, ndx, cols, ndx, 1.0, vxx_next, vxx_next, f, 0.0, Full,
                );
            }
            // Q blocks (lower triangles of the symmetric ones) as NN products
            // with Fᵀ on explicit transposes (n² copies against n³ products).
            let (fx_t, fu_t) = (ws.fx_t.as_mut_slice(), ws.fu_t.as_mut_slice());
            if !small {
                dense::transpose(fx_t, fx, ndx, ndx);
                dense::transpose(fu_t, fu, ndx, nu);
            }
            let (vxx_fx, vxx_fu) = (ws.vxx_fx.as_slice(), ws.vxx_fu.as_slice());
            let (fx_t, fu_t) = (ws.fx_t.as_slice(), ws.fu_t.as_slice());
            // Q_xx = l_xx + F_xᵀ(V'F_x), Q_ux = l_ux + F_uᵀ(V'F_x), and
            // Q_uu = l_uu + F_uᵀ(V'F_u) in the panel (l_uu's lower triangle first).
            ws.qxx.as_mut_slice().copy_from_slice(d.cost_xx.as_slice());
            ws.qux.as_mut_slice().copy_from_slice(d.cost_ux.as_slice());
            let luu = d.cost_uu.as_slice();
            for j in 0..nu {
                panel[j * mp + j..j * mp + nu].copy_from_slice(&luu[j * nu + j..(j + 1) * nu]);
            }
            #[rustfmt::skip]
            let blocks = [
                (ws.qxx.as_mut_slice(), ndx, ndx, ndx, fx, fx_t, vxx_fx, Lower),
                (ws.qux.as_mut_slice(), nu, nu, ndx, fu, fu_t, vxx_fx, Full),
                (&mut panel[..], mp, nu, nu, fu, fu_t, vxx_fu, Lower),
            ];
            for (q, ldq, rows, cols, f, f_t, v_f, part) in blocks {
                dense::gemm_tn_via_transpose(
                    small, q, ldq, rows, cols, ndx, 1.0, f, f_t, v_f, 1.0, part,
                );
            }
        }
        ws.qx.as_mut_slice().copy_from_slice(d.cost_x.as_slice());
        kw.f_gemv_tn(Jacobian::State, ws.qx.as_mut_slice(), 1.0, vx_next, 1.0);
        ws.qu.as_mut_slice().copy_from_slice(d.cost_u.as_slice());
        kw.f_gemv_tn(Jacobian::Input, ws.qu.as_mut_slice(), 1.0, vx_next, 1.0);
    }

    /// Knot `k`'s factorisation of the panel `[Q_uu + ρI; Q_xu; q_uᵀ]`
    /// (after [`Self::knot_q_blocks`]), its `V_xx`, `V_x`, gains and factor.
    fn factor_knot(&mut self, k: usize, reg: f64) -> Result<(), BackwardFailure> {
        let ws = self;
        let (ndx, nu) = (ws.ndx, ws.nu);
        let small = dense::is_small(ndx, nu);
        let mp = nu + ndx + 1;
        let panel = ws.factor_panel.as_mut_slice();
        use Part::Lower;
        // The rest of the panel, factorised in one pass: L, then
        // Yᵀ = Q_xu L⁻ᵀ and yᵀ = (L⁻¹ q_u)ᵀ.
        let qu = ws.qu.as_slice();
        for j in 0..nu {
            let col = &mut panel[j * mp..(j + 1) * mp];
            col[j] += reg;
            col[nu + ndx] = qu[j];
        }
        dense::transpose_strided(&mut panel[nu..], mp, ws.qux.as_slice(), nu, nu, ndx);
        if !dense::cholesky_panel(panel, mp, nu) {
            return Err(BackwardFailure::Factorization);
        }
        // L is kept per knot for the chord model and the second-order
        // corrections; y for V_x.
        let factor = ws.factors[k].as_mut_slice();
        let y = ws.scaled_qu.as_mut_slice();
        for j in 0..nu {
            let col = &panel[j * mp..(j + 1) * mp];
            factor[j * nu + j..(j + 1) * nu].copy_from_slice(&col[j..nu]);
            y[j] = col[nu + ndx];
        }
        // V_xx = Q_xx − Q_xuQ_uu⁻¹Q_ux = Q_xx − YᵀY, V_x = Q_x − Yᵀy, on
        // the panel's Yᵀ (tiny passes: gemm_tn's dot products on a copy of Y).
        let y_t = &panel[nu..];
        let qxx = ws.qxx.as_mut_slice();
        if small {
            let yy = ws.scaled_qux.as_mut_slice();
            dense::transpose_strided(yy, nu, y_t, mp, ndx, nu);
            dense::gemm_tn(qxx, ndx, ndx, ndx, nu, -1.0, yy, yy, 1.0, Lower);
        } else {
            dense::gemm_nt(qxx, ndx, ndx, ndx, nu, -1.0, y_t, mp, y_t, mp, 1.0, Lower);
        }
        // Q_xx is not needed after this: swap it in as V_xx instead of copying.
        std::mem::swap(&mut ws.qxx, &mut ws.vxx[k]);
        let vxx = &mut ws.vxx[k];
        dense::mirror_lower(vxx.as_mut_slice(), ndx);
        let vx = &mut ws.vx[k];
        vx.as_mut_slice().copy_from_slice(ws.qx.as_slice());
        dense::gemv_as_dots(vx.as_mut_slice(), -1.0, y_t, mp, y, 1.0);
        // [Kᵀ; kᵀ] = −[Yᵀ; yᵀ] L⁻¹ by one substitution on the panel's
        // rows (K = −L⁻ᵀY, k = −L⁻ᵀy), then K in its readers' layout.
        dense::negated_right_solve(panel, mp, nu);
        let ff = &mut ws.feedforward[k];
        let fb = &mut ws.feedback[k];
        dense::transpose_strided(fb.as_mut_slice(), nu, &panel[nu..], mp, ndx, nu);
        for (j, f) in ff.iter_mut().enumerate() {
            *f = panel[j * mp + nu + ndx];
        }
        ws.value_gradient[k]
            .as_mut_slice()
            .copy_from_slice(vx.as_slice());
        if k > 0 {
            dense::gemv_acc(
                vx.as_mut_slice(),
                1.0,
                vxx.as_slice(),
                ws.gaps[k].as_slice(),
            );
        }
        if !all_finite(vx.as_slice()) || !all_finite(ff.as_slice()) {
            return Err(BackwardFailure::NonFinite(k));
        }
        Ok(())
    }

    /// The chord model at the current linearisation: the Newton step's
    /// predicted decrease `½ Σ_k ‖L_k⁻¹ q_u,k‖²` with the new gradients and
    /// transitions but the last backward pass's factors `L_k` and feedback
    /// `K_k`, through `q_u,k = ℓ_u,k + F_u,kᵀ v_{k+1}`,
    /// `v_k = ℓ_x,k + F_x,kᵀ v_{k+1} + K_kᵀ q_u,k` (gap-corrected like the
    /// backward pass's `V_x`). Writes the value gradients and the
    /// feedforward `−L_k⁻ᵀ L_k⁻¹ q_u,k` it implies.
    pub(crate) fn chord_model(&mut self) -> Model {
        let ws = self;
        let (n, nu) = (ws.horizon, ws.nu);
        ws.value_gradient[n]
            .as_mut_slice()
            .copy_from_slice(ws.knots[n].derivs.cost_x.as_slice());
        ws.vx[n].copy_from(&ws.value_gradient[n]);
        dense::gemv_acc(
            ws.vx[n].as_mut_slice(),
            1.0,
            ws.vxx[n].as_slice(),
            ws.gaps[n].as_slice(),
        );
        let mut decrease = 0.0;
        let mut feedforward_norm: f64 = 0.0;
        for k in (0..n).rev() {
            ws.prefetch_chord(k);
            let kw = &ws.knots[k];
            let d = &kw.derivs;
            let (vx_now, vx_rest) = ws.vx.split_at_mut(k + 1);
            let v_next = vx_rest[0].as_slice();
            ws.qu.as_mut_slice().copy_from_slice(d.cost_u.as_slice());
            kw.f_gemv_tn(Jacobian::Input, ws.qu.as_mut_slice(), 1.0, v_next, 1.0);
            ws.qx.as_mut_slice().copy_from_slice(d.cost_x.as_slice());
            kw.f_gemv_tn(Jacobian::State, ws.qx.as_mut_slice(), 1.0, v_next, 1.0);
            let l = ws.factors[k].as_slice();
            let y = ws.scaled_qu.as_mut_slice();
            y.copy_from_slice(ws.qu.as_slice());
            dense::solve_lower_in_place(l, nu, y);
            decrease += 0.5 * dense::dot(y, y);
            let ff = &mut ws.feedforward[k];
            negated_transposed_solve(l, nu, y, ff.as_mut_slice());
            feedforward_norm = feedforward_norm.max(ff.amax());
            let v = &mut ws.value_gradient[k];
            v.copy_from(&ws.qx);
            dense::gemv_tn(
                v.as_mut_slice(),
                1.0,
                ws.feedback[k].as_slice(),
                ws.qu.as_slice(),
                1.0,
            );
            let vx = &mut vx_now[k];
            vx.copy_from(v);
            if k > 0 {
                dense::gemv_acc(
                    vx.as_mut_slice(),
                    1.0,
                    ws.vxx[k].as_slice(),
                    ws.gaps[k].as_slice(),
                );
            }
        }
        // The Newton step of the model: slope −2d and curvature 2d.
        Model {
            slope: -2.0 * decrease,
            curvature: 2.0 * decrease,
            feedforward_norm,
        }
    }

    /// The second-order correction's feedforward: the response of the last
    /// backward pass's affine policy to extra gaps `soc_residual` (no cost
    /// gradient), `k^s_k = −Q_uu⁻¹ F_uᵀ v_{k+1}` with
    /// `v_k = F_xᵀ v_{k+1} + K_kᵀ F_uᵀ v_{k+1} + V_xx,k r_k`, `v_N = V_xx,N r_N`.
    pub(crate) fn soc_backward(&mut self) {
        let ws = self;
        let (n, nu) = (ws.horizon, ws.nu);
        ws.soc_v.as_mut_slice().fill(0.0);
        dense::gemv_acc(
            ws.soc_v.as_mut_slice(),
            1.0,
            ws.vxx[n].as_slice(),
            ws.soc_residual[n].as_slice(),
        );
        for k in (0..n).rev() {
            ws.prefetch_soc_backward(k);
            let kw = &ws.knots[k];
            let v = ws.soc_v.as_slice();
            kw.f_gemv_tn(Jacobian::Input, ws.soc_qu.as_mut_slice(), 1.0, v, 0.0);
            kw.f_gemv_tn(Jacobian::State, ws.soc_qx.as_mut_slice(), 1.0, v, 0.0);
            let l = ws.factors[k].as_slice();
            let y = ws.soc_y.as_mut_slice();
            y.copy_from_slice(ws.soc_qu.as_slice());
            dense::solve_lower_in_place(l, nu, y);
            negated_transposed_solve(l, nu, y, ws.soc_feedforward[k].as_mut_slice());
            ws.soc_v.copy_from(&ws.soc_qx);
            dense::gemv_tn(
                ws.soc_v.as_mut_slice(),
                1.0,
                ws.feedback[k].as_slice(),
                ws.soc_qu.as_slice(),
                1.0,
            );
            if k > 0 {
                dense::gemv_acc(
                    ws.soc_v.as_mut_slice(),
                    1.0,
                    ws.vxx[k].as_slice(),
                    ws.soc_residual[k].as_slice(),
                );
            }
        }
        // The correction's own step through the linearised dynamics, once,
        // so that each corrected trial only adds it:
        // δu^s_k = k^s_k + K_k δx^s_k, δx^s_{k+1} = F_x δx^s_k + F_u δu^s_k + r_{k+1}.
        ws.soc_dx[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            ws.prefetch_soc_step(k);
            let kw = &ws.knots[k];
            let (done, rest) = ws.soc_dx.split_at_mut(k + 1);
            let dx = done[k].as_slice();
            let du = &mut ws.soc_du[k];
            du.copy_from(&ws.soc_feedforward[k]);
            dense::gemv_acc(du.as_mut_slice(), 1.0, ws.feedback[k].as_slice(), dx);
            let next = &mut rest[0];
            next.copy_from(&ws.soc_residual[k + 1]);
            kw.f_gemv_acc(Jacobian::State, next.as_mut_slice(), 1.0, dx);
            kw.f_gemv_acc(Jacobian::Input, next.as_mut_slice(), 1.0, du.as_slice());
        }
    }

    /// Adds the excess of the trial's gaps over the linear model's,
    /// `ĝ_k − (1 − α) g_k`, to the correction's residuals (`fresh`: set them).
    pub(crate) fn accumulate_soc_residual(&mut self, alpha: f64, fresh: bool) {
        let ws = self;
        for k in 1..=ws.horizon {
            let r = &mut ws.soc_residual[k];
            if fresh {
                r.as_mut_slice().fill(0.0);
            }
            r.axpy(1.0, &ws.trial_gaps[k], 1.0);
            r.axpy(alpha - 1.0, &ws.gaps[k], 1.0);
        }
    }

    /// Rolls the full step through the linearised dynamics and measures the
    /// quadratic cost model along it.
    pub(crate) fn model_along_step(&mut self) -> Model {
        let ws = self;
        let n = ws.horizon;
        let mut slope = 0.0;
        let mut curvature = 0.0;
        let mut feedforward_norm: f64 = 0.0;
        ws.dx.as_mut_slice().fill(0.0);
        for k in 0..n {
            ws.prefetch_model(k);
            let kw = &ws.knots[k];
            let d = &kw.derivs;
            let dx = ws.dx.as_slice();
            // du = k + K dx
            ws.du.copy_from(&ws.feedforward[k]);
            dense::gemv_acc(ws.du.as_mut_slice(), 1.0, ws.feedback[k].as_slice(), dx);
            feedforward_norm = feedforward_norm.max(ws.feedforward[k].amax());
            ws.step_dx[k].copy_from(&ws.dx);
            ws.step_du[k].copy_from(&ws.du);
            let du = ws.du.as_slice();
            slope += dense::dot(d.cost_x.as_slice(), dx) + dense::dot(d.cost_u.as_slice(), du);
            // dxᵀ l_xx dx + 2 duᵀ l_ux dx + duᵀ l_uu du
            ws.tmp_x.as_mut_slice().fill(0.0);
            dense::gemv_acc(ws.tmp_x.as_mut_slice(), 1.0, d.cost_xx.as_slice(), dx);
            ws.tmp_u.as_mut_slice().fill(0.0);
            dense::gemv_acc(ws.tmp_u.as_mut_slice(), 2.0, d.cost_ux.as_slice(), dx);
            dense::gemv_acc(ws.tmp_u.as_mut_slice(), 1.0, d.cost_uu.as_slice(), du);
            curvature += dense::dot(ws.tmp_x.as_slice(), dx) + dense::dot(ws.tmp_u.as_slice(), du);
            // dx' = F_x dx + F_u du + gap
            ws.dx_next.copy_from(&ws.gaps[k + 1]);
            kw.f_gemv_acc(Jacobian::State, ws.dx_next.as_mut_slice(), 1.0, dx);
            kw.f_gemv_acc(Jacobian::Input, ws.dx_next.as_mut_slice(), 1.0, du);
            std::mem::swap(&mut ws.dx, &mut ws.dx_next);
        }
        ws.step_dx[n].copy_from(&ws.dx);
        let d = &ws.knots[n].derivs;
        let dx = ws.dx.as_slice();
        slope += dense::dot(d.cost_x.as_slice(), dx);
        ws.tmp_x.as_mut_slice().fill(0.0);
        dense::gemv_acc(ws.tmp_x.as_mut_slice(), 1.0, d.cost_xx.as_slice(), dx);
        curvature += dense::dot(ws.tmp_x.as_slice(), dx);
        Model {
            slope,
            curvature,
            feedforward_norm,
        }
    }
}

/// `out = −L⁻ᵀ y` with the factor `L` (`n × n`) of a backward pass.
fn negated_transposed_solve(l: &[f64], n: usize, y: &[f64], out: &mut [f64]) {
    for (o, v) in out.iter_mut().zip(y) {
        *o = -v;
    }
    dense::solve_lower_transposed_in_place(l, n, out);
}

#[cfg(test)]
mod tests {
    //! Guards: at the point of the last backward pass, the chord model is
    //! that pass's own model (same predicted decrease, same feedforward),
    //! so the chord test measures what the confirming backward pass would.

    use crate::benchmarks::Unicycle;
    use crate::knot::{BarrierCurvature, Order};
    use crate::{NoObserver, RelaxedLogBarrier, Settings, Solver, StageBarrier, Status};

    #[test]
    fn the_chord_model_at_the_factorised_point_is_the_newton_model() {
        let problem = Unicycle::benchmark(40);
        let (xs, us) = problem.initial_guess();
        // Two steps: a gap-free point (nonlinear rollouts) short of the optimum.
        let settings = Settings {
            max_iterations: 2,
            ..Settings::default()
        };
        let mut solver = Solver::new(&problem, settings).unwrap();
        let report = solver.solve(&problem, &xs, &us, &mut NoObserver).unwrap();
        assert_eq!(report.status, Status::IterationLimit);
        let rows = RelaxedLogBarrier::new(1.0, 1.0);
        let barrier = StageBarrier {
            rows,
            late: Some(rows),
        };
        let mode = BarrierCurvature::GaussNewton;
        solver
            .linearize(&problem, &barrier, mode, Order::Second)
            .unwrap();
        assert!(solver.ws.backward(0.0).is_ok());
        let newton = solver.ws.model_along_step();
        let feedforward = solver.ws.feedforward.clone();
        solver
            .linearize(&problem, &barrier, mode, Order::First)
            .unwrap();
        let chord = solver.ws.chord_model();
        let decrease = newton.full_step_decrease();
        assert!(decrease > 1e-3, "a point short of the optimum: {decrease}");
        assert!((chord.full_step_decrease() - decrease).abs() <= 1e-9 * decrease);
        for (a, b) in solver.ws.feedforward.iter().zip(&feedforward) {
            assert!((a - b).amax() <= 1e-9 * b.amax().max(1e-12));
        }
    }
}
