//! Guards: the lifted swing path meets the straight path at lift-off and
//! touchdown, peaks at the swing height at mid-swing, stays above the
//! straight path in between, and is continuous where a swing's intervals
//! meet (its fraction runs over the whole swing, not per interval).

use nalgebra::Vector3;
use sbcd_model::SwingInterval;

#[test]
fn the_lifted_path_spans_the_whole_swing() {
    // A swing of two intervals, lift-off at knot 3, touchdown at knot 5.
    let (first, second) = (
        SwingInterval::of_knots(3, 5, 3),
        SwingInterval::of_knots(3, 5, 4),
    );
    let height = 0.07;
    assert!(first.lift(height, 0.0).abs() < 1e-15);
    assert!(second.lift(height, 1.0).abs() < 1e-15);
    assert!((first.lift(height, 1.0) - height).abs() < 1e-15);
    assert!((second.lift(height, 0.0) - height).abs() < 1e-15);
    // Outside the interval the fraction is clamped: the lift never goes negative.
    assert!(first.lift(height, -0.5).abs() < 1e-15);
    assert!(second.lift(height, 1.5).abs() < 1e-15);
    for j in 1..100 {
        let r = 0.01 * j as f64;
        for interval in [first, second] {
            let h = interval.lift(height, r);
            assert!(h > 0.0 && h <= height, "r = {r}: lift {h}");
        }
    }
    // One interval, the whole swing: the parabola over the interval.
    let alone = SwingInterval::of_knots(2, 3, 2);
    assert!((alone.lift(height, 0.5) - height).abs() < 1e-15);
    assert!((alone.lift(height, 0.25) - 0.75 * height).abs() < 1e-15);
    // The lift is along world z only.
    let straight = Vector3::new(0.3, -0.1, 0.02);
    let p = alone.position(height, &straight, 0.5);
    assert!((p.xy() - straight.xy()).norm() < 1e-15);
    assert!((p.z - straight.z - height).abs() < 1e-15);
}
