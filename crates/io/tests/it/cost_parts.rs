//! Guards the table of cost parts (`sbcd_ocp::CostPart`): in either barrier
//! mode, the solution file writes `total` and then every part by the
//! table's name, in its order, and reads back what it wrote; its parts sum
//! to `J` as the table says; and the solver's own split (the iteration
//! log's `problem_cost`, `barrier_cost`, `cost`) is those parts grouped by
//! the table's `solver_figure`.

use std::path::{Path, PathBuf};

use sbcd_io::files::{SolutionFile, parse_json};
use sbcd_io::task::Task;
use sbcd_ocp::{CostPart, SbcdProblem, SolverFigure};
use sbcd_solver::{BarrierMode, NoObserver, Solver, Status};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

/// The solution file of the still task solved in `mode`.
fn solved_still(mode: BarrierMode) -> (SolutionFile, sbcd_solver::SolveReport) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/tasks/still.json");
    let (task, robot) = Task::load(&path).unwrap();
    let mut definition = task.instantiate(&robot).unwrap();
    definition.barrier.mode = mode;
    let problem = SbcdProblem::new(definition).unwrap();
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(&problem, problem.solver_settings()).unwrap();
    let report = solver
        .solve(&problem, &states, &inputs, &mut NoObserver)
        .unwrap();
    assert_eq!(report.status, Status::Converged, "{mode:?}");
    let figures = problem.evaluate(solver.states(), solver.inputs());
    let file = SolutionFile::of_solve(
        problem.layout(),
        &report,
        solver.states(),
        solver.inputs(),
        &figures,
    );
    (file, report)
}

#[test]
fn the_cost_parts_follow_the_table_in_either_barrier_mode() {
    for (mode, interior_point) in [
        (BarrierMode::InteriorPoint, true),
        (BarrierMode::Fixed, false),
    ] {
        let (file, report) = solved_still(mode);
        let cost = file.cost;
        let sum = |keep: &dyn Fn(CostPart) -> bool| -> f64 {
            cost.parts().filter(|(p, _)| keep(*p)).map(|(_, v)| v).sum()
        };
        let total = sum(&|p| p.in_total(interior_point));
        assert!(
            close(cost.total, total),
            "{mode:?}: {} vs {total}",
            cost.total
        );
        let problem_cost = sum(&|p| p.solver_figure() == SolverFigure::ProblemCost);
        let barrier_cost = sum(&|p| p.solver_figure() == SolverFigure::BarrierCost);
        assert!(close(report.problem_cost, problem_cost), "{mode:?}");
        assert!(close(report.barrier_cost, barrier_cost), "{mode:?}");
        assert!(close(report.cost, cost.total), "{mode:?}");

        // Written: `total`, then the table's names in order, before `states`.
        let text = serde_json::to_string(&file).unwrap();
        let at = |name: &str| text.find(&format!("\"{name}\":")).unwrap();
        let positions: Vec<usize> = CostPart::FILE_FIELDS.iter().map(|f| at(f)).collect();
        assert!(positions.is_sorted(), "{mode:?}: {positions:?}");
        assert!(positions[positions.len() - 1] < at("states"));
        // Read back bit for bit.
        let read: SolutionFile = parse_json(Path::new("memory.json"), &text).unwrap();
        assert_eq!(read, file);
    }
}

#[test]
fn a_cost_object_off_the_table_is_refused_by_field() {
    let (file, _) = solved_still(BarrierMode::InteriorPoint);
    let good = serde_json::to_value(&file).unwrap();
    let refused = |edit: &dyn Fn(&mut serde_json::Value)| -> String {
        let mut v = good.clone();
        edit(&mut v["cost"]);
        parse_json::<SolutionFile>(Path::new("memory.json"), &v.to_string())
            .unwrap_err()
            .to_string()
    };
    let unknown = refused(&|c| c["barrier"] = 1.0.into());
    assert!(unknown.contains("unknown field `barrier`"), "{unknown}");
    let missing = refused(&|c| {
        c.as_object_mut().unwrap().remove("limit");
    });
    assert!(missing.contains("missing field `limit`"), "{missing}");
}
