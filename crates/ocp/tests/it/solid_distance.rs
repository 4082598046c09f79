//! Guards: a surface's solid distance (the clearance rows' geometry) is the
//! height above the plane over the polygon, the distance from the edge
//! beyond it (a step's edge), the distance from the side beside the solid
//! and negative inside; it is continuous where a point passes the
//! polygon's edge (where "the surface beneath" would switch), and its
//! gradient too, outside the solid. A wall's solid lies behind its face.

use nalgebra::{Vector2, Vector3};
use sbcd_ocp::{Extent, Surface};

/// A tread at height 0.1, x in [0, 0.3], y in [−0.5, 0.5].
fn tread() -> Surface {
    Surface {
        origin: Vector3::new(0.0, 0.0, 0.1),
        normal: Vector3::z(),
        extent: Some(Extent {
            vertices: vec![
                Vector2::new(0.0, -0.5),
                Vector2::new(0.3, -0.5),
                Vector2::new(0.3, 0.5),
                Vector2::new(0.0, 0.5),
            ],
            margin: 0.02,
        }),
    }
}

#[test]
fn the_solid_distance_wraps_a_step_edge() {
    let step = tread();
    let frame = step.frame();
    let at = |x: f64, z: f64| step.solid_distance(&frame, &Vector3::new(x, 0.0, z));
    // Over the face: the height; beyond the edge, above: from the edge.
    assert!((at(0.15, 0.13).0 - 0.03).abs() < 1e-15);
    assert!((at(0.34, 0.13).0 - 0.05).abs() < 1e-15);
    // Beside the riser, below the tread: from the riser (the margin is the
    // contact's, not the solid's).
    assert!((at(0.32, 0.0).0 - 0.02).abs() < 1e-15);
    // Inside: the nearer face, negative.
    assert!((at(0.29, 0.05).0 + 0.01).abs() < 1e-15);
    assert!((at(0.15, 0.09).0 + 0.01).abs() < 1e-15);
    // Continuous, with a continuous gradient, across the edge's vertical
    // plane above the tread.
    let e = 1e-9;
    let (inner, outer) = (at(0.3 - e, 0.12), at(0.3 + e, 0.12));
    assert!((inner.0 - outer.0).abs() < 1e-8);
    assert!(
        (inner.1 - outer.1).norm() < 1e-6,
        "{} vs {}",
        inner.1,
        outer.1
    );
    // … and across the tread's plane beside it.
    let (above, below) = (at(0.33, 0.1 + e), at(0.33, 0.1 - e));
    assert!((above.0 - below.0).abs() < 1e-8);
    assert!((above.1 - below.1).norm() < 1e-6);
}

#[test]
fn a_walls_solid_lies_behind_its_face() {
    // The gap-with-wall's right wall: the plane y = −0.4 facing +y, its
    // panel 0.2 … 1.2 m up.
    let wall = Surface {
        origin: Vector3::new(0.0, -0.4, 0.0),
        normal: Vector3::y(),
        extent: Some(Extent {
            vertices: vec![
                Vector2::new(-0.5, -1.2),
                Vector2::new(1.5, -1.2),
                Vector2::new(1.5, -0.2),
                Vector2::new(-0.5, -0.2),
            ],
            margin: 0.02,
        }),
    };
    let frame = wall.frame();
    let at = |y: f64, z: f64| wall.solid_distance(&frame, &Vector3::new(0.5, y, z)).0;
    assert!((at(-0.3, 0.7) - 0.1).abs() < 1e-12, "in front of the panel");
    assert!((at(-0.45, 0.7) + 0.05).abs() < 1e-12, "behind it");
    assert!((at(-0.45, 0.1) - 0.1).abs() < 1e-12, "below the panel");
}
