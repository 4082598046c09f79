//! A solve of the window from a guess far from its optimum (the reference):
//! the cold solve, and the replans' last retry.
//!
//! With the rows at interval starts only it is one solve. With the rows
//! inside the intervals on ([`crate::PlannerSettings::interior_rows`]) one
//! solve from the reference fails on the walk (docs/problem.md, section 5,
//! "The choice today": the rows at `s > 0` see the guess's rollout, metres
//! off), so it runs in two phases, the library's known-good route: the
//! problem without those rows (in a workspace of its own), then with them
//! from that plan, at the threshold the planner's settings give the rows.
//! [`solve_from_guess`] is the one place that decides this, so that a
//! better cold solve with the rows can replace it.

use std::time::Duration;

use nalgebra::DVector;
use sbcd_ocp::SbcdProblem;
use sbcd_solver::{NoObserver, Observer, Settings, SolveReport, Solver, SolverError};

/// The workspaces of a solve from a guess.
pub(crate) struct Solvers<'a> {
    /// The planner's solver, sized for the problem as the planner solves it.
    pub main: &'a mut Solver<SbcdProblem>,
    /// With the rows inside the intervals on, a solver sized for the
    /// problem without them (the first phase); `None` otherwise.
    pub rows_off: Option<&'a mut Solver<SbcdProblem>>,
}

/// What a solve from a guess did: every phase's iterations and time
/// summed, and the last phase's report (its plan is in `main`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct GuessSolve {
    pub iterations: usize,
    pub solve_time_s: f64,
    pub last: SolveReport,
}

impl GuessSolve {
    /// The figures of one solve.
    pub fn one(report: SolveReport) -> Self {
        Self {
            iterations: report.iterations,
            solve_time_s: report.solve_time_s,
            last: report,
        }
    }
}

/// Solves `problem` from `(states, inputs)` into `solvers.main` with
/// `settings` (its barrier the one the planner solves the rows with). With
/// `solvers.rows_off`, first without the rows inside the intervals, at
/// `rows_off_barrier` (the problem's own) and with `settings`' budget, then
/// with them from that plan, within what the first phase left of the
/// deadline; the observer sees the second phase only (the first one's
/// problem has other rows). A first phase that ends without a plan
/// (non-finite) leaves the second to start from the guess.
pub(crate) fn solve_from_guess(
    problem: &mut SbcdProblem,
    solvers: Solvers<'_>,
    (settings, rows_off_barrier): (Settings, sbcd_solver::BarrierSettings),
    (states, inputs): (&[DVector<f64>], &[DVector<f64>]),
    observer: &mut impl Observer,
) -> Result<GuessSolve, SolverError> {
    let Some(first) = solvers.rows_off else {
        let report = solve_with(solvers.main, problem, settings, (states, inputs), observer)?;
        return Ok(GuessSolve::one(report));
    };
    problem.set_interior_rows(false);
    let first_settings = Settings {
        barrier: rows_off_barrier,
        ..settings
    };
    let first_report = solve_with(
        first,
        problem,
        first_settings,
        (states, inputs),
        &mut NoObserver,
    );
    problem.set_interior_rows(true);
    let first_report = first_report?;
    let deadline = settings.deadline.map(|d| {
        d.saturating_sub(Duration::from_secs_f64(first_report.solve_time_s))
            .max(Duration::from_nanos(1))
    });
    let second = Settings {
        deadline,
        ..settings
    };
    let usable = first
        .states()
        .iter()
        .all(|x| x.iter().all(|v| v.is_finite()))
        && first
            .inputs()
            .iter()
            .all(|u| u.iter().all(|v| v.is_finite()));
    let report = if usable {
        let (s, u) = (first.states(), first.inputs());
        solve_with(solvers.main, problem, second, (s, u), observer)?
    } else {
        solve_with(solvers.main, problem, second, (states, inputs), observer)?
    };
    Ok(GuessSolve {
        iterations: first_report.iterations + report.iterations,
        solve_time_s: first_report.solve_time_s + report.solve_time_s,
        last: report,
    })
}

/// One solve with `settings`, the solver's own restored after.
fn solve_with(
    solver: &mut Solver<SbcdProblem>,
    problem: &SbcdProblem,
    settings: Settings,
    (states, inputs): (&[DVector<f64>], &[DVector<f64>]),
    observer: &mut impl Observer,
) -> Result<SolveReport, SolverError> {
    let own = *solver.settings();
    if settings != own {
        solver.set_settings(settings)?;
    }
    let report = solver.solve(problem, states, inputs, observer);
    if settings != own {
        solver.set_settings(own)?;
    }
    report
}
