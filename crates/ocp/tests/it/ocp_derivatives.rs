//! Guards: every hand-derived derivative of the OCP (cost gradients,
//! Gauss-Newton Hessians, constraint Jacobians) matches finite differences
//! at random points, in flight and in stance, on tilted surfaces.

use sbcd_ocp::check::check_ocp;

#[test]
fn ocp_derivatives_match_finite_differences() {
    let report = check_ocp(1000, 7);
    for (name, error) in &report.blocks {
        assert!(*error <= 1e-6, "{name}: error {error:e}");
    }
    assert_eq!(report.samples, 1000);
}
