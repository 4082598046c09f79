//! Guards: the lifted swing path meets the straight path at lift-off and
//! touchdown, peaks at the swing height at mid-swing, stays above the
//! straight path in between, and runs over the whole swing (not per
//! interval), so it has no kink where a swing's intervals meet.

use nalgebra::Vector3;
use sbcd_model::Swing;

#[test]
fn the_lifted_path_spans_the_whole_swing() {
    let swing = Swing {
        lift_off: 1.0,
        touchdown: 1.8,
    };
    let height = 0.07;
    assert!(swing.lift(height, 1.0).abs() < 1e-15);
    assert!(swing.lift(height, 1.8).abs() < 1e-15);
    assert!((swing.lift(height, 1.4) - height).abs() < 1e-15);
    // Outside the swing the lift is zero (σ is clamped), never negative.
    assert!(swing.lift(height, 0.5).abs() < 1e-15);
    assert!(swing.lift(height, 2.5).abs() < 1e-15);
    for j in 1..80 {
        let t = 1.0 + 0.01 * j as f64;
        let h = swing.lift(height, t);
        assert!(h > 0.0 && h <= height, "t = {t}: lift {h}");
    }
    // Two intervals of the swing meet at 1.3 s: the lift's slope is the
    // same on both sides (one parabola over the whole swing).
    let e = 1e-6;
    let slope = |a: f64, b: f64| (swing.lift(height, b) - swing.lift(height, a)) / (b - a);
    let (left, right) = (slope(1.3 - e, 1.3), slope(1.3, 1.3 + e));
    assert!((left - right).abs() < 1e-4, "{left} vs {right}");
    // The lift is along world z only.
    let straight = Vector3::new(0.3, -0.1, 0.02);
    let p = swing.position(height, &straight, 1.4);
    assert!((p.xy() - straight.xy()).norm() < 1e-15);
    assert!((p.z - straight.z - height).abs() < 1e-15);
    // A swing without duration does not lift.
    let instant = Swing {
        lift_off: 1.0,
        touchdown: 1.0,
    };
    assert!(instant.lift(height, 1.0).abs() < 1e-15);
}
