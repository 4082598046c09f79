//! F_x and F_u of the closed-form transition match central finite
//! differences on the manifold to 1e-6 relative to max(1, |entry|), at
//! 1000+ physically meaningful random points (flight, one and two ends in
//! contact, τ ∈ [1e-4, 3] s, λ from 1e-6 (an end unloading) up to 50 s⁻¹,
//! any orientations, n_div 1 and 10 with both rotation schemes); so do the
//! CoM and base orientation's Jacobians at the sub-step boundaries (the
//! box samples' rows: the first inside the interval, the middle, the end).

use sbcd_model::check::check_transition;

#[test]
fn transition_jacobians_match_finite_differences() {
    let report = check_transition(1200, 20240601);
    let mut worst: Vec<_> = report.blocks.iter().collect();
    worst.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (name, err) in worst.iter().take(12) {
        eprintln!("{name:50} {err:.3e}");
    }
    eprintln!("{:?}", report.coverage);
    assert_eq!(report.samples, 1200);
    let c = report.coverage;
    assert!(
        c.flight > 100 && c.single_contact > 100 && c.multi_contact > 100,
        "{c:?}"
    );
    assert!(c.one_substep >= 600 && c.many_substeps >= 600, "{c:?}");
    assert!(c.midpoint >= 600 && c.first_order >= 600, "{c:?}");
    assert!(c.min_stiffness < 1e-4, "{c:?}");
    assert!(c.min_duration < 2e-4 && c.max_duration > 2.5, "{c:?}");
    assert!(c.max_stiffness > 45.0, "{c:?}");
    // Every block of F_x (9 × 9 fields) and F_u (9 × 11) was compared, and
    // at three boundaries those of the CoM and the base (2 × 9 and 2 × 11).
    assert_eq!(report.blocks.len(), 81 + 99 + 3 * (18 + 22));
    assert!(
        report.max_rel_error <= 1e-6,
        "worst block {} error {:.3e}",
        report.worst_block,
        report.max_rel_error
    );
}
