//! Reference generators (docs/problem.md, section 7; seed algorithms 1 and 2).
//!
//! A generator turns a gait description into a contact sequence, reference
//! states `x_0^ref … x_N^ref` and inputs `u_0^ref … u_{N−1}^ref`:
//! - the CoM reference at knot `k` is `(c_x, c_y, h)`, `c` the mean position
//!   of the ends in contact during interval `k` (at knot `N`: of all ends),
//!   so it sways toward the stance foot;
//! - reference velocities are finite differences of the reference positions
//!   over the phase duration (zero at knot `N`);
//! - the stiffness reference solves `Σ s_l (p^ref − p_l^ref) = g` in the
//!   least-squares sense (pseudo-inverse) over the ends in contact, with
//!   `λ_l^ref = sqrt(max(s_l, 0))`; ends in the air get 0;
//! - orientations are the identity, momentum, end angular velocities, CMP
//!   offsets and moments zero, `t^ref = k τ^ref`.

use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use sbcd_model::layout::{Layout, input, point, write_quat, write_vec3};
use sbcd_ocp::ContactSequence;

/// The motion a reference describes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Gait {
    /// Stand still on every end (seed algorithm 1; the seed uses 4 intervals).
    Still {
        /// Number of intervals `N`.
        intervals: usize,
    },
    /// Walk on two ends (end 0 right, end 1 left; seed algorithm 2): a
    /// period of double support, right stance, double support, left stance;
    /// each swing lands the swing foot `step_length` ahead of the stance foot.
    Walk {
        /// Number of swings (`N = 2 × steps`; the seed uses 12).
        steps: usize,
        /// Distance `d` the swing foot lands ahead of the stance foot (m).
        step_length: f64,
    },
}

/// Everything a generator needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSpec {
    /// The gait.
    pub gait: Gait,
    /// Reference phase duration `τ^ref` (s).
    pub phase_duration: f64,
    /// Reference CoM height `h` (m).
    pub com_height: f64,
    /// Initial end positions (m); their number is the number of ends.
    pub end_positions: Vec<Vector3<f64>>,
    /// Index of the surface the ends stand on.
    pub surface: usize,
    /// Gravity's magnitude (m/s²).
    pub gravity: f64,
}

/// A generated reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Contact state per interval and end.
    pub contacts: ContactSequence,
    /// `x_0^ref … x_N^ref`.
    pub states: Vec<DVector<f64>>,
    /// `u_0^ref … u_{N−1}^ref`.
    pub inputs: Vec<DVector<f64>>,
}

impl Reference {
    /// The initial state: the reference at knot 0, at rest.
    pub fn initial_state(&self) -> DVector<f64> {
        let mut x = self.states[0].clone();
        for i in 0..3 {
            x[point::COM_VELOCITY + i] = 0.0;
        }
        x
    }
}

