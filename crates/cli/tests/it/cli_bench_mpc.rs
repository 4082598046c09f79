//! Guards: `sbcd bench` and `sbcd mpc` print the JSON objects of
//! docs/problem.md, section 9 (bench: one result per problem, horizon and thread count with
//! zero allocations per iteration on one thread; mpc: one entry per replan,
//! the median and the largest latency, the fall flag, the plant's
//! prediction error, and an MCAP animation of the closed loop when asked;
//! with `--rti` one step per replan; `--kernel-path` picks the dense
//! kernels' path), and bad arguments exit with status 2
//! and a message naming the value, never a panic.

use crate::common::{data, sbcd};

#[test]
fn bench_reports_every_configuration() {
    let (code, out, err) = sbcd(&[
        "bench",
        "--problem",
        "lqr",
        "--horizon",
        "4,8",
        "--threads",
        "1,2",
        "--repeats",
        "2",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let results = v["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    // The core's peak, measured in the same run: a positive rate.
    assert!(v["peak"]["avx2_gflops"].as_f64().unwrap() > 0.0, "{v}");
    for r in results {
        for key in [
            "problem",
            "horizon",
            "threads",
            "iterations",
            "cost",
            "time_per_iteration_s",
            "linearize_s",
            "backward_s",
            "forward_s",
            "backward_passes_per_iteration",
            "trials_per_iteration",
            "backward_per_pass_s",
            "forward_per_trial_s",
            "backward_flops_dense",
            "backward_flops_structural",
            "backward_gflops_dense",
            "backward_fraction_of_avx2_peak",
        ] {
            assert!(!r[key].is_null(), "{key} missing in {r}");
        }
        // Counted only by a build with the counting allocator.
        assert!(r.get("allocations_per_iteration").is_some(), "{r}");
        assert_eq!(r["problem"], "lqr");
        assert!(r["time_per_iteration_s"].as_f64().unwrap() > 0.0);
        if !cfg!(feature = "count-allocations") {
            assert!(r["allocations_per_iteration"].is_null(), "{r}");
        } else if r["threads"] == 1 {
            assert_eq!(
                r["allocations_per_iteration"],
                serde_json::json!(0.0),
                "{r}"
            );
        }
    }
    // LQR(25, 27), N = 4: one Newton step and a confirming iteration.
    assert_eq!(results[0]["iterations"], 2);
    assert_eq!(
        results[0]["threads"], 1,
        "one-thread configurations run first"
    );
}

/// `--rotation-scheme` reaches the walk's model: the two schemes solve
/// different problems (different costs), each to convergence.
#[test]
fn bench_solves_the_walk_with_the_rotation_scheme_asked_for() {
    let cost = |scheme: &str| {
        let (code, out, err) = sbcd(&[
            "bench",
            "--problem",
            "walk",
            "--horizon",
            "4",
            "--repeats",
            "1",
            "--rotation-scheme",
            scheme,
            "--json",
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let r = &v["results"][0];
        assert_eq!(r["status"], "converged", "{r}");
        r["cost"].as_f64().unwrap()
    };
    let (first, midpoint) = (cost("first-order"), cost("midpoint"));
    assert!(
        (first - midpoint).abs() > 1e-9 * midpoint.abs(),
        "{first} {midpoint}"
    );
}

#[test]
fn bench_runs_the_kernels_on_the_path_asked_for() {
    // `--kernel-path portable` (which every CPU has) is the path the JSON
    // reports, and the LQR still converges in its two iterations; a path
    // name that does not exist exits with 2 and names the value.
    let (code, out, err) = sbcd(&[
        "bench",
        "--problem",
        "lqr",
        "--horizon",
        "4",
        "--repeats",
        "1",
        "--kernel-path",
        "portable",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["peak"]["kernel_path"], "portable", "{v}");
    assert_eq!(v["results"][0]["iterations"], 2, "{v}");
    let (code, _, err) = sbcd(&["bench", "--kernel-path", "avx3"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("avx3"), "{err}");
}

#[test]
fn bench_builds_walks_of_any_even_horizon() {
    let (code, out, err) = sbcd(&[
        "bench",
        "--problem",
        "walk",
        "--horizon",
        "8",
        "--repeats",
        "1",
        "--max-iter",
        "2",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["results"][0]["horizon"], 8);
    let (code, _, err) = sbcd(&["bench", "--problem", "walk", "--horizon", "7"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("7") && err.contains("even"), "{err}");
}

#[test]
fn mpc_reports_each_replan_and_writes_the_log() {
    let log = crate::common::scratch("mpc-log", "still.mcap");
    let (code, out, err) = sbcd(&[
        "mpc",
        data("tasks/still.json").to_str().unwrap(),
        "--replans",
        "2",
        "--max-iter",
        "3000",
        "--decrease-tolerance",
        "1e-9",
        "--push",
        "1.5,0,0.05",
        "--mcap",
        log.to_str().unwrap(),
        "--force",
        "--json",
    ]);
    assert!(code == 0 || code == 3, "exit {code}: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let replans = v["replans"].as_array().unwrap();
    assert_eq!(replans.len(), 2);
    for r in replans {
        assert!(r["iterations"].as_u64().unwrap() >= 1);
        assert!(r["latency_s"].as_f64().unwrap() > 0.0);
        assert!(r["status"].is_string());
    }
    assert!(v["median_iterations"].as_f64().unwrap() >= 1.0);
    assert!(v["max_latency_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["fell"], false, "{err}");
    assert_eq!(
        replans[1]["pushed"], true,
        "the push at 1.5 s falls in the second interval"
    );
    assert!(std::fs::metadata(&log).unwrap().len() > 0);
    let _ = std::fs::remove_file(&log);
}

#[test]
fn mpc_real_time_iteration_takes_one_step_per_replan() {
    let (code, out, err) = sbcd(&[
        "mpc",
        data("tasks/walk.json").to_str().unwrap(),
        "--replans",
        "3",
        "--rti",
        "--json",
    ]);
    // Not converged by design: step_limit exits with 3.
    assert!(code == 0 || code == 3, "exit {code}: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["fell"], false, "{err}");
    for r in v["replans"].as_array().unwrap() {
        assert!(
            ["step_limit", "converged"].contains(&r["status"].as_str().unwrap()),
            "{r}"
        );
        // The plant ran the full interval: its end state against the model's.
        let base = r["prediction_error"]["base_rad"].as_f64().unwrap();
        assert!(base.is_finite() && base >= 0.0, "{r}");
    }
}

#[test]
fn bad_arguments_exit_with_status_2() {
    let task = data("tasks/still.json");
    let task = task.to_str().unwrap();
    for (args, needle) in [
        (vec!["mpc", task, "--deadline-ms", "0"], "deadline"),
        (vec!["mpc", task, "--deadline-ms", "-3"], "deadline"),
        // Shorter than a nanosecond, a deadline would be zero: the flag is named.
        (vec!["mpc", task, "--deadline-ms", "1e-9"], "--deadline-ms"),
        (
            vec!["mpc", task, "--replans", "3", "--push", "1000,0,0.8"],
            "after the run's end",
        ),
        (vec!["mpc", task, "--push", "1,2"], "AT_S,VX,VY"),
        (vec!["mpc", task, "--push", "1,x,0"], "VX"),
        (vec!["mpc", task, "--replans", "0"], "replans"),
        (
            vec!["mpc", task, "--gap-tolerance", "-1"],
            "--gap-tolerance",
        ),
        (
            vec!["mpc", task, "--decrease-tolerance", "nan"],
            "--decrease-tolerance",
        ),
        (vec!["mpc", task, "--rate", "0"], "--rate = 0"),
        (vec!["mpc", task, "--rate", "nan"], "--rate = NaN"),
        (vec!["mpc", task, "--rate", "20000"], "--rate = 20000"),
        (vec!["mpc", task, "--duration", "1e308"], "--duration"),
        (
            vec!["mpc", task, "--replans", "18446744073709551615"],
            "--replans",
        ),
        (vec!["mpc", task, "--deadline-ms", "1e308"], "--deadline-ms"),
        (vec!["mpc", task, "--push", "3,1e308,0"], "--push VX,VY"),
        (
            vec!["mpc", task, "--cold-terminal-rounds", "1000000"],
            "--cold-terminal-rounds",
        ),
        (
            vec!["mpc", task, "--replans", "3", "--duration", "3"],
            "--replans and --duration",
        ),
        (vec!["mpc", "/nonexistent/task.json"], "nonexistent"),
        (
            vec!["mpc", task, "--barrier", "fixed", "--barrier-weight", "-1"],
            "--barrier-weight",
        ),
        (
            vec!["mpc", task, "--retry-regularization", "-1"],
            "--retry-regularization",
        ),
        (vec!["mpc", task, "--rti", "--barrier", "schedule"], "--rti"),
        (
            vec!["mpc", task, "--disturbance-threshold", "nan"],
            "--disturbance-threshold = NaN",
        ),
        (
            vec!["mpc", task, "--disturbance-threshold", "-1"],
            "--disturbance-threshold = -1",
        ),
        // A fixed barrier's flags with another barrier would be ignored.
        (
            vec![
                "mpc",
                task,
                "--barrier",
                "schedule",
                "--barrier-weight",
                "1e-4",
            ],
            "--barrier-weight = 0.0001",
        ),
        (
            vec!["mpc", task, "--barrier", "warm", "--barrier-threshold", "1"],
            "--barrier-threshold",
        ),
        (
            vec!["mpc", task, "--rti", "--barrier-weight", "nan"],
            "--barrier-weight = NaN",
        ),
        (
            vec!["mpc", task, "--rate", "0.001", "--duration", "5"],
            "--duration = 5",
        ),
        (
            vec!["mpc", task, "--interior-rows", "maybe"],
            "invalid value 'maybe' for '--interior-rows",
        ),
        (vec!["bench", "--repeats", "0"], "repeats"),
        (vec!["bench", "--threads", "0"], "threads"),
        (vec!["bench", "--problem", "hopper"], "hopper"),
        (
            vec!["bench", "--rotation-substeps", "0"],
            "--rotation-substeps 0",
        ),
        (
            vec!["bench", "--rotation-scheme", "rk4"],
            "invalid value 'rk4' for '--rotation-scheme",
        ),
    ] {
        let (code, _, err) = sbcd(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: stderr lacks {needle:?}:\n{err}"
        );
    }
}

/// A fall stops the run: the height range is the one before it (finite,
/// inside the band) and the output says when it fell.
#[test]
fn a_fall_is_reported_up_to_the_fall() {
    let task = data("tasks/walk.json");
    let (code, out, err) = sbcd(&[
        "mpc",
        task.to_str().unwrap(),
        "--replans",
        "12",
        "--push",
        "3,0,3",
        "--json",
    ]);
    assert_eq!(code, 3, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["fell"], true, "{r}");
    assert!(r["fell_at_s"].as_f64().unwrap() >= 3.0, "{r}");
    let range: Vec<f64> = r["com_height_range"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(range[0] >= 0.62 && range[1] <= 0.82, "{r}");
    assert_eq!(r["push_applied"], true, "{r}");
}
