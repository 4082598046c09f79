//! Flat layouts of the SBCD state point, its tangent and the input.
//!
//! The solver works on flat vectors; these offsets give every number a name.
//! Orderings follow docs/problem.md, section 2:
//! - point `x = [p(3), q(4: w,x,y,z), v(3), L(3), t(1), per end (p_l(3), q_l(4))]`,
//!   size `14 + 7 n_e`;
//! - tangent `dx = [p, θ, v, L, t, per end (p_l, θ_l)]`, size `13 + 6 n_e`;
//! - input `u = [τ, per end (v_l(3), ω_l(3), λ_l(1), r_l(3), η̂_l(3))]`, size `1 + 13 n_e`.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Offsets into a state point.
pub mod point {
    /// CoM position `p`.
    pub const COM: usize = 0;
    /// Base orientation `q` (4 numbers, scalar first).
    pub const BASE: usize = 3;
    /// CoM velocity `v`.
    pub const COM_VELOCITY: usize = 7;
    /// Angular momentum about the CoM `L`.
    pub const ANGULAR_MOMENTUM: usize = 10;
    /// Time `t`.
    pub const TIME: usize = 13;
    /// First end's block.
    pub const ENDS: usize = 14;
    /// Numbers per end.
    pub const PER_END: usize = 7;
    /// End position, within an end's block.
    pub const END_POSITION: usize = 0;
    /// End orientation (4 numbers), within an end's block.
    pub const END_ORIENTATION: usize = 3;
}

/// Offsets into a state tangent vector.
pub mod tangent {
    /// CoM position.
    pub const COM: usize = 0;
    /// Base rotation vector.
    pub const BASE: usize = 3;
    /// CoM velocity.
    pub const COM_VELOCITY: usize = 6;
    /// Angular momentum.
    pub const ANGULAR_MOMENTUM: usize = 9;
    /// Time.
    pub const TIME: usize = 12;
    /// First end's block.
    pub const ENDS: usize = 13;
    /// Numbers per end.
    pub const PER_END: usize = 6;
    /// End position, within an end's block.
    pub const END_POSITION: usize = 0;
    /// End rotation vector, within an end's block.
    pub const END_ORIENTATION: usize = 3;
}

/// Offsets into an input vector.
pub mod input {
    /// Phase duration `τ`.
    pub const DURATION: usize = 0;
    /// First end's block.
    pub const ENDS: usize = 1;
    /// Numbers per end.
    pub const PER_END: usize = 13;
    /// End linear velocity `v_l`.
    pub const VELOCITY: usize = 0;
    /// End angular velocity `ω_l` (world frame).
    pub const ANGULAR_VELOCITY: usize = 3;
    /// Stiffness `λ_l`.
    pub const STIFFNESS: usize = 6;
    /// CMP offset `r_l`.
    pub const CMP_OFFSET: usize = 7;
    /// Scaled moment `η̂_l`.
    pub const MOMENT: usize = 10;
}

/// Sizes and per-end offsets for a model with `n_ends` ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Number of ends (feet, hands).
    pub n_ends: usize,
}

impl Layout {
    /// The layout of a model with `n_ends` ends.
    #[inline]
    pub const fn new(n_ends: usize) -> Self {
        Self { n_ends }
    }
    /// Point size `14 + 7 n_e`.
    #[inline]
    pub const fn nx(&self) -> usize {
        point::ENDS + point::PER_END * self.n_ends
    }
    /// Tangent size `13 + 6 n_e`.
    #[inline]
    pub const fn ndx(&self) -> usize {
        tangent::ENDS + tangent::PER_END * self.n_ends
    }
    /// Input size `1 + 13 n_e`.
    #[inline]
    pub const fn nu(&self) -> usize {
        input::ENDS + input::PER_END * self.n_ends
    }
    /// Start of end `l`'s block in the point.
    #[inline]
    pub const fn point_end(&self, l: usize) -> usize {
        point::ENDS + point::PER_END * l
    }
    /// Start of end `l`'s block in the tangent.
    #[inline]
    pub const fn tangent_end(&self, l: usize) -> usize {
        tangent::ENDS + tangent::PER_END * l
    }
    /// Start of end `l`'s block in the input.
    #[inline]
    pub const fn input_end(&self, l: usize) -> usize {
        input::ENDS + input::PER_END * l
    }
}

