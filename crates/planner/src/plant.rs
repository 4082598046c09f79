//! A simulated robot for closed-loop tests: the SBCD model's ODE integrated
//! by fixed-step RK4, independently of the closed form the planner uses.
//!
//! Over one interval the inputs and the end positions `p_l = p_{l,k}` are
//! held (zero-order hold, docs/problem.md, section 3) and the state `(p, v, L, q)` obeys
//!
//! ```text
//! ṗ = v
//! v̇ = Σ λ_l² (p − p_l − r_l) + ε² p − g
//! L̇ = Σ (p_l − p) × f_l + η_l,   f_l = m λ_l² (p − p_l − r_l),  η_l = m λ_l² η̂_l
//! q̇ = ½ (0, ω) ⊗ q,               ω = R(q) I⁻¹ (R(q)ᵀ L − L̂)
//! ```
//!
//! (the sum form of the dynamics, in which the closed form's aggregates
//! `λ̄`, `r̄`, `η̄` do not appear). RK4 steps are at most `max_step` long
//! ([`DEFAULT_PLANT_STEP`] by default, far finer than the planner's
//! rotation sub-steps); the quaternion is renormalised after every step. The ends
//! move exactly as in the model: `p_l += τ v_l`, `q_l ← Exp(τ ω_l) ⊗ q_l`.
//! A push is a sudden change of the CoM velocity at a given time.

use nalgebra::{Matrix3, Quaternion, SVector, UnitQuaternion, Vector3};

use crate::PlannerError;
use sbcd_model::layout::{
    InputView, Layout, StateView, input, point, read_quat, write_quat, write_vec3,
};
use sbcd_model::robot::Robot;
use sbcd_model::so3;
use sbcd_ocp::OcpDefinition;

/// Largest number of ends the plant supports (its scratch is on the stack).
pub const MAX_PLANT_ENDS: usize = 8;

/// The RK4 step of [`Plant::of_problem`] (s): 1 ms.
pub const DEFAULT_PLANT_STEP: f64 = 1e-3;

/// A sudden change of the CoM velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// When, in seconds after the start of the interval being simulated.
    pub at: f64,
    /// The velocity change `Δv` added to the CoM velocity (m/s).
    pub velocity_change: Vector3<f64>,
}

/// What happened during one simulated interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSegment {
    /// Lowest CoM height over the interval (m).
    pub min_com_height: f64,
    /// Highest CoM height over the interval (m).
    pub max_com_height: f64,
    /// Largest angle between the base's z axis and the vertical over the
    /// interval (rad, `acos(1 − 2(q_x² + q_y²))`).
    pub max_tilt: f64,
    /// RK4 steps taken.
    pub steps: usize,
}

impl PlantSegment {
    /// Extends this segment by `later`, which follows it.
    pub fn extend(&mut self, later: &PlantSegment) {
        self.min_com_height = self.min_com_height.min(later.min_com_height);
        self.max_com_height = self.max_com_height.max(later.max_com_height);
        self.max_tilt = self.max_tilt.max(later.max_tilt);
        self.steps += later.steps;
    }
}

