//! Figures of a candidate solution, computed from its states and inputs
//! alone: the cost split, the dynamics gaps, the smallest
//! constraint value and the contact wrenches.

use nalgebra::DVector;
use sbcd_solver::Problem;

use crate::SbcdProblem;
use crate::constraint::RowKind;
use crate::cost_part::{CostBreakdown, CostPart};
use sbcd_model::wrench::{Wrench, end_wrenches};

/// Everything a solution file and a summary table report.
#[derive(Debug, Clone, PartialEq)]
pub struct SolutionFigures {
    /// The cost and its parts.
    pub cost: CostBreakdown,
    /// Largest `‖f(x_k, u_k) ⊖ x_{k+1}‖_∞`.
    pub max_gap: f64,
    /// Smallest active constraint value (`+∞` if there is none).
    pub min_constraint: f64,
    /// Per interval, per end: the world-frame wrench at the interval's start.
    pub wrenches: Vec<Vec<Wrench>>,
}

impl SbcdProblem {
    /// Evaluates a candidate solution (`N + 1` states, `N` inputs).
    pub fn evaluate(&self, states: &[DVector<f64>], inputs: &[DVector<f64>]) -> SolutionFigures {
        let horizon = self.horizon();
        let layout = self.layout();
        let definition = self.definition();
        let settings = definition.barrier.settings();
        let barrier = settings.last();
        let mut data = self.create_knot_data(0);
        let mut next = DVector::zeros(layout.nx());
        let mut gap = DVector::zeros(layout.ndx());
        let mut rows = DVector::zeros(self.num_constraints(0));
        let mut cost = CostBreakdown::default();
        let mut max_gap: f64 = 0.0;
        let mut min_constraint = f64::INFINITY;
        let mut wrenches = Vec::with_capacity(horizon);
        for k in 0..=horizon {
            let x = states[k].as_slice();
            let u = inputs[k.min(horizon - 1)].as_slice();
            cost[CostPart::Task] += self.task_cost(k, x, u);
            if k == horizon {
                break;
            }
            cost[CostPart::Complementarity] += self.complementarity_cost(k, x, u);
            self.constraints(k, &states[k], &inputs[k], &mut data, &mut rows);
            for r in 0..rows.len() {
                if self.constraint_row_active(k, r) {
                    cost[CostPart::Limit] += barrier.value(rows[r]);
                    min_constraint = min_constraint.min(rows[r]);
                }
            }
            self.step(k, &states[k], &inputs[k], &mut data, &mut next);
            self.difference(&states[k + 1], &next, &mut gap);
            max_gap = max_gap.max(gap.amax());
            let mut per_end = vec![
                Wrench {
                    force: Default::default(),
                    moment: Default::default()
                };
                layout.n_ends
            ];
            end_wrenches(definition.robot.mass, x, u, &mut per_end);
            wrenches.push(per_end);
        }
        cost.sum_total(settings.is_interior_point());
        SolutionFigures {
            cost,
            max_gap,
            min_constraint,
            wrenches,
        }
    }

    /// Whether constraint row `row` of interval `knot` is active (not a
    /// placeholder: a contact row of an end in the air, a clearance row of
    /// an end in contact).
    pub fn constraint_row_active(&self, knot: usize, row: usize) -> bool {
        let context = self.constraint_context();
        let rows = context.row_layout();
        if context.start_wrench_rows_past(knot) && rows.is_start_wrench_row(row) {
            return false;
        }
        let contacts = &self.definition().contacts;
        match rows.row_kind(row) {
            None => false,
            Some((RowKind::Duration | RowKind::Box, _, _)) => true,
            Some((_, None, _)) => true,
            Some((RowKind::Extent, Some(end), edge)) => contacts
                .surface(knot, end)
                .is_some_and(|s| edge < self.definition().surfaces[s].edges()),
            Some((RowKind::Clearance, Some(end), _)) => !contacts.in_contact(knot, end),
            Some((_, Some(end), _)) => contacts.in_contact(knot, end),
        }
    }
}