/// The name a file gives entry `i` of a flat state point: `com[2]`,
/// `base[0]`, `time`, `ends[1].orientation[3]`.
pub fn point_field(i: usize) -> String {
    let named = [
        (point::COM, "com", 3),
        (point::BASE, "base", 4),
        (point::COM_VELOCITY, "com_velocity", 3),
        (point::ANGULAR_MOMENTUM, "angular_momentum", 3),
    ];
    if let Some((at, name, _)) = named.iter().find(|(at, _, n)| (*at..at + n).contains(&i)) {
        return format!("{name}[{}]", i - at);
    }
    if i == point::TIME {
        return "time".into();
    }
    let (l, j) = (
        (i - point::ENDS) / point::PER_END,
        (i - point::ENDS) % point::PER_END,
    );
    match j {
        j if j < point::END_ORIENTATION => format!("ends[{l}].position[{j}]"),
        j => format!("ends[{l}].orientation[{}]", j - point::END_ORIENTATION),
    }
}

/// The name a file gives entry `i` of a flat input: `duration`,
/// `ends[0].cmp_offset[1]`.
pub fn input_field(i: usize) -> String {
    if i == input::DURATION {
        return "duration".into();
    }
    let (l, j) = (
        (i - input::ENDS) / input::PER_END,
        (i - input::ENDS) % input::PER_END,
    );
    let (name, at) = match j {
        j if j >= input::MOMENT => ("moment", input::MOMENT),
        j if j >= input::CMP_OFFSET => ("cmp_offset", input::CMP_OFFSET),
        j if j == input::STIFFNESS => return format!("ends[{l}].stiffness"),
        j if j >= input::ANGULAR_VELOCITY => ("angular_velocity", input::ANGULAR_VELOCITY),
        _ => ("velocity", input::VELOCITY),
    };
    format!("ends[{l}].{name}[{}]", j - at)
}

/// Reads a 3-vector at `offset`.
#[inline]
pub fn read_vec3(x: &[f64], offset: usize) -> Vector3<f64> {
    Vector3::new(x[offset], x[offset + 1], x[offset + 2])
}

/// Writes a 3-vector at `offset`.
#[inline]
pub fn write_vec3(x: &mut [f64], offset: usize, v: &Vector3<f64>) {
    x[offset] = v.x;
    x[offset + 1] = v.y;
    x[offset + 2] = v.z;
}

/// Reads a quaternion stored scalar first `[w, x, y, z]` at `offset`, as a
/// unit quaternion (no renormalisation: the stored value is taken as unit).
#[inline]
pub fn read_quat(x: &[f64], offset: usize) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(
        x[offset],
        x[offset + 1],
        x[offset + 2],
        x[offset + 3],
    ))
}

/// Writes a quaternion scalar first `[w, x, y, z]` at `offset`.
#[inline]
pub fn write_quat(x: &mut [f64], offset: usize, q: &UnitQuaternion<f64>) {
    x[offset] = q.w;
    x[offset + 1] = q.i;
    x[offset + 2] = q.j;
    x[offset + 3] = q.k;
}

/// Named read access to a flat state point.
#[derive(Debug, Clone, Copy)]
pub struct StateView<'a> {
    x: &'a [f64],
}

impl<'a> StateView<'a> {
    /// Wraps a flat point (its length fixes the number of ends).
    #[inline]
    pub fn new(x: &'a [f64]) -> Self {
        debug_assert!(
            x.len() >= point::ENDS && (x.len() - point::ENDS).is_multiple_of(point::PER_END)
        );
        Self { x }
    }
    /// Number of ends.
    #[inline]
    pub fn n_ends(&self) -> usize {
        (self.x.len() - point::ENDS) / point::PER_END
    }
    /// CoM position.
    #[inline]
    pub fn com(&self) -> Vector3<f64> {
        read_vec3(self.x, point::COM)
    }
    /// Base orientation.
    #[inline]
    pub fn base(&self) -> UnitQuaternion<f64> {
        read_quat(self.x, point::BASE)
    }
    /// CoM velocity.
    #[inline]
    pub fn com_velocity(&self) -> Vector3<f64> {
        read_vec3(self.x, point::COM_VELOCITY)
    }
    /// Angular momentum about the CoM.
    #[inline]
    pub fn angular_momentum(&self) -> Vector3<f64> {
        read_vec3(self.x, point::ANGULAR_MOMENTUM)
    }
    /// Time.
    #[inline]
    pub fn time(&self) -> f64 {
        self.x[point::TIME]
    }
    /// Position of end `l`.
    #[inline]
    pub fn end_position(&self, l: usize) -> Vector3<f64> {
        read_vec3(
            self.x,
            point::ENDS + point::PER_END * l + point::END_POSITION,
        )
    }
    /// Orientation of end `l`.
    #[inline]
    pub fn end_orientation(&self, l: usize) -> UnitQuaternion<f64> {
        read_quat(
            self.x,
            point::ENDS + point::PER_END * l + point::END_ORIENTATION,
        )
    }
}