/// The angle between the z axis of the orientation `(w, x, y, z)` (unit)
/// and the vertical (rad).
pub fn tilt(q: [f64; 4]) -> f64 {
    (1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
        .clamp(-1.0, 1.0)
        .acos()
}

/// Held data of one end over an interval.
#[derive(Debug, Clone, Copy, Default)]
struct HeldEnd {
    position: Vector3<f64>,
    stiffness_sq: f64,
    cmp_offset: Vector3<f64>,
    moment: Vector3<f64>,
}

/// `(p, v, L, q)` with `q` as `[w, x, y, z]`.
type Body = SVector<f64, 13>;

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct Plant {
    robot: Robot,
    epsilon: f64,
    layout: Layout,
    inertia_inv: Matrix3<f64>,
    max_step: f64,
}

impl Plant {
    /// A plant for `robot` with `n_ends` ends, regulariser `epsilon` and RK4
    /// steps of at most `max_step` seconds.
    pub fn new(
        robot: Robot,
        epsilon: f64,
        n_ends: usize,
        max_step: f64,
    ) -> Result<Self, PlannerError> {
        robot.validate()?;
        let inertia_inv = robot.inertia.try_inverse().ok_or_else(|| {
            PlannerError::invalid("plant.robot.inertia", 0.0, "must be invertible")
        })?;
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(PlannerError::invalid(
                "plant.epsilon",
                epsilon,
                "must be finite and > 0",
            ));
        }
        if !(max_step.is_finite() && max_step > 0.0) {
            return Err(PlannerError::invalid(
                "plant.max_step",
                max_step,
                "must be finite and > 0",
            ));
        }
        if n_ends == 0 || n_ends > MAX_PLANT_ENDS {
            return Err(PlannerError::invalid(
                "plant.n_ends",
                n_ends as f64,
                "must be between 1 and MAX_PLANT_ENDS",
            ));
        }
        Ok(Self {
            robot,
            epsilon,
            layout: Layout::new(n_ends),
            inertia_inv,
            max_step,
        })
    }

    /// A plant for a problem's robot, regulariser and ends, with RK4 steps
    /// of at most [`DEFAULT_PLANT_STEP`].
    pub fn of_problem(definition: &OcpDefinition) -> Result<Self, PlannerError> {
        Self::new(
            definition.robot,
            definition.params.epsilon,
            definition.ends.len(),
            DEFAULT_PLANT_STEP,
        )
    }

    /// The flat layout of the states and inputs it takes.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// Simulates one interval from state `x` under input `u` (its duration
    /// `τ = u[0]`), with an optional push, into `out` (length `nx`).
    /// Allocation-free.
    pub fn simulate_interval(
        &self,
        x: &[f64],
        u: &[f64],
        push: Option<Push>,
        out: &mut [f64],
    ) -> PlantSegment {
        let layout = self.layout;
        let (xs, us) = (StateView::new(x), InputView::new(u));
        let tau = us.duration().max(0.0);
        let mut ends = [HeldEnd::default(); MAX_PLANT_ENDS];
        for (l, end) in ends.iter_mut().enumerate().take(layout.n_ends) {
            *end = HeldEnd {
                position: xs.end_position(l),
                stiffness_sq: us.stiffness(l) * us.stiffness(l),
                cmp_offset: us.cmp_offset(l),
                moment: us.moment(l),
            };
        }
        let ends = &ends[..layout.n_ends];
        let mut body = Body::zeros();
        body.fixed_rows_mut::<3>(0).copy_from(&xs.com());
        body.fixed_rows_mut::<3>(3).copy_from(&xs.com_velocity());
        body.fixed_rows_mut::<3>(6)
            .copy_from(&xs.angular_momentum());
        let q = xs.base();
        body[9] = q.w;
        body[10] = q.i;
        body[11] = q.j;
        body[12] = q.k;

        let mut segment = PlantSegment {
            min_com_height: body[2],
            max_com_height: body[2],
            max_tilt: tilt([body[9], body[10], body[11], body[12]]),
            steps: 0,
        };
        let push = push.filter(|p| p.at >= 0.0 && p.at <= tau);
        let split = push.map_or(tau, |p| p.at);
        self.integrate(&mut body, ends, split, &mut segment);
        if let Some(p) = push {
            let v = body.fixed_rows::<3>(3) + p.velocity_change;
            body.fixed_rows_mut::<3>(3).copy_from(&v);
            self.integrate(&mut body, ends, tau - split, &mut segment);
        }

        out.copy_from_slice(x);
        write_vec3(out, point::COM, &body.fixed_rows::<3>(0).into_owned());
        write_vec3(
            out,
            point::COM_VELOCITY,
            &body.fixed_rows::<3>(3).into_owned(),
        );
        write_vec3(
            out,
            point::ANGULAR_MOMENTUM,
            &body.fixed_rows::<3>(6).into_owned(),
        );
        let q =
            UnitQuaternion::from_quaternion(Quaternion::new(body[9], body[10], body[11], body[12]));
        write_quat(out, point::BASE, &q);
        out[point::TIME] = x[point::TIME] + tau;
        for l in 0..layout.n_ends {
            let at = layout.point_end(l);
            let p = xs.end_position(l) + us.end_velocity(l) * tau;
            write_vec3(out, at + point::END_POSITION, &p);
            let ql = so3::exp(&(us.end_angular_velocity(l) * tau))
                * read_quat(x, at + point::END_ORIENTATION);
            write_quat(out, at + point::END_ORIENTATION, &ql);
        }
        debug_assert_eq!(input::DURATION, 0);
        segment
    }

    /// RK4 over `duration` in equal steps of at most `max_step`.
    fn integrate(
        &self,
        body: &mut Body,
        ends: &[HeldEnd],
        duration: f64,
        segment: &mut PlantSegment,
    ) {
        if duration <= 0.0 {
            return;
        }
        let steps = (duration / self.max_step).ceil().max(1.0) as usize;
        let h = duration / steps as f64;
        for _ in 0..steps {
            let k1 = self.derivative(body, ends);
            let k2 = self.derivative(&(*body + k1 * (0.5 * h)), ends);
            let k3 = self.derivative(&(*body + k2 * (0.5 * h)), ends);
            let k4 = self.derivative(&(*body + k3 * h), ends);
            *body += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            let norm = body.fixed_rows::<4>(9).norm();
            if norm > 0.0 {
                let q = body.fixed_rows::<4>(9) / norm;
                body.fixed_rows_mut::<4>(9).copy_from(&q);
            }
            segment.min_com_height = segment.min_com_height.min(body[2]);
            segment.max_com_height = segment.max_com_height.max(body[2]);
            segment.max_tilt = segment
                .max_tilt
                .max(tilt([body[9], body[10], body[11], body[12]]));
            segment.steps += 1;
        }
    }

    /// The right-hand side of the ODE.
    fn derivative(&self, body: &Body, ends: &[HeldEnd]) -> Body {
        let m = self.robot.mass;
        let p: Vector3<f64> = body.fixed_rows::<3>(0).into_owned();
        let v: Vector3<f64> = body.fixed_rows::<3>(3).into_owned();
        let l: Vector3<f64> = body.fixed_rows::<3>(6).into_owned();
        let q =
            UnitQuaternion::new_unchecked(Quaternion::new(body[9], body[10], body[11], body[12]));
        let mut acceleration = p * (self.epsilon * self.epsilon) - self.robot.gravity_vector();
        let mut torque = Vector3::zeros();
        for end in ends {
            let f = (p - end.position - end.cmp_offset) * (m * end.stiffness_sq);
            acceleration += f / m;
            torque += (end.position - p).cross(&f) + end.moment * (m * end.stiffness_sq);
        }
        let r = so3::rotation_matrix(&q);
        let omega = r * (self.inertia_inv * (r.transpose() * l - self.robot.momentum_offset));
        // q̇ = ½ (0, ω) ⊗ q (world-frame angular velocity, left product).
        let dq = Quaternion::from_parts(0.0, omega) * q.quaternion() * 0.5;
        let mut d = Body::zeros();
        d.fixed_rows_mut::<3>(0).copy_from(&v);
        d.fixed_rows_mut::<3>(3).copy_from(&acceleration);
        d.fixed_rows_mut::<3>(6).copy_from(&torque);
        d[9] = dq.w;
        d[10] = dq.i;
        d[11] = dq.j;
        d[12] = dq.k;
        d
    }
}
