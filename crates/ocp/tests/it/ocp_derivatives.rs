//! Guards: every hand-derived derivative of the OCP (cost gradients,
//! Gauss-Newton Hessians, constraint Jacobians) matches finite differences
//! at random points, in flight and in stance, on tilted surfaces.

use sbcd_ocp::check::check_ocp;

/// Samples per run: each draws a flight, a nearly unloaded or a loaded
/// stance and `τ` down to 1e-4 s, so 300 visit every hard point many times
/// (`sbcd check-derivatives` runs 1000 by default). With the rows inside
/// the intervals, a sample differences about 40 row blocks.
const SAMPLES: usize = 300;

#[test]
fn ocp_derivatives_match_finite_differences() {
    let report = check_ocp(SAMPLES, 7);
    for (name, error) in &report.blocks {
        assert!(*error <= 1e-6, "{name}: error {error:e}");
    }
    // The compact Jacobians the solver takes are the full rows, bit for bit.
    for name in [
        "constraint_compact[box samples, columns]",
        "constraint_compact[rest]",
    ] {
        assert_eq!(report.block(name), Some(0.0), "{name}");
    }
    assert_eq!(report.samples, SAMPLES);
}
