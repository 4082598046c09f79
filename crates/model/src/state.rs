//! Owned SBCD states and inputs with named fields, and their conversion to
//! and from the flat vectors of [`crate::layout`].

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::layout::{Layout, input, point, read_vec3, write_quat, write_vec3};
use crate::robot::{ModelError, check_finite, check_finite_vec3};

/// Largest accepted `|‖q‖ − 1|` for a quaternion read from outside; farther
/// ones are rejected (the named types renormalise what they accept; flat
/// states are used as written).
pub const UNIT_TOLERANCE: f64 = 1e-3;

/// The state of one end (foot, hand).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndState {
    /// Position `p_l` (world, m).
    pub position: Vector3<f64>,
    /// Orientation `q_l` (world).
    pub orientation: UnitQuaternion<f64>,
}

/// A state point `x_k` (docs/problem.md, section 2).
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// CoM position `p` (world, m).
    pub com: Vector3<f64>,
    /// Base orientation `q` (world).
    pub base: UnitQuaternion<f64>,
    /// CoM velocity `v` (m/s).
    pub com_velocity: Vector3<f64>,
    /// Angular momentum about the CoM `L` (world, kg m²/s).
    pub angular_momentum: Vector3<f64>,
    /// Time `t` (s).
    pub time: f64,
    /// One entry per end, in model order.
    pub ends: Vec<EndState>,
}

/// The input of one end over an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndInput {
    /// Linear velocity `v_l` (m/s).
    pub velocity: Vector3<f64>,
    /// Angular velocity `ω_l` (world, rad/s).
    pub angular_velocity: Vector3<f64>,
    /// Stiffness `λ_l` (s⁻¹).
    pub stiffness: f64,
    /// CMP offset `r_l` (m).
    pub cmp_offset: Vector3<f64>,
    /// Scaled moment `η̂_l` (m²; the moment is `m λ_l² η̂_l`).
    pub moment: Vector3<f64>,
}

/// An input `u_k` (docs/problem.md, section 2).
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    /// Phase duration `τ` (s).
    pub duration: f64,
    /// One entry per end, in model order.
    pub ends: Vec<EndInput>,
}

fn check_len(field: &str, len: usize, expected: usize) -> Result<(), ModelError> {
    if len == expected {
        Ok(())
    } else {
        Err(ModelError::Length {
            field: field.into(),
            len,
            expected,
        })
    }
}

/// Reads a quaternion at `offset`, rejecting non-finite values and norms far
/// from 1 (naming `field`), renormalising the rest.
fn read_unit_quat(
    x: &[f64],
    offset: usize,
    field: &str,
) -> Result<UnitQuaternion<f64>, ModelError> {
    for i in 0..4 {
        check_finite(|| format!("{field}[{i}]"), x[offset + i])?;
    }
    let q = Quaternion::new(x[offset], x[offset + 1], x[offset + 2], x[offset + 3]);
    check_unit(field, &q)?;
    Ok(UnitQuaternion::from_quaternion(q))
}

fn check_unit(field: &str, q: &Quaternion<f64>) -> Result<(), ModelError> {
    let norm = q.norm();
    if (norm - 1.0).abs() <= UNIT_TOLERANCE {
        Ok(())
    } else {
        Err(ModelError::NotUnitQuaternion {
            field: field.into(),
            norm,
            tolerance: UNIT_TOLERANCE,
        })
    }
}

fn check_quat(field: &str, q: &UnitQuaternion<f64>) -> Result<(), ModelError> {
    for (i, c) in q.coords.iter().enumerate() {
        // coords are [x, y, z, w]; report the scalar-first index of the flat layout.
        check_finite(|| format!("{field}[{}]", (i + 1) % 4), *c)?;
    }
    check_unit(field, q.quaternion())
}

