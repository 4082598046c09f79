//! `sbcd linearize`: F_x and F_u at one knot.

use std::path::Path;
use std::process::ExitCode;

use nalgebra::DMatrix;
use sbcd_solver::Problem;

use crate::error::CliError;
use crate::out;
use sbcd_io::load::{load_problem, load_solution};

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// The entry of largest magnitude of a state and an input, named as files name it.
fn largest_entry(x: &[f64], u: &[f64]) -> (String, f64) {
    use sbcd_model::layout::{input_field, point_field};
    let largest = |v: &[f64]| {
        v.iter()
            .copied()
            .enumerate()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .unwrap_or((0, 0.0))
    };
    let ((i, a), (j, b)) = (largest(x), largest(u));
    if a.abs() >= b.abs() {
        (format!("state.{}", point_field(i)), a)
    } else {
        (format!("input.{}", input_field(j)), b)
    }
}

/// Runs `sbcd linearize`.
pub fn run(
    file: &Path,
    knot: usize,
    solution: Option<&Path>,
    json: bool,
) -> Result<ExitCode, CliError> {
    let problem = load_problem(file)?.problem;
    let horizon = problem.horizon();
    if knot >= horizon {
        return Err(CliError::Input(format!(
            "--knot {knot}: must be below the horizon N = {horizon}"
        )));
    }
    let (states, inputs) = match solution {
        Some(path) => load_solution(path, &problem)?,
        None => problem.reference_guess(),
    };
    let (x, u) = (states[knot].as_slice(), inputs[knot].as_slice());
    let (fx, fu) = problem.transition_jacobians(x, u).ok_or_else(|| {
        let (field, value) = largest_entry(x, u);
        CliError::Input(format!(
            "{}: states[{knot}] and inputs[{knot}]: the transition's derivatives are not \
             finite there (largest entry {field} = {value:?}, duration inputs[{knot}].duration \
             = {:?}): outside the model's range",
            solution.unwrap_or(file).display(),
            u[sbcd_model::layout::input::DURATION],
        ))
    })?;
    if json {
        let out = serde_json::json!({ "knot": knot, "F_x": rows(&fx), "F_u": rows(&fu) });
        out!("{out}");
    } else {
        out!(
            "F_x at knot {knot} ({} × {}, tangent order [p, θ, v, L, t, per end (p_l, θ_l)]):",
            fx.nrows(),
            fx.ncols()
        );
        out!("{fx:.6}");
        out!(
            "F_u at knot {knot} ({} × {}, input order [τ, per end (v_l, ω_l, λ_l, r_l, η̂_l)]):",
            fu.nrows(),
            fu.ncols()
        );
        out!("{fu:.6}");
    }
    Ok(ExitCode::SUCCESS)
}
