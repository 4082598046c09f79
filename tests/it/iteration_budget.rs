//! Guards: the seed's tasks reach the constrained optimum from their
//! reference guesses within an iteration budget (every barrier stage
//! counted), with the problem's own settings. The budgets are regression
//! guards with room for rounding; the measured figures are in
//! `docs/benchmarks.md`.

use crate::common;
use sbcd_io::task::Task;

fn iterations(task: &Task) -> usize {
    let (_, solver) = common::solve_seed_task(task);
    solver.last_report().expect("solved").iterations
}

#[test]
fn walk_converges_within_40_iterations() {
    let n = iterations(&Task::seed_walk(12));
    assert!(n <= 40, "walk took {n} iterations");
}

#[test]
fn still_converges_within_8_iterations() {
    let n = iterations(&Task::seed_still());
    assert!(n <= 8, "still took {n} iterations");
}
