//! Contact surfaces and contact sequences.

use nalgebra::{Matrix3, Vector2, Vector3};
use sbcd_model::SwingInterval;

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

impl Extent {
    /// Signed distance (m) of the point `q` (surface frame, relative to the
    /// origin) from the polygon, positive outside, and its gradient in `q`:
    /// outside, the distance from the nearest point of an edge or vertex;
    /// inside, the largest (least negative) of the edges' signed distances.
    pub fn signed_distance(&self, q: &Vector2<f64>) -> (f64, Vector2<f64>) {
        let mut inside = (f64::NEG_INFINITY, Vector2::zeros());
        for i in 0..self.vertices.len() {
            let (normal, a) = self.edge(i);
            let outside = -normal.dot(&(q - a));
            if outside > inside.0 {
                inside = (outside, -normal);
            }
        }
        if inside.0 <= 0.0 {
            return inside;
        }
        let mut nearest = (f64::INFINITY, Vector2::zeros());
        let n = self.vertices.len();
        for i in 0..n {
            let (a, b) = (self.vertices[i], self.vertices[(i + 1) % n]);
            let e = b - a;
            let t = ((q - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            let away = q - (a + e * t);
            let d = away.norm();
            if d < nearest.0 {
                nearest = (d, away / d);
            }
        }
        nearest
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

    /// Signed distance (m) of `point` from the surface's solid, and its
    /// gradient: the solid is the surface's polygon swept against its
    /// normal without end (a tread's step, a wall's slab; the half-space
    /// below the plane when unbounded). `frame` is [`Self::frame`].
    ///
    /// With `a` the height above the plane and `b` the signed distance of
    /// the point's projection from the polygon (positive outside):
    /// `sqrt(a² + b²)` above and outside (the distance from an edge or a
    /// vertex: a step's edge), `a` above the polygon, `b` beside the solid,
    /// and `max(a, b)` inside it (negative). It is continuous, with a
    /// continuous gradient everywhere outside the solid (the distance from
    /// a convex set); the surface a point is over never switches.
    pub fn solid_distance(
        &self,
        frame: &Matrix3<f64>,
        point: &Vector3<f64>,
    ) -> (f64, Vector3<f64>) {
        let relative = point - self.origin;
        let a = self.normal.dot(&relative);
        let Some(extent) = &self.extent else {
            return (a, self.normal);
        };
        let (x_axis, y_axis) = (frame.column(0), frame.column(1));
        let local = Vector2::new(x_axis.dot(&relative), y_axis.dot(&relative));
        let (b, local_gradient) = extent.signed_distance(&local);
        let side = x_axis * local_gradient.x + y_axis * local_gradient.y;
        match (a >= 0.0, b > 0.0) {
            (true, true) => {
                let r = a.hypot(b);
                (r, (self.normal * a + side * b) / r)
            }
            (true, false) => (a, self.normal),
            (false, true) => (b, side),
            (false, false) if a > b => (a, self.normal),
            (false, false) => (b, side),
        }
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

    /// The swing interval of end `end` during interval `interval`: the
    /// swing's fraction at its start and end ([`SwingInterval`]), `None`
    /// where [`Self::swing_knots`] has no swing (the path stays straight).
    pub fn swing_interval(&self, interval: usize, end: usize) -> Option<SwingInterval> {
        let (a, b) = self.swing_knots(interval, end)?;
        Some(SwingInterval::of_knots(a, b, interval))
    }
}
