//! Contact surfaces and contact sequences.

use nalgebra::{Matrix3, Vector2, Vector3};

/// A contact surface: the plane through `origin` with unit normal `normal`,
/// unbounded or limited to a convex polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// A point of the plane (world frame, m).
    pub origin: Vector3<f64>,
    /// Unit normal, pointing out of the ground.
    pub normal: Vector3<f64>,
    /// Where on the plane an end may stand (`None`: anywhere).
    pub extent: Option<Extent>,
}

/// A convex polygon in a surface's plane: vertices counter-clockwise in the
/// surface frame's `(x, y)` (see [`Surface::frame`]), relative to the
/// origin, and the margin an end in contact keeps from every edge.
#[derive(Debug, Clone, PartialEq)]
pub struct Extent {
    /// Vertices, counter-clockwise seen from the normal's side (m).
    pub vertices: Vec<Vector2<f64>>,
    /// Distance an end keeps inside every edge (m, ≥ 0).
    pub margin: f64,
}

impl Extent {
    /// Whether the vertices form a convex polygon, counter-clockwise, with
    /// at least three vertices and no repeated or collinear corners.
    pub fn is_convex_counter_clockwise(&self) -> bool {
        let v = &self.vertices;
        let n = v.len();
        n >= 3
            && (0..n).all(|i| {
                let (a, b, c) = (v[i], v[(i + 1) % n], v[(i + 2) % n]);
                let (e, f) = (b - a, c - b);
                e.x * f.y - e.y * f.x > 1e-12
            })
    }

    /// Inward unit normal and a point of edge `i` (from vertex `i` to `i + 1`).
    pub fn edge(&self, i: usize) -> (Vector2<f64>, Vector2<f64>) {
        let (a, b) = (
            self.vertices[i],
            self.vertices[(i + 1) % self.vertices.len()],
        );
        let e = b - a;
        (Vector2::new(-e.y, e.x) / e.norm(), a)
    }
}

impl Surface {
    /// The horizontal ground `z = 0`, unbounded.
    pub fn ground() -> Self {
        Self {
            origin: Vector3::zeros(),
            normal: Vector3::z(),
            extent: None,
        }
    }

    /// Number of edges of its extent (0 when unbounded).
    pub fn edges(&self) -> usize {
        self.extent.as_ref().map_or(0, |e| e.vertices.len())
    }

    /// Signed distance of `point` above the plane.
    pub fn distance(&self, point: &Vector3<f64>) -> f64 {
        self.normal.dot(&(point - self.origin))
    }

    /// The contact frame as a rotation whose columns are its axes in world
    /// coordinates: z along the normal, x along world x projected on the
    /// plane (world y when the normal is along world x), y = z × x.
    ///
    /// Friction and moment rows are measured in this frame rather than in
    /// the foot's: the feet's orientation has almost no weight, and a frame
    /// that tilts with the foot would let the optimiser tilt the feet to
    /// loosen the rows (docs/problem.md, section 5).
    pub fn frame(&self) -> Matrix3<f64> {
        let z = self.normal;
        let reference = if (Vector3::x() - z * z.x).norm() > 1e-6 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let x = (reference - z * z.dot(&reference)).normalize();
        let y = z.cross(&x);
        Matrix3::from_columns(&[x, y, z])
    }
}

/// Which surface each end touches during each interval (`None`: in the air).
///
/// Row `k` holds interval `k`'s contact state of every end; the sequence is
/// fixed per problem (the solver optimises timing and forces, not the order
/// of contacts).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ContactSequence {
    /// `rows[k][l]`: surface of end `l` during interval `k`.
    pub rows: Vec<Vec<Option<usize>>>,
}

impl ContactSequence {
    /// Number of intervals.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether there are no intervals.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    /// Surface of end `end` during interval `interval`.
    pub fn surface(&self, interval: usize, end: usize) -> Option<usize> {
        self.rows[interval][end]
    }
    /// Whether end `end` touches a surface during interval `interval`.
    pub fn in_contact(&self, interval: usize, end: usize) -> bool {
        self.rows[interval][end].is_some()
    }
    /// The knots `(a, b)` of the swing of end `end` that holds interval
    /// `interval`: it lifts off at knot `a` (interval `a − 1` in contact) and
    /// lands at knot `b` (interval `b` in contact). `None` if the end is in
    /// contact then, or if the sequence does not hold the swing's lift-off
    /// or touchdown (an end in the air from the first interval, or until
    /// the last: a hand that never grasps), whose path stays straight.
    pub fn swing_knots(&self, interval: usize, end: usize) -> Option<(usize, usize)> {
        if self.in_contact(interval, end) {
            return None;
        }
        let a = (0..interval)
            .rev()
            .find(|&k| self.in_contact(k, end))
            .map(|k| k + 1)?;
        let b = (interval + 1..self.len()).find(|&k| self.in_contact(k, end))?;
        Some((a, b))
    }
}
