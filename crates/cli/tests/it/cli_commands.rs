//! Guards: `sbcd linearize`, `sbcd check-derivatives` and `sbcd solve --json`
//! (with `--second-order`) print the JSON objects docs/problem.md, section 9 defines (and
//! the check's), with the documented shapes and exit codes; and the plain
//! `sbcd solve`'s cost line names the solution file's cost parts.

use crate::common::{data, sbcd, sbcd_json};
use sbcd_ocp::CostPart;

#[test]
fn linearize_prints_tangent_jacobians() {
    let (code, v) = sbcd_json(&[
        "linearize",
        data("tasks/walk.json").to_str().unwrap(),
        "--knot",
        "3",
        "--json",
    ]);
    assert_eq!(code, 0);
    assert_eq!(v["knot"], 3);
    let fx = v["F_x"].as_array().unwrap();
    let fu = v["F_u"].as_array().unwrap();
    assert_eq!(fx.len(), 25);
    assert_eq!(fu.len(), 25);
    assert!(fx.iter().all(|r| r.as_array().unwrap().len() == 25));
    assert!(fu.iter().all(|r| r.as_array().unwrap().len() == 27));
    // The time row: t_{k+1} = t_k + τ.
    assert_eq!(fx[12][12], 1.0);
    assert_eq!(fu[12][0], 1.0);
}

#[test]
fn check_derivatives_reports_every_block() {
    let (code, v) = sbcd_json(&[
        "check-derivatives",
        "--samples",
        "40",
        "--seed",
        "3",
        "--json",
    ]);
    assert_eq!(code, 0, "{v}");
    assert!(v["samples"].as_u64().unwrap() >= 40);
    let max = v["max_rel_error"].as_f64().unwrap();
    assert!(max <= 1e-6, "max error {max:e}");
    let blocks = v["blocks"].as_object().unwrap();
    for prefix in [
        "F_x[",
        "F_u[",
        "cost_x[",
        "cost_uu[",
        "constraint_x[",
        "constraint_u[",
    ] {
        assert!(
            blocks.keys().any(|k| k.starts_with(prefix)),
            "no {prefix} block"
        );
    }
}

#[test]
fn solve_json_summary_and_solution_file() {
    let out = crate::common::scratch("solve", "still-solution.json");
    let (code, v) = sbcd_json(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["status"], "converged");
    for key in [
        "iterations",
        "cost",
        "solve_time_s",
        "time_per_iteration_s",
        "max_gap",
        "min_constraint",
    ] {
        assert!(v[key].is_number(), "{key} missing in {v}");
    }
    assert!(v["max_gap"].as_f64().unwrap() <= 1e-9);
    let solution: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(solution["format"], "sbcd-solution/2");
    assert_eq!(solution["states"].as_array().unwrap().len(), 5);
    assert_eq!(solution["wrenches"].as_array().unwrap().len(), 4);
    let total = solution["cost"]["total"].as_f64().unwrap();
    assert!((total - v["cost"].as_f64().unwrap()).abs() < 1e-9);
}

/// `--interior-rows on` solves the task with the rows inside the intervals
/// (the exported problem says so) to convergence; `off` of a problem file
/// that has them solves it without.
#[test]
fn solve_turns_the_rows_inside_the_intervals_on_and_off() {
    let problem = crate::common::scratch("solve-interior-rows", "still-problem.json");
    let (code, on) = sbcd_json(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--interior-rows",
        "on",
        "--export-problem",
        problem.to_str().unwrap(),
        "--force",
        "--json",
    ]);
    assert_eq!(code, 0, "{on}");
    assert_eq!(on["status"], "converged", "{on}");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&problem).unwrap()).unwrap();
    assert_eq!(file["interior_rows"], true);
    let (code, off) = sbcd_json(&[
        "solve",
        problem.to_str().unwrap(),
        "--interior-rows",
        "off",
        "--json",
    ]);
    assert_eq!(code, 0, "{off}");
    assert_eq!(off["status"], "converged", "{off}");
    let (_, plain) = sbcd_json(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(
        off["cost"], plain["cost"],
        "off is the task without the rows"
    );
}

/// The cost line `cost J = … (task …, limit …, complementarity …)` prints
/// the table's parts in its order, with the solution file's values.
#[test]
fn solve_prints_the_cost_parts_of_its_solution_file() {
    let out = crate::common::scratch("cost", "walk-solution.json");
    let walk = data("tasks/walk.json");
    let (code, _, err) = sbcd(&[
        "solve",
        walk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let solution: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let line = err.lines().find(|l| l.starts_with("cost J = ")).unwrap();
    let inside = &line[line.find('(').unwrap() + 1..line.find(')').unwrap()];
    let printed: Vec<(&str, f64)> = inside
        .split(", ")
        .map(|pair| {
            let (name, value) = pair.split_once(' ').unwrap();
            (name, value.parse().unwrap())
        })
        .collect();
    let names: Vec<&str> = printed.iter().map(|(n, _)| *n).collect();
    let table: Vec<&str> = CostPart::ALL.into_iter().map(CostPart::name).collect();
    assert_eq!(names, table, "{line}");
    for (name, value) in printed {
        let written = solution["cost"][name].as_f64().unwrap();
        assert!(
            (value - written).abs() <= 1e-6,
            "{name}: {value} vs {written}"
        );
    }
    std::fs::remove_file(&out).ok();
}

#[test]
fn solve_second_order_reports_a_strict_minimum() {
    let (code, v) = sbcd_json(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--second-order",
        "--json",
    ]);
    assert_eq!(code, 0, "{v}");
    let check = &v["second_order"];
    assert_eq!(check["positive_definite"], true, "{check}");
    assert!(check["min_eigenvalue"].as_f64().unwrap() > 0.0);
    assert!(check["stationarity"].as_f64().unwrap() < 1e-9);
    let knots = check["knots"].as_array().unwrap();
    assert_eq!(knots.len(), 4);
    for k in knots {
        assert!(k["min_eigenvalue"].as_f64().unwrap() > 0.0, "{k}");
        assert!(k["curvature_left_out"].as_f64().unwrap() > 0.0, "{k}");
    }
    // Without the flag there is no check.
    let (_, plain) = sbcd_json(&[
        "solve",
        data("tasks/still.json").to_str().unwrap(),
        "--json",
    ]);
    assert!(plain.get("second_order").is_none());
}
