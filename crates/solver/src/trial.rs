//! Trial points of the line search: the step of length `α` applied in the
//! configured [`ForwardPass`], evaluated knot by knot into the trial buffers.

use nalgebra::DVector;

use crate::barrier::StageBarrier;
use crate::dense;
use crate::knot::{all_finite, evaluate_knot};
use crate::problem::Problem;
use crate::settings::ForwardPass;
use crate::workspace::{KnotEval, Workspace};

/// The figures of one evaluated iterate.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Evaluation {
    /// The problem's cost (no barrier).
    pub problem_cost: f64,
    /// The barrier terms.
    pub barrier_cost: f64,
    /// Largest gap `‖f(x_k, u_k) ⊖ x_{k+1}‖∞`.
    pub max_gap: f64,
    /// Sum of the gaps' 1-norms.
    pub gap_l1: f64,
    /// Smallest row value.
    pub min_constraint: f64,
}

impl Evaluation {
    /// Nothing evaluated yet.
    pub const EMPTY: Self = Self {
        problem_cost: 0.0,
        barrier_cost: 0.0,
        max_gap: 0.0,
        gap_l1: 0.0,
        min_constraint: f64::INFINITY,
    };

    /// No finite figures (a non-finite initial guess).
    pub const NAN: Self = Self {
        problem_cost: f64::NAN,
        barrier_cost: f64::NAN,
        max_gap: f64::NAN,
        gap_l1: f64::NAN,
        min_constraint: f64::NAN,
    };

    /// The barrier problem's objective: what the line search decreases.
    pub fn penalized_cost(&self) -> f64 {
        self.problem_cost + self.barrier_cost
    }

    /// The merit: penalised cost plus the weighted gap norms.
    pub fn merit(&self, gap_weight: f64) -> f64 {
        self.penalized_cost() + gap_weight * self.gap_l1
    }

    /// Adds one knot's figures; `Err` if any was not finite.
    pub fn add_knot(&mut self, ev: &KnotEval) -> Result<(), ()> {
        if !ev.finite {
            return Err(());
        }
        self.problem_cost += ev.problem_cost;
        self.barrier_cost += ev.barrier_cost;
        self.min_constraint = self.min_constraint.min(ev.min_constraint);
        Ok(())
    }

    /// Adds one knot's gap; `Err` if the knot's state or gap is not finite.
    pub fn add_gap(&mut self, state: &DVector<f64>, gap: &DVector<f64>) -> Result<(), ()> {
        if !all_finite(state.as_slice()) || !all_finite(gap.as_slice()) {
            return Err(());
        }
        // Over the slice: `amax` and `lp_norm(1)` (a `powf`) are the same
        // sums, slower.
        let gap = gap.as_slice();
        self.max_gap = self
            .max_gap
            .max(gap.iter().fold(0.0, |m, g| m.max(g.abs())));
        self.gap_l1 += gap.iter().fold(0.0, |s, g| s + g.abs());
        Ok(())
    }
}

impl<D> Workspace<D> {
    /// The trial of step `alpha` into the trial buffers (`corrected`: with
    /// the second-order correction's step, multiple shooting only). `Err`
    /// when a non-finite value appears (the trial is then rejected).
    ///
    /// - [`ForwardPass::Nonlinear`]: `û_k = u_k + α k_k + K_k (x̂_k ⊖ x_k)`,
    ///   `x̂_{k+1} = f(x̂_k, û_k) ⊕ (−(1 − α) f̄_{k+1})`.
    /// - [`ForwardPass::MultipleShooting`]: `û_k = u_k + α δu_k`,
    ///   `x̂_{k+1} = x_{k+1} ⊕ α δx_{k+1}` along the full step stored by the
    ///   model (the step is linear in `α`, `δx_0 = 0`), plus the
    ///   correction's step when `corrected`.
    pub(crate) fn trial<P: Problem<KnotData = D>>(
        &mut self,
        problem: &P,
        pass: ForwardPass,
        alpha: f64,
        corrected: bool,
        barrier: &StageBarrier,
    ) -> Result<Evaluation, ()> {
        let n = self.horizon;
        let mut e = Evaluation::EMPTY;
        self.trial_states[0].copy_from(&self.states[0]);
        self.trial_gaps[0].as_mut_slice().fill(0.0);
        for k in 0..n {
            self.prefetch_trial(problem, k, corrected);
            self.trial_input(problem, pass, k, alpha, corrected);
            let ev = evaluate_knot(
                problem,
                k,
                false,
                &self.trial_states[k],
                &self.trial_inputs[k],
                &mut self.knots[k],
                barrier,
            );
            e.add_knot(&ev)?;
            if self.trial_next_state(problem, pass, k, alpha, corrected) {
                let (next, gap) = (&self.trial_states[k + 1], &self.trial_gaps[k + 1]);
                e.add_gap(next, gap)?;
            }
        }
        let ev = evaluate_knot(
            problem,
            n,
            true,
            &self.trial_states[n],
            &self.trial_inputs[n - 1],
            &mut self.knots[n],
            barrier,
        );
        e.add_knot(&ev)?;
        Ok(e)
    }

