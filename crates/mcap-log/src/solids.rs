//! The contact surfaces drawn as what they are, once per file: the ground
//! as a slab under the contacts, a step or platform as a block down to the
//! lowest floor (so stairs have risers and a drop shows its height), a wall
//! as a see-through panel behind its plane, a rail as a bar behind its
//! plane.

use nalgebra::{Rotation3, UnitQuaternion, Vector2, Vector3};
use sbcd_ocp::{Extent, Surface};

use crate::scene::{SceneConfig, SurfacePatch};

/// Thickness of the ground, a wall and the lowest block (m).
pub(crate) const SLAB_THICKNESS: f64 = 0.05;
/// A bounded surface at most this wide (m) is a rail (or a beam), drawn as a bar.
const RAIL_WIDTH: f64 = 0.1;
/// A surface whose normal has at least this upward component is a floor
/// (the ground, a step, a platform); less, a wall (or a rail).
const FLOOR_NORMAL_Z: f64 = 0.7;

/// What a surface is drawn as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SolidKind {
    /// An unbounded surface: a slab under the contacts.
    Ground,
    /// A bounded floor; the parity alternates the shade of neighbours.
    Block(bool),
    /// A bounded steep surface.
    Wall,
}

/// One surface's solid.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Solid {
    /// A box: centre, orientation (the surface frame), size.
    Box {
        centre: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        size: Vector3<f64>,
        kind: SolidKind,
    },
    /// A cylinder along its orientation's z: centre, orientation, diameter, length.
    Bar {
        centre: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        diameter: f64,
        length: f64,
    },
    /// A prism over a convex polygon that is not a rectangle: the top
    /// face's corners (world) and the vector from the top to the bottom face.
    Prism {
        top: Vec<Vector3<f64>>,
        depth: Vector3<f64>,
    },
}

/// The solids of every surface, `patches` giving the drawn part of the
/// unbounded ones ([`crate::scene::surface_patches`]).
pub(crate) fn surface_solids(config: &SceneConfig, patches: &[SurfacePatch]) -> Vec<Solid> {
    let floor = lowest_floor(&config.surfaces);
    let mut blocks = 0;
    config
        .surfaces
        .iter()
        .zip(patches)
        .map(|(s, patch)| {
            let frame = Rotation3::from_matrix_unchecked(s.frame());
            let orientation = UnitQuaternion::from_rotation_matrix(&frame);
            let Some(extent) = &s.extent else {
                let (lo, hi) = (patch.min, patch.max);
                return slab(s, orientation, [lo, hi], SLAB_THICKNESS, SolidKind::Ground);
            };
            let is_floor = s.normal.z >= FLOOR_NORMAL_Z;
            let depth = if is_floor {
                (top_height(s, extent) - floor).max(SLAB_THICKNESS)
            } else {
                SLAB_THICKNESS
            };
            let Some([lo, hi]) = rectangle(extent) else {
                let top = extent.vertices.iter().map(|v| world(s, v)).collect();
                return Solid::Prism {
                    top,
                    depth: -s.normal * depth,
                };
            };
            let (width, length) = (hi[0] - lo[0], hi[1] - lo[1]);
            if width.min(length) <= RAIL_WIDTH {
                let diameter = width.min(length);
                let along = if width >= length {
                    frame * Vector3::x()
                } else {
                    frame * Vector3::y()
                };
                let centre = world(
                    s,
                    &Vector2::new(0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])),
                ) - s.normal * (0.5 * diameter);
                let axis = UnitQuaternion::rotation_between(&Vector3::z(), &along)
                    .unwrap_or_else(UnitQuaternion::identity);
                return Solid::Bar {
                    centre,
                    orientation: axis,
                    diameter,
                    length: width.max(length),
                };
            }
            let kind = if is_floor {
                blocks += 1;
                SolidKind::Block(blocks % 2 == 0)
            } else {
                SolidKind::Wall
            };
            slab(s, orientation, [lo, hi], depth, kind)
        })
        .collect()
}

/// A box whose top face is the rectangle `[lo, hi]` of the surface's plane.
fn slab(
    s: &Surface,
    orientation: UnitQuaternion<f64>,
    [lo, hi]: [[f64; 2]; 2],
    depth: f64,
    kind: SolidKind,
) -> Solid {
    let centre = world(
        s,
        &Vector2::new(0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])),
    ) - s.normal * (0.5 * depth);
    Solid::Box {
        centre,
        orientation,
        size: Vector3::new(hi[0] - lo[0], hi[1] - lo[1], depth),
        kind,
    }
}