impl State {
    /// A state with every vector zero, every orientation the identity.
    pub fn zeros(n_ends: usize) -> Self {
        Self {
            com: Vector3::zeros(),
            base: UnitQuaternion::identity(),
            com_velocity: Vector3::zeros(),
            angular_momentum: Vector3::zeros(),
            time: 0.0,
            ends: vec![
                EndState {
                    position: Vector3::zeros(),
                    orientation: UnitQuaternion::identity(),
                };
                n_ends
            ],
        }
    }

    /// The layout of this state's flat form.
    pub fn layout(&self) -> Layout {
        Layout::new(self.ends.len())
    }

    /// Checks that every number is finite and every quaternion is within
    /// [`UNIT_TOLERANCE`] of unit norm, naming the first bad field.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_finite_vec3("com", &self.com)?;
        check_quat("base", &self.base)?;
        check_finite_vec3("com_velocity", &self.com_velocity)?;
        check_finite_vec3("angular_momentum", &self.angular_momentum)?;
        check_finite(|| "time".into(), self.time)?;
        for (l, end) in self.ends.iter().enumerate() {
            check_finite_vec3(&format!("ends[{l}].position"), &end.position)?;
            check_quat(&format!("ends[{l}].orientation"), &end.orientation)?;
        }
        Ok(())
    }

    /// Writes the flat point (the flat ordering of [`crate::layout`]) into `x`, which must have
    /// length `14 + 7 n_e`.
    pub fn write_to(&self, x: &mut [f64]) -> Result<(), ModelError> {
        let layout = self.layout();
        check_len("state", x.len(), layout.nx())?;
        write_vec3(x, point::COM, &self.com);
        write_quat(x, point::BASE, &self.base);
        write_vec3(x, point::COM_VELOCITY, &self.com_velocity);
        write_vec3(x, point::ANGULAR_MOMENTUM, &self.angular_momentum);
        x[point::TIME] = self.time;
        for (l, end) in self.ends.iter().enumerate() {
            let o = layout.point_end(l);
            write_vec3(x, o + point::END_POSITION, &end.position);
            write_quat(x, o + point::END_ORIENTATION, &end.orientation);
        }
        Ok(())
    }

    /// The flat point (the flat ordering of [`crate::layout`]).
    pub fn to_flat(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.layout().nx()];
        self.write_to(&mut x)
            .expect("buffer sized from the state's own layout");
        x
    }

    /// Reads a flat point of a model with `n_ends` ends, rejecting a wrong
    /// length, non-finite numbers and quaternions far from unit (renormalising
    /// those within [`UNIT_TOLERANCE`]).
    pub fn from_flat(x: &[f64], n_ends: usize) -> Result<Self, ModelError> {
        let layout = Layout::new(n_ends);
        check_len("state", x.len(), layout.nx())?;
        check_finite_vec3("com", &read_vec3(x, point::COM))?;
        let base = read_unit_quat(x, point::BASE, "base")?;
        check_finite_vec3("com_velocity", &read_vec3(x, point::COM_VELOCITY))?;
        check_finite_vec3("angular_momentum", &read_vec3(x, point::ANGULAR_MOMENTUM))?;
        check_finite(|| "time".into(), x[point::TIME])?;
        let mut ends = Vec::with_capacity(n_ends);
        for l in 0..n_ends {
            let o = layout.point_end(l);
            let position = read_vec3(x, o + point::END_POSITION);
            check_finite_vec3(&format!("ends[{l}].position"), &position)?;
            let orientation = read_unit_quat(
                x,
                o + point::END_ORIENTATION,
                &format!("ends[{l}].orientation"),
            )?;
            ends.push(EndState {
                position,
                orientation,
            });
        }
        Ok(Self {
            com: read_vec3(x, point::COM),
            base,
            com_velocity: read_vec3(x, point::COM_VELOCITY),
            angular_momentum: read_vec3(x, point::ANGULAR_MOMENTUM),
            time: x[point::TIME],
            ends,
        })
    }
}

impl Default for EndInput {
    fn default() -> Self {
        Self {
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            stiffness: 0.0,
            cmp_offset: Vector3::zeros(),
            moment: Vector3::zeros(),
        }
    }
}