    /// The longest step along the last trial's row changes (that trial of
    /// step `alpha`, its rows still in the knots) that keeps every row that
    /// holds, `g₀ > 0`, at least `(1 − fraction) g₀`; `None` when no row
    /// falls that far ([`crate::BoundaryStep`]). Rows not yet in are skipped.
    pub(crate) fn boundary_step(
        &self,
        alpha: f64,
        fraction: f64,
        barrier: &StageBarrier,
    ) -> Option<f64> {
        let mut longest = f64::INFINITY;
        for kw in &self.knots {
            let rows = kw.linearized_g.iter().zip(kw.g.iter()).zip(&kw.late_rows);
            for ((&g0, &g1), &late) in rows {
                if g0 > 0.0 && g1 < (1.0 - fraction) * g0 && barrier.of_row(late).is_some() {
                    longest = longest.min(alpha * fraction * g0 / (g0 - g1));
                }
            }
        }
        longest.is_finite().then_some(longest)
    }

    /// The trial input of knot `k`.
    fn trial_input<P: Problem<KnotData = D>>(
        &mut self,
        problem: &P,
        pass: ForwardPass,
        k: usize,
        alpha: f64,
        corrected: bool,
    ) {
        let u = &mut self.trial_inputs[k];
        u.copy_from(&self.inputs[k]);
        match pass {
            ForwardPass::Nonlinear => {
                problem.difference(&self.states[k], &self.trial_states[k], &mut self.dx);
                u.axpy(alpha, &self.feedforward[k], 1.0);
                dense::gemv_acc(
                    u.as_mut_slice(),
                    1.0,
                    self.feedback[k].as_slice(),
                    self.dx.as_slice(),
                );
            }
            ForwardPass::MultipleShooting => {
                u.axpy(alpha, &self.step_du[k], 1.0);
                if corrected {
                    u.axpy(1.0, &self.soc_du[k], 1.0);
                }
            }
        }
    }

    /// The trial state of knot `k + 1` and its gap, after knot `k` was
    /// evaluated; returns whether the gap may be non-zero (else it is zero
    /// and needs no check).
    fn trial_next_state<P: Problem<KnotData = D>>(
        &mut self,
        problem: &P,
        pass: ForwardPass,
        k: usize,
        alpha: f64,
        corrected: bool,
    ) -> bool {
        let x_next = &self.knots[k].x_next;
        let next = &mut self.trial_states[k + 1];
        let trial_gap = &mut self.trial_gaps[k + 1];
        match pass {
            ForwardPass::Nonlinear => {
                let gap = &self.gaps[k + 1];
                if alpha >= 1.0 || gap.iter().all(|g| *g == 0.0) {
                    next.copy_from(x_next);
                    trial_gap.as_mut_slice().fill(0.0);
                    return false;
                }
                // Keep the fraction (1 − α) of the gap: x̂' = f(x̂, û) ⊕ (−(1 − α) gap).
                self.dx_next.copy_from(gap);
                self.dx_next.scale_mut(alpha - 1.0);
                problem.integrate(x_next, &self.dx_next, next);
            }
            ForwardPass::MultipleShooting => {
                // x̂' = x' ⊕ (α δx' (+ δx'^s))
                self.dx.copy_from(&self.step_dx[k + 1]);
                self.dx.scale_mut(alpha);
                if corrected {
                    self.dx.axpy(1.0, &self.soc_dx[k + 1], 1.0);
                }
                problem.integrate(&self.states[k + 1], &self.dx, next);
            }
        }
        problem.difference(next, x_next, trial_gap);
        true
    }
}
