//! Guards: the seed's tasks converge within an iteration budget from their
//! reference guesses with the problem's own settings. When this was written
//! the walk took 218 iterations (1436 before the solver's second-order
//! corrections) and the still task 50 (86); with fused multiply-adds and the
//! ratio test that raises the regularisation, 247 and 42. The budgets leave
//! room for the path changes that a different rounding brings, not for
//! losing the corrections.

mod common;

use sbcd_model::task::Task;

fn iterations(task: &Task) -> usize {
    let (_, solver) = common::solve_seed_task(task);
    solver.last_report().expect("solved").iterations
}

#[test]
fn walk_converges_within_450_iterations() {
    let n = iterations(&Task::seed_walk(12));
    assert!(n <= 450, "walk took {n} iterations");
}

#[test]
fn still_converges_within_80_iterations() {
    let n = iterations(&Task::seed_still());
    assert!(n <= 80, "still took {n} iterations");
}