impl Input {
    /// An input with every number zero (all ends in flight, `τ = 0`).
    pub fn zeros(n_ends: usize) -> Self {
        Self {
            duration: 0.0,
            ends: vec![EndInput::default(); n_ends],
        }
    }

    /// The layout of this input's flat form.
    pub fn layout(&self) -> Layout {
        Layout::new(self.ends.len())
    }

    /// Checks that every number is finite and the duration is ≥ 0, naming
    /// the first bad field.
    pub fn validate(&self) -> Result<(), ModelError> {
        check_finite(|| "duration".into(), self.duration)?;
        if self.duration < 0.0 {
            return Err(ModelError::InvalidParameter {
                field: "duration".into(),
                value: self.duration,
                requirement: "must be ≥ 0",
            });
        }
        for (l, end) in self.ends.iter().enumerate() {
            check_finite_vec3(&format!("ends[{l}].velocity"), &end.velocity)?;
            check_finite_vec3(
                &format!("ends[{l}].angular_velocity"),
                &end.angular_velocity,
            )?;
            check_finite(|| format!("ends[{l}].stiffness"), end.stiffness)?;
            check_finite_vec3(&format!("ends[{l}].cmp_offset"), &end.cmp_offset)?;
            check_finite_vec3(&format!("ends[{l}].moment"), &end.moment)?;
        }
        Ok(())
    }

    /// Writes the flat input (the flat ordering of [`crate::layout`]) into `u`, which must have
    /// length `1 + 13 n_e`.
    pub fn write_to(&self, u: &mut [f64]) -> Result<(), ModelError> {
        let layout = self.layout();
        check_len("input", u.len(), layout.nu())?;
        u[input::DURATION] = self.duration;
        for (l, end) in self.ends.iter().enumerate() {
            let o = layout.input_end(l);
            write_vec3(u, o + input::VELOCITY, &end.velocity);
            write_vec3(u, o + input::ANGULAR_VELOCITY, &end.angular_velocity);
            u[o + input::STIFFNESS] = end.stiffness;
            write_vec3(u, o + input::CMP_OFFSET, &end.cmp_offset);
            write_vec3(u, o + input::MOMENT, &end.moment);
        }
        Ok(())
    }

    /// The flat input (the flat ordering of [`crate::layout`]).
    pub fn to_flat(&self) -> Vec<f64> {
        let mut u = vec![0.0; self.layout().nu()];
        self.write_to(&mut u)
            .expect("buffer sized from the input's own layout");
        u
    }

    /// Reads a flat input of a model with `n_ends` ends, rejecting a wrong
    /// length, non-finite numbers and a negative duration.
    pub fn from_flat(u: &[f64], n_ends: usize) -> Result<Self, ModelError> {
        let layout = Layout::new(n_ends);
        check_len("input", u.len(), layout.nu())?;
        let ends = (0..n_ends)
            .map(|l| {
                let o = layout.input_end(l);
                EndInput {
                    velocity: read_vec3(u, o + input::VELOCITY),
                    angular_velocity: read_vec3(u, o + input::ANGULAR_VELOCITY),
                    stiffness: u[o + input::STIFFNESS],
                    cmp_offset: read_vec3(u, o + input::CMP_OFFSET),
                    moment: read_vec3(u, o + input::MOMENT),
                }
            })
            .collect();
        let out = Self {
            duration: u[input::DURATION],
            ends,
        };
        out.validate()?;
        Ok(out)
    }
}

/// Checks a flat state point without building a [`State`]: length,
/// finiteness, unit quaternions (the same rules as [`State::from_flat`]).
pub fn validate_flat_state(x: &[f64], n_ends: usize) -> Result<(), ModelError> {
    State::from_flat(x, n_ends).map(|_| ())
}

/// Checks a flat input without building an [`Input`] (the rules of
/// [`Input::from_flat`]).
pub fn validate_flat_input(u: &[f64], n_ends: usize) -> Result<(), ModelError> {
    Input::from_flat(u, n_ends).map(|_| ())
}
