//! Contact surfaces and contact sequences.

use nalgebra::{Matrix3, Vector3};

/// A contact surface: the plane through `origin` with unit normal `normal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// A point of the plane (world frame, m).
    pub origin: Vector3<f64>,
    /// Unit normal, pointing out of the ground.
    pub normal: Vector3<f64>,
}

impl Surface {
    /// The horizontal ground `z = 0`.
    pub fn ground() -> Self {
        Self {
            origin: Vector3::zeros(),
            normal: Vector3::z(),
        }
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
}