/// Why a reference cannot be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReferenceError {
    /// A walk needs exactly two ends.
    #[error("reference.gait = walk needs exactly 2 ends (right, left), got {0}")]
    WalkNeedsTwoEnds(usize),
    /// A parameter is out of range.
    #[error("reference.{field} = {value}: {reason}")]
    Invalid {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

/// End positions, per knot and end.
type Footholds = Vec<Vec<Vector3<f64>>>;

/// End positions at every knot and the contact sequence of a gait.
fn plan_footholds(spec: &ReferenceSpec) -> Result<(ContactSequence, Footholds), ReferenceError> {
    let n_ends = spec.end_positions.len();
    let surface = Some(spec.surface);
    match spec.gait {
        Gait::Still { intervals } => {
            if intervals == 0 {
                return Err(ReferenceError::Invalid {
                    field: "intervals",
                    value: 0.0,
                    reason: "must be at least 1",
                });
            }
            let contacts = ContactSequence {
                rows: vec![vec![surface; n_ends]; intervals],
            };
            Ok((contacts, vec![spec.end_positions.clone(); intervals + 1]))
        }
        Gait::Walk { steps, step_length } => {
            if n_ends != 2 {
                return Err(ReferenceError::WalkNeedsTwoEnds(n_ends));
            }
            if steps == 0 {
                return Err(ReferenceError::Invalid {
                    field: "steps",
                    value: 0.0,
                    reason: "must be at least 1",
                });
            }
            if !step_length.is_finite() {
                return Err(ReferenceError::Invalid {
                    field: "step_length",
                    value: step_length,
                    reason: "must be finite",
                });
            }
            const RIGHT: usize = 0;
            const LEFT: usize = 1;
            let intervals = 2 * steps;
            let mut rows = Vec::with_capacity(intervals);
            let mut positions = vec![spec.end_positions.clone()];
            for k in 0..intervals {
                let mut next = positions[k].clone();
                let row = match k % 4 {
                    // Right stance: the left foot lands ahead of the right.
                    1 => {
                        next[LEFT].x = next[RIGHT].x + step_length;
                        vec![surface, None]
                    }
                    // Left stance: the right foot lands ahead of the left.
                    3 => {
                        next[RIGHT].x = next[LEFT].x + step_length;
                        vec![None, surface]
                    }
                    _ => vec![surface, surface],
                };
                rows.push(row);
                positions.push(next);
            }
            Ok((ContactSequence { rows }, positions))
        }
    }
}

/// Least-squares stiffness reference of the ends in contact (docs/problem.md, section 7).
fn stiffness_reference(
    com: &Vector3<f64>,
    end_positions: &[Vector3<f64>],
    in_contact: &[bool],
    gravity: f64,
) -> Vec<f64> {
    let stance: Vec<usize> = (0..end_positions.len())
        .filter(|&l| in_contact[l])
        .collect();
    let mut stiffness = vec![0.0; end_positions.len()];
    if stance.is_empty() {
        return stiffness;
    }
    let m = DMatrix::from_fn(3, stance.len(), |i, j| com[i] - end_positions[stance[j]][i]);
    let g = DVector::from_column_slice(&[0.0, 0.0, gravity]);
    // Minimum-norm least squares via the SVD (the system is overdetermined
    // for one or two ends and may be rank deficient for coplanar ones).
    let svd = m.svd(true, true);
    let s = svd
        .solve(&g, 1e-12)
        .unwrap_or_else(|_| DVector::zeros(stance.len()));
    for (j, &l) in stance.iter().enumerate() {
        stiffness[l] = s[j].max(0.0).sqrt();
    }
    stiffness
}

/// Checks the fields every generator uses: the phase duration and the CoM height.
fn check_timing(spec: &ReferenceSpec) -> Result<(), ReferenceError> {
    if !(spec.phase_duration.is_finite() && spec.phase_duration > 0.0) {
        return Err(ReferenceError::Invalid {
            field: "phase_duration",
            value: spec.phase_duration,
            reason: "must be positive",
        });
    }
    if !spec.com_height.is_finite() {
        return Err(ReferenceError::Invalid {
            field: "com_height",
            value: spec.com_height,
            reason: "must be finite",
        });
    }
    Ok(())
}

/// Generates the reference of `spec`.
pub fn generate(spec: &ReferenceSpec) -> Result<Reference, ReferenceError> {
    check_timing(spec)?;
    let n_ends = spec.end_positions.len();
    let layout = Layout::new(n_ends);
    let (contacts, footholds) = plan_footholds(spec)?;
    let horizon = contacts.len();
    let tau = spec.phase_duration;

    let com: Vec<Vector3<f64>> = (0..=horizon)
        .map(|k| {
            let ends: Vec<usize> = if k < horizon {
                (0..n_ends).filter(|&l| contacts.in_contact(k, l)).collect()
            } else {
                (0..n_ends).collect()
            };
            let ends = if ends.is_empty() {
                (0..n_ends).collect()
            } else {
                ends
            };
            let mean =
                ends.iter().map(|&l| footholds[k][l]).sum::<Vector3<f64>>() / ends.len() as f64;
            Vector3::new(mean.x, mean.y, spec.com_height)
        })
        .collect();

    let identity = UnitQuaternion::identity();
    let mut states = Vec::with_capacity(horizon + 1);
    for k in 0..=horizon {
        let mut x = DVector::zeros(layout.nx());
        let velocity = if k < horizon {
            (com[k + 1] - com[k]) / tau
        } else {
            Vector3::zeros()
        };
        let xs = x.as_mut_slice();
        write_vec3(xs, point::COM, &com[k]);
        write_quat(xs, point::BASE, &identity);
        write_vec3(xs, point::COM_VELOCITY, &velocity);
        xs[point::TIME] = k as f64 * tau;
        for l in 0..n_ends {
            let at = layout.point_end(l);
            write_vec3(xs, at + point::END_POSITION, &footholds[k][l]);
            write_quat(xs, at + point::END_ORIENTATION, &identity);
        }
        states.push(x);
    }

    let mut inputs = Vec::with_capacity(horizon);
    for k in 0..horizon {
        let mut u = DVector::zeros(layout.nu());
        let in_contact: Vec<bool> = (0..n_ends).map(|l| contacts.in_contact(k, l)).collect();
        let stiffness = stiffness_reference(&com[k], &footholds[k], &in_contact, spec.gravity);
        let us = u.as_mut_slice();
        us[input::DURATION] = tau;
        for l in 0..n_ends {
            let at = layout.input_end(l);
            let velocity = (footholds[k + 1][l] - footholds[k][l]) / tau;
            write_vec3(us, at + input::VELOCITY, &velocity);
            us[at + input::STIFFNESS] = stiffness[l];
        }
        inputs.push(u);
    }
    Ok(Reference {
        contacts,
        states,
        inputs,
    })
}

/// A reference without an end, for a receding horizon: the contact row,
/// reference state and reference input of any global interval or knot
/// index `j ≥ 0`, so a planner can slide its window forward forever.
///
/// It follows the rules of [`generate`] at every knot, with one difference:
/// there is no last knot, so the CoM reference at knot `j` is always the mean
/// of the ends in contact during interval `j`, with the velocity toward knot
/// `j + 1` (where [`generate`] ends a finite walk at rest over both feet).
/// For a window of `N` intervals starting at `j_0`, knots `j_0 … j_0 + N − 2`
/// and intervals `j_0 … j_0 + N − 1` agree with [`generate`] of the same gait
/// shifted by `j_0`.
///
/// A walk's footholds are closed-form: with `d` the step length and the
/// right foot starting at `x_R`, the `s`-th swing (s = 1, 2, …) lands at
/// `x_R + s d`; odd swings are the left foot's (intervals `4i + 1`), even
/// swings the right foot's (intervals `4i + 3`). Every query is `O(1)` and
/// allocation-free (the stiffness least-squares problem of one or two stance
/// ends is solved with fixed-size matrices).
#[derive(Debug, Clone, PartialEq)]
pub struct UnboundedReference {
    gait: UnboundedGait,
    phase_duration: f64,
    com_height: f64,
    end_positions: Vec<Vector3<f64>>,
    surface: usize,
    gravity: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum UnboundedGait {
    /// Every end in contact, the configuration held; the stiffness is the
    /// same at every interval.
    Still { stiffness: Vec<f64> },
    /// Two ends, the walk's period of four phases.
    Walk { step_length: f64 },
}

const RIGHT: usize = 0;
const LEFT: usize = 1;

/// Least-squares stiffness of at most two stance ends without allocating
/// (the rules of [`stiffness_reference`]).
fn stiffness_two_ends(
    com: &Vector3<f64>,
    end_positions: [Vector3<f64>; 2],
    in_contact: [bool; 2],
    gravity: f64,
) -> [f64; 2] {
    let g = Vector3::new(0.0, 0.0, gravity);
    let mut out = [0.0; 2];
    match in_contact {
        [true, true] => {
            let m = nalgebra::Matrix3x2::from_columns(&[
                com - end_positions[0],
                com - end_positions[1],
            ]);
            if let Ok(s) = m.svd(true, true).solve(&g, 1e-12) {
                out = [s[0].max(0.0).sqrt(), s[1].max(0.0).sqrt()];
            }
        }
        [true, false] | [false, true] => {
            let l = usize::from(in_contact[1]);
            let a = com - end_positions[l];
            let norm_sq = a.norm_squared();
            if norm_sq > 0.0 {
                out[l] = (a.dot(&g) / norm_sq).max(0.0).sqrt();
            }
        }
        [false, false] => {}
    }
    out
}

impl UnboundedReference {
    /// The unbounded form of `spec`'s gait; the gait's own length
    /// (`intervals`, `steps`) is ignored. Checks the same fields as
    /// [`generate`].
    pub fn new(spec: &ReferenceSpec) -> Result<Self, ReferenceError> {
        check_timing(spec)?;
        let n_ends = spec.end_positions.len();
        let gait = match spec.gait {
            Gait::Still { .. } => {
                let com = mean_com(&spec.end_positions, spec.com_height);
                UnboundedGait::Still {
                    stiffness: stiffness_reference(
                        &com,
                        &spec.end_positions,
                        &vec![true; n_ends],
                        spec.gravity,
                    ),
                }
            }
            Gait::Walk { step_length, .. } => {
                if n_ends != 2 {
                    return Err(ReferenceError::WalkNeedsTwoEnds(n_ends));
                }
                if !step_length.is_finite() {
                    return Err(ReferenceError::Invalid {
                        field: "step_length",
                        value: step_length,
                        reason: "must be finite",
                    });
                }
                UnboundedGait::Walk { step_length }
            }
        };
        Ok(Self {
            gait,
            phase_duration: spec.phase_duration,
            com_height: spec.com_height,
            end_positions: spec.end_positions.clone(),
            surface: spec.surface,
            gravity: spec.gravity,
        })
    }

    /// Number of ends.
    pub fn n_ends(&self) -> usize {
        self.end_positions.len()
    }

    /// The flat layout of the states and inputs it writes.
    pub fn layout(&self) -> Layout {
        Layout::new(self.n_ends())
    }

    /// Number of intervals after which the contact pattern repeats: 1 for
    /// the still gait, 4 for the walk (double support, right stance, double
    /// support, left stance). Interval `j + period` is interval `j` moved
    /// along by the gait's stride.
    pub fn period(&self) -> usize {
        match self.gait {
            UnboundedGait::Still { .. } => 1,
            UnboundedGait::Walk { .. } => 4,
        }
    }

    /// Reference phase duration `τ^ref` (s).
    pub fn phase_duration(&self) -> f64 {
        self.phase_duration
    }

    /// Reference CoM height `h` (m).
    pub fn com_height(&self) -> f64 {
        self.com_height
    }

    /// Surface of end `end` during global interval `interval` (`None`: swing).
    pub fn surface(&self, interval: usize, end: usize) -> Option<usize> {
        match self.gait {
            UnboundedGait::Still { .. } => Some(self.surface),
            UnboundedGait::Walk { .. } => match (interval % 4, end) {
                (1, LEFT) | (3, RIGHT) => None,
                _ => Some(self.surface),
            },
        }
    }

    /// Writes the contact row of global interval `interval` (one entry per end).
    pub fn write_contacts(&self, interval: usize, row: &mut [Option<usize>]) {
        for (end, entry) in row.iter_mut().enumerate() {
            *entry = self.surface(interval, end);
        }
    }

    /// Position of end `end` at global knot `knot` (m).
    pub fn end_position(&self, knot: usize, end: usize) -> Vector3<f64> {
        let mut p = self.end_positions[end];
        if let UnboundedGait::Walk { step_length } = self.gait {
            let origin = self.end_positions[RIGHT].x;
            if end == LEFT {
                // Left swings end intervals 1, 5, 9, …: swings 1, 3, 5, ….
                let swings = (knot + 2) / 4;
                if swings > 0 {
                    p.x = origin + (2 * swings - 1) as f64 * step_length;
                }
            } else {
                // Right swings end intervals 3, 7, …: swings 2, 4, ….
                let swings = knot / 4;
                if swings > 0 {
                    p.x = origin + (2 * swings) as f64 * step_length;
                }
            }
        }
        p
    }

    /// CoM reference at global knot `knot`: the mean of the ends in contact
    /// during interval `knot`, at the reference height.
    pub fn com(&self, knot: usize) -> Vector3<f64> {
        let mut sum = Vector3::zeros();
        let mut count = 0usize;
        for l in 0..self.n_ends() {
            if self.surface(knot, l).is_some() {
                sum += self.end_position(knot, l);
                count += 1;
            }
        }
        if count == 0 {
            for l in 0..self.n_ends() {
                sum += self.end_position(knot, l);
            }
            count = self.n_ends();
        }
        let mean = sum / count as f64;
        Vector3::new(mean.x, mean.y, self.com_height)
    }

    /// Writes the reference state of global knot `knot` into `x` (length `nx`).
    pub fn write_state(&self, knot: usize, x: &mut [f64]) {
        let layout = self.layout();
        let identity = UnitQuaternion::identity();
        let com = self.com(knot);
        let velocity = (self.com(knot + 1) - com) / self.phase_duration;
        x.fill(0.0);
        write_vec3(x, point::COM, &com);
        write_quat(x, point::BASE, &identity);
        write_vec3(x, point::COM_VELOCITY, &velocity);
        x[point::TIME] = knot as f64 * self.phase_duration;
        for l in 0..self.n_ends() {
            let at = layout.point_end(l);
            write_vec3(x, at + point::END_POSITION, &self.end_position(knot, l));
            write_quat(x, at + point::END_ORIENTATION, &identity);
        }
    }

    /// Writes the reference input of global interval `interval` into `u`
    /// (length `nu`).
    pub fn write_input(&self, interval: usize, u: &mut [f64]) {
        let layout = self.layout();
        let tau = self.phase_duration;
        u.fill(0.0);
        u[input::DURATION] = tau;
        let stiffness_of = |l: usize| -> f64 {
            match &self.gait {
                UnboundedGait::Still { stiffness } => stiffness[l],
                UnboundedGait::Walk { .. } => {
                    let contact = [
                        self.surface(interval, RIGHT).is_some(),
                        self.surface(interval, LEFT).is_some(),
                    ];
                    let feet = [
                        self.end_position(interval, RIGHT),
                        self.end_position(interval, LEFT),
                    ];
                    stiffness_two_ends(&self.com(interval), feet, contact, self.gravity)[l]
                }
            }
        };
        for l in 0..self.n_ends() {
            let at = layout.input_end(l);
            let velocity =
                (self.end_position(interval + 1, l) - self.end_position(interval, l)) / tau;
            write_vec3(u, at + input::VELOCITY, &velocity);
            u[at + input::STIFFNESS] = stiffness_of(l);
        }
    }

    /// The window of `horizon` intervals starting at global interval `first`
    /// as a [`Reference`] (allocates; a planner shifting its window uses the
    /// `write_*` methods instead).
    pub fn window(&self, first: usize, horizon: usize) -> Reference {
        let layout = self.layout();
        let n_ends = self.n_ends();
        let rows = (first..first + horizon)
            .map(|j| (0..n_ends).map(|l| self.surface(j, l)).collect())
            .collect();
        let states = (first..=first + horizon)
            .map(|j| {
                let mut x = DVector::zeros(layout.nx());
                self.write_state(j, x.as_mut_slice());
                x
            })
            .collect();
        let inputs = (first..first + horizon)
            .map(|j| {
                let mut u = DVector::zeros(layout.nu());
                self.write_input(j, u.as_mut_slice());
                u
            })
            .collect();
        Reference {
            contacts: ContactSequence { rows },
            states,
            inputs,
        }
    }
}

/// Mean of `end_positions` at height `height`.
fn mean_com(end_positions: &[Vector3<f64>], height: f64) -> Vector3<f64> {
    let mean = end_positions.iter().sum::<Vector3<f64>>() / end_positions.len().max(1) as f64;
    Vector3::new(mean.x, mean.y, height)
}

impl sbcd_ocp::WindowSource for UnboundedReference {
    fn n_ends(&self) -> usize {
        UnboundedReference::n_ends(self)
    }
    fn surface(&self, interval: usize, end: usize) -> Option<usize> {
        UnboundedReference::surface(self, interval, end)
    }
    fn write_state(&self, knot: usize, x: &mut [f64]) {
        UnboundedReference::write_state(self, knot, x);
    }
    fn write_input(&self, interval: usize, u: &mut [f64]) {
        UnboundedReference::write_input(self, interval, u);
    }
}