/// A point of the surface's plane, from its frame's `(x, y)` to the world.
fn world(s: &Surface, v: &Vector2<f64>) -> Vector3<f64> {
    s.origin + s.frame() * Vector3::new(v.x, v.y, 0.0)
}

/// Height of the centre of a bounded surface's polygon.
fn top_height(s: &Surface, extent: &Extent) -> f64 {
    let v = &extent.vertices;
    let mean = v.iter().fold(Vector2::zeros(), |a, p| a + p) / v.len().max(1) as f64;
    world(s, &mean).z
}

/// The lowest floor under everything: the height of the lowest floor-like
/// surface (an unbounded one at its origin).
fn lowest_floor(surfaces: &[Surface]) -> f64 {
    surfaces
        .iter()
        .filter(|s| s.normal.z >= FLOOR_NORMAL_Z)
        .map(|s| match &s.extent {
            Some(extent) => top_height(s, extent),
            None => s.origin.z,
        })
        .fold(f64::INFINITY, f64::min)
}

/// The polygon's corners `[min, max]` if it is an axis-aligned rectangle of
/// the surface frame.
fn rectangle(extent: &Extent) -> Option<[[f64; 2]; 2]> {
    let v = &extent.vertices;
    if v.len() != 4 {
        return None;
    }
    let lo = [0, 1].map(|a| v.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1].map(|a| v.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max));
    let scale = 1e-9 * (1.0 + (hi[0] - lo[0]).abs() + (hi[1] - lo[1]).abs());
    let at_corner = |p: &Vector2<f64>| {
        [0, 1]
            .iter()
            .all(|&a| (p[a] - lo[a]).abs() <= scale || (p[a] - hi[a]).abs() <= scale)
    };
    v.iter().all(at_corner).then_some([lo, hi])
}

#[cfg(test)]
mod tests {
    //! Each kind of surface becomes the solid it is.
    use super::*;
    use sbcd_model::{ModelParams, Robot, Sbcd};
    use sbcd_ocp::ContactSequence;

    fn bounded(origin: [f64; 3], normal: [f64; 3], lo: [f64; 2], hi: [f64; 2]) -> Surface {
        Surface {
            origin: Vector3::from(origin),
            normal: Vector3::from(normal).normalize(),
            extent: Some(Extent {
                vertices: vec![
                    Vector2::new(lo[0], lo[1]),
                    Vector2::new(hi[0], lo[1]),
                    Vector2::new(hi[0], hi[1]),
                    Vector2::new(lo[0], hi[1]),
                ],
                margin: 0.0,
            }),
        }
    }

    #[test]
    fn steps_reach_the_floor_walls_are_panels_and_rails_are_bars() {
        let surfaces = vec![
            bounded([0.0; 3], [0.0, 0.0, 1.0], [-0.5, -0.5], [0.2, 0.5]),
            bounded([0.2, 0.0, 0.3], [0.0, 0.0, 1.0], [0.0, -0.5], [0.3, 0.5]),
            bounded([0.0, 0.4, 0.0], [0.0, -1.0, 0.0], [-0.5, 0.2], [1.5, 1.2]),
            bounded(
                [0.0, -0.3, 0.5],
                [0.0, 0.866, 0.5],
                [-0.5, -0.03],
                [1.5, 0.03],
            ),
        ];
        let model = Sbcd::new(Robot::default(), ModelParams::default(), 1).unwrap();
        let scene = SceneConfig::new(
            model,
            vec!["foot".into()],
            ContactSequence { rows: vec![] },
            surfaces,
        );
        let patches = vec![
            SurfacePatch {
                min: [0.0; 2],
                max: [1.0; 2]
            };
            4
        ];
        let solids = surface_solids(&scene, &patches);
        let Solid::Box { size, kind, .. } = &solids[0] else {
            panic!("{:?}", solids[0])
        };
        assert_eq!((size.z, *kind), (SLAB_THICKNESS, SolidKind::Block(false)));
        let Solid::Box { centre, size, .. } = &solids[1] else {
            panic!("{:?}", solids[1])
        };
        assert!((size.z - 0.3).abs() < 1e-12 && (centre.z - 0.15).abs() < 1e-12);
        let Solid::Box { kind, centre, .. } = &solids[2] else {
            panic!("{:?}", solids[2])
        };
        assert_eq!(*kind, SolidKind::Wall);
        assert!(centre.y > 0.4, "behind the wall's plane: {centre}");
        let Solid::Bar {
            diameter, length, ..
        } = &solids[3]
        else {
            panic!("{:?}", solids[3])
        };
        assert!((diameter - 0.06).abs() < 1e-12 && (length - 2.0).abs() < 1e-12);
    }
}