/// Named read access to a flat input.
#[derive(Debug, Clone, Copy)]
pub struct InputView<'a> {
    u: &'a [f64],
}

impl<'a> InputView<'a> {
    /// Wraps a flat input (its length fixes the number of ends).
    #[inline]
    pub fn new(u: &'a [f64]) -> Self {
        debug_assert!(
            u.len() >= input::ENDS && (u.len() - input::ENDS).is_multiple_of(input::PER_END)
        );
        Self { u }
    }
    /// Number of ends.
    #[inline]
    pub fn n_ends(&self) -> usize {
        (self.u.len() - input::ENDS) / input::PER_END
    }
    /// Phase duration.
    #[inline]
    pub fn duration(&self) -> f64 {
        self.u[input::DURATION]
    }
    #[inline]
    fn end(&self, l: usize, field: usize) -> usize {
        input::ENDS + input::PER_END * l + field
    }
    /// Linear velocity of end `l`.
    #[inline]
    pub fn end_velocity(&self, l: usize) -> Vector3<f64> {
        read_vec3(self.u, self.end(l, input::VELOCITY))
    }
    /// Angular velocity (world frame) of end `l`.
    #[inline]
    pub fn end_angular_velocity(&self, l: usize) -> Vector3<f64> {
        read_vec3(self.u, self.end(l, input::ANGULAR_VELOCITY))
    }
    /// Stiffness `λ_l`.
    #[inline]
    pub fn stiffness(&self, l: usize) -> f64 {
        self.u[self.end(l, input::STIFFNESS)]
    }
    /// CMP offset `r_l`.
    #[inline]
    pub fn cmp_offset(&self, l: usize) -> Vector3<f64> {
        read_vec3(self.u, self.end(l, input::CMP_OFFSET))
    }
    /// Scaled moment `η̂_l`.
    #[inline]
    pub fn moment(&self, l: usize) -> Vector3<f64> {
        read_vec3(self.u, self.end(l, input::MOMENT))
    }
}

impl Layout {
    /// Named runs of the tangent: `(name, start, length)` in the flat ordering
    /// (`com`, `base`, `com_velocity`, `angular_momentum`, `time`, then
    /// `ends[l].position`, `ends[l].orientation` per end).
    pub fn tangent_fields(&self) -> Vec<(String, usize, usize)> {
        let mut f = vec![
            ("com".to_string(), tangent::COM, 3),
            ("base".to_string(), tangent::BASE, 3),
            ("com_velocity".to_string(), tangent::COM_VELOCITY, 3),
            ("angular_momentum".to_string(), tangent::ANGULAR_MOMENTUM, 3),
            ("time".to_string(), tangent::TIME, 1),
        ];
        for l in 0..self.n_ends {
            let o = self.tangent_end(l);
            f.push((format!("ends[{l}].position"), o + tangent::END_POSITION, 3));
            f.push((
                format!("ends[{l}].orientation"),
                o + tangent::END_ORIENTATION,
                3,
            ));
        }
        f
    }

    /// Named runs of the input: `(name, start, length)` in the flat ordering
    /// (`duration`, then `ends[l].velocity`, `.angular_velocity`,
    /// `.stiffness`, `.cmp_offset`, `.moment` per end).
    pub fn input_fields(&self) -> Vec<(String, usize, usize)> {
        let mut f = vec![("duration".to_string(), input::DURATION, 1)];
        for l in 0..self.n_ends {
            let o = self.input_end(l);
            f.push((format!("ends[{l}].velocity"), o + input::VELOCITY, 3));
            f.push((
                format!("ends[{l}].angular_velocity"),
                o + input::ANGULAR_VELOCITY,
                3,
            ));
            f.push((format!("ends[{l}].stiffness"), o + input::STIFFNESS, 1));
            f.push((format!("ends[{l}].cmp_offset"), o + input::CMP_OFFSET, 3));
            f.push((format!("ends[{l}].moment"), o + input::MOMENT, 3));
        }
        f
    }
}
