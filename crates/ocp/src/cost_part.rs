//! The table of the parts of the reported cost `J`, read by everything
//! that names them (the solution file's `cost`, the CLI's summary line,
//! the Python package's `cost` dict).
//!
//! ```text
//! J = task + complementarity            (interior-point mode)
//! J = task + complementarity + limit    (fixed mode: the barrier is part of the objective)
//! ```
//!
//! The solver's own split, in its report and the iteration log
//! (`problem_cost`, `barrier_cost`), is coarser: `problem_cost` is the sum
//! of the parts the problem's cost returns, `barrier_cost` the barrier part.
//! A new cost term is one entry of [`CostPart::ALL`] (with its arms below)
//! plus its formula (in the problem's cost and its sum in
//! `SbcdProblem::evaluate`); the solution file then writes one field more,
//! a format change that the test of [`CostPart::FILE_FIELDS`] makes explicit.

use std::ops::{Index, IndexMut};

/// One part of `J`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CostPart {
    /// Σ task-tracking terms (running and terminal).
    Task,
    /// Σ `w_b B(g_i)` over every active row.
    Limit,
    /// Σ contact-complementarity terms.
    Complementarity,
}

/// Which of the solver's figures a part sums into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverFigure {
    /// The problem's cost (`Problem::cost`), the log's `problem_cost`.
    ProblemCost,
    /// The barrier terms, the log's `barrier_cost`.
    BarrierCost,
}

impl CostPart {
    /// Every part, in the order files write them (after `total`).
    pub const ALL: [CostPart; 3] = [CostPart::Task, CostPart::Limit, CostPart::Complementarity];

    /// The names a solution file's `cost` object holds, in order: `total`
    /// and then every part's.
    pub const FILE_FIELDS: [&'static str; 1 + Self::ALL.len()] = {
        let mut fields = ["total"; 1 + Self::ALL.len()];
        let mut i = 0;
        while i < Self::ALL.len() {
            fields[1 + i] = Self::ALL[i].name();
            i += 1;
        }
        fields
    };

    /// The part's name as files, the CLI and Python write it.
    pub const fn name(self) -> &'static str {
        match self {
            CostPart::Task => "task",
            CostPart::Limit => "limit",
            CostPart::Complementarity => "complementarity",
        }
    }

    /// One line on what the part sums.
    pub const fn doc(self) -> &'static str {
        match self {
            CostPart::Task => "Σ task-tracking terms (running and terminal)",
            CostPart::Limit => {
                "Σ barrier terms w_b B(g) over the active rows (in J only in the fixed mode)"
            }
            CostPart::Complementarity => "Σ contact-complementarity terms",
        }
    }

    /// Whether the part sums into `J` in the interior-point mode
    /// (`interior_point`) or the fixed mode: the problem's cost always,
    /// the barrier only where it is part of the objective (fixed).
    pub const fn in_total(self, interior_point: bool) -> bool {
        match self.solver_figure() {
            SolverFigure::ProblemCost => true,
            SolverFigure::BarrierCost => !interior_point,
        }
    }

    /// The solver figure the part sums into.
    pub const fn solver_figure(self) -> SolverFigure {
        match self {
            CostPart::Task | CostPart::Complementarity => SolverFigure::ProblemCost,
            CostPart::Limit => SolverFigure::BarrierCost,
        }
    }

    /// The part named `name` (as files write it), if any.
    pub fn from_name(name: &str) -> Option<CostPart> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Position in [`CostPart::ALL`].
    const fn index(self) -> usize {
        self as usize
    }
}

/// The cost `J` and its parts (indexed by [`CostPart`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CostBreakdown {
    /// `J`: the parts that [`CostPart::in_total`] says, summed.
    pub total: f64,
    parts: [f64; CostPart::ALL.len()],
}

impl CostBreakdown {
    /// The breakdown of `total` and `parts` (in [`CostPart::ALL`] order), as read from a file.
    pub fn new(total: f64, parts: [f64; CostPart::ALL.len()]) -> Self {
        Self { total, parts }
    }

    /// Sets `total` to `J` of the barrier mode (`interior_point` or fixed)
    /// as the solver sums it: the problem's parts, then (fixed mode) the
    /// barrier's, each in [`CostPart::ALL`] order.
    pub fn sum_total(&mut self, interior_point: bool) {
        let sum = |figure| -> f64 {
            self.parts()
                .filter(|(p, _)| p.solver_figure() == figure)
                .map(|(_, v)| v)
                .sum()
        };
        let problem = sum(SolverFigure::ProblemCost);
        self.total = if interior_point {
            problem
        } else {
            problem + sum(SolverFigure::BarrierCost)
        };
    }

    /// Every part with its value, in [`CostPart::ALL`] order.
    pub fn parts(&self) -> impl Iterator<Item = (CostPart, f64)> + '_ {
        CostPart::ALL.into_iter().map(|p| (p, self[p]))
    }
}

impl Index<CostPart> for CostBreakdown {
    type Output = f64;
    fn index(&self, part: CostPart) -> &f64 {
        &self.parts[part.index()]
    }
}

impl IndexMut<CostPart> for CostBreakdown {
    fn index_mut(&mut self, part: CostPart) -> &mut f64 {
        &mut self.parts[part.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table's order is the enum's (so `index` is a position in `ALL`),
    /// its names are distinct and not `total`, and the solution file's
    /// `cost` fields are the format's (a new part changes the format).
    #[test]
    fn table_is_consistent() {
        for (i, p) in CostPart::ALL.into_iter().enumerate() {
            assert_eq!(p.index(), i);
            assert_eq!(CostPart::from_name(p.name()), Some(p));
            assert_ne!(p.name(), "total");
        }
        assert_eq!(
            CostPart::FILE_FIELDS,
            ["total", "task", "limit", "complementarity"]
        );
    }
}
