//! `sbcd check-derivatives`: every hand-derived derivative against finite
//! differences (transition, manifold, costs, constraints).

use std::process::ExitCode;

use sbcd_model::check::{DerivativeReport, check_all};
use sbcd_ocp::check::check_ocp;

use crate::error::{CliError, check_count};
use crate::{err, out};

/// The largest accepted error, relative to max(1, |entry|).
pub const TOLERANCE: f64 = 1e-6;

/// Most `--samples` (each block costs a few microseconds per sample: a
/// million is minutes of work, not an endless one).
pub const MAX_SAMPLES: usize = 1_000_000;

/// Runs every check and merges the reports.
pub fn report(samples: usize, seed: u64) -> DerivativeReport {
    let mut report = check_all(samples, seed);
    let ocp = check_ocp(samples, seed);
    // Samples count points, not checks: the OCP reuses the same number.
    let samples_before = report.samples;
    report.merge(&ocp);
    report.samples = samples_before.max(ocp.samples);
    report
}

/// Runs `sbcd check-derivatives`.
pub fn run(samples: usize, seed: u64, json: bool) -> Result<ExitCode, CliError> {
    check_count("--samples", samples, MAX_SAMPLES)?;
    let report = report(samples, seed);
    if json {
        let blocks: serde_json::Map<String, serde_json::Value> = report
            .blocks
            .iter()
            .map(|(name, error)| (name.clone(), (*error).into()))
            .collect();
        let out = serde_json::json!({
            "samples": report.samples,
            "max_rel_error": report.max_rel_error,
            "worst_block": report.worst_block,
            "tolerance": TOLERANCE,
            "blocks": blocks,
        });
        out!("{out}");
    } else {
        let mut rows: Vec<&(String, f64)> = report.blocks.iter().collect();
        rows.sort_by(|a, b| b.1.total_cmp(&a.1));
        out!("{:<60} {:>12}", "block (largest error first)", "max error");
        for (name, error) in rows.iter().filter(|(_, e)| *e > 0.0) {
            out!("{name:<60} {error:>12.3e}");
        }
        out!(
            "{} blocks, {} samples: max error {:.3e} in {} (tolerance {TOLERANCE:e})",
            report.blocks.len(),
            report.samples,
            report.max_rel_error,
            report.worst_block
        );
    }
    let pass = report.max_rel_error.is_finite() && report.max_rel_error <= TOLERANCE;
    if !pass {
        err!(
            "error: derivative check failed: {} has error {:e}",
            report.worst_block,
            report.max_rel_error
        );
    }
    Ok(if pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
