//! An independent check of a plan between its knots.
//!
//! Each interval is re-simulated from its state under its input by the
//! [`Plant`]'s RK4 of the model's ODE (its sum form), stopped at
//! `s_j = j τ / M`, `j = 1 … M` (the interval's end included), and the
//! physics is measured there against the problem's own limits, without the
//! optimiser's rows (nor their smoothing):
//!
//! ```text
//! friction [N]   ‖f_t‖ − μ f_z                       f = Sᵀ m λ² (p(s) − p_l − r_l)
//! CoP [m]        the moment rows' violation / f_z    (c_y,min f_z ≤ η_x ≤ c_y,max f_z, …)
//! torsion [m]    (|η_z| − μ_z f_z) / f_z
//! box [m]        outside box_min ≤ R(q(s))ᵀ (p_l + s v_l − p(s)) ≤ box_max
//! extent [m]     outside its surface's polygon, less the margin, at p_l + s v_l
//! clearance [m]  −(height above a surface's plane) of an end in the air on
//!                its lifted path p̃_l (s), over every surface whose polygon
//!                (no margin) it is over: below a tread, behind a wall or a rail
//! Σf_z           |Σ_l f_z / (m g) − 1|               (world z)
//! ```
//!
//! Forces act at the held end positions `p_l` (zero-order hold), as in
//! the model; the box and the extent use where the end is, the box and the
//! clearance on its lifted swing path ([`sbcd_model::swing`]). The wrench
//! figures concern ends in contact, the box every end, the clearance every
//! end in the air (the instant of a touchdown, `s = τ` before a contact, is
//! the contact's, not the swing's).

use nalgebra::{DVector, Matrix3, Vector2, Vector3};

use crate::PlannerError;
use crate::plant::Plant;
use sbcd_model::layout::{InputView, StateView, input};
use sbcd_ocp::{SbcdProblem, Surface};

/// The worst value of one figure and where it occurred.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Worst {
    /// The figure (a violation, in its unit; 0 or less: nowhere violated).
    pub value: f64,
    /// The interval.
    pub interval: usize,
    /// The end (0 for figures of all ends).
    pub end: usize,
    /// Time into the interval (s).
    pub time: f64,
}

impl Worst {
    fn none() -> Self {
        Self {
            value: f64::NEG_INFINITY,
            ..Self::default()
        }
    }
    fn update(&mut self, value: f64, interval: usize, end: usize, time: f64) {
        if value > self.value {
            *self = Self {
                value,
                interval,
                end,
                time,
            };
        }
    }
}

/// The worst figures of a plan inside its intervals (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalViolations {
    /// Friction cone: `‖f_t‖ − μ f_z` (N).
    pub friction: Worst,
    /// Centre of pressure outside the sole (m).
    pub cop: Worst,
    /// Torsion beyond `μ_z` (m).
    pub torsion: Worst,
    /// Outside the kinematic box (m).
    pub kinematic_box: Worst,
    /// Outside the surface's extent (m).
    pub extent: Worst,
    /// The lowest clearance of an end in the air, negated (m): positive
    /// where it is below a surface it is over.
    pub clearance: Worst,
    /// `|Σ f_z / (m g) − 1|` over all samples.
    pub force_balance: Worst,
}

/// Re-simulates every interval of the plan `(states, inputs)` of `problem`
/// and measures it at `samples` times inside each (see the module docs).
pub fn check_inside_intervals(
    problem: &SbcdProblem,
    states: &[DVector<f64>],
    inputs: &[DVector<f64>],
    samples: usize,
) -> Result<IntervalViolations, PlannerError> {
    let definition = problem.definition();
    let plant = Plant::of_problem(definition)?;
    let layout = problem.layout();
    let (mass, gravity) = (definition.robot.mass, definition.robot.gravity);
    let limits = &definition.limits;
    let frames = problem.surface_frames();
    let mut out = IntervalViolations {
        friction: Worst::none(),
        cop: Worst::none(),
        torsion: Worst::none(),
        kinematic_box: Worst::none(),
        extent: Worst::none(),
        clearance: Worst::none(),
        force_balance: Worst::none(),
    };
    let mut x_s = vec![0.0; layout.nx()];
    let mut u_s = vec![0.0; layout.nu()];
    for k in 0..inputs.len() {
        let (x, u) = (states[k].as_slice(), inputs[k].as_slice());
        let (start, held) = (StateView::new(x), InputView::new(u));
        let tau = held.duration();
        for j in 1..=samples {
            let s = tau * j as f64 / samples as f64;
            u_s.copy_from_slice(u);
            u_s[input::DURATION] = s;
            plant.simulate_interval(x, &u_s, None, &mut x_s);
            let at = StateView::new(&x_s);
            let (com, rotation) = (at.com(), at.base().to_rotation_matrix().into_inner());
            let mut total_fz = 0.0;
            let r = j as f64 / samples as f64;
            for l in 0..layout.n_ends {
                let ends = &definition.ends[l];
                // The end where it is (its box, extent and clearance), on
                // its lifted path in a swing.
                let swing = definition.contacts.swing_interval(k, l);
                let lift = swing.map_or(0.0, |w| w.lift(definition.params.swing_height, r));
                let end = at.end_position(l) + Vector3::z() * lift;
                if !definition.contacts.in_contact(k, l)
                    && !touches_down(definition, k, l, j, samples)
                {
                    for (surface, frame) in definition.surfaces.iter().zip(frames) {
                        if let Some(height) = height_over(surface, frame, &end) {
                            out.clearance.update(-height, k, l, s);
                        }
                    }
                }
                let local = rotation.transpose() * (end - com);
                for i in 0..3 {
                    let outside = (ends.box_min[i] - local[i]).max(local[i] - ends.box_max[i]);
                    out.kinematic_box.update(outside, k, l, s);
                }
                let lambda = held.stiffness(l);
                let force =
                    (com - start.end_position(l) - held.cmp_offset(l)) * (mass * lambda * lambda);
                total_fz += force.z;
                let Some(surface) = definition.contacts.surface(k, l) else {
                    continue;
                };
                let frame = &frames[surface];
                let f = frame.transpose() * force;
                let eta = frame.transpose() * held.moment(l) * (mass * lambda * lambda);
                out.friction
                    .update(f.xy().norm() - limits.friction * f.z, k, l, s);
                // A centre of pressure needs a positive normal force (the
                // friction figure reports any other).
                if f.z > 0.0 {
                    let cop = [
                        limits_violation(eta.x, ends.cop_y, f.z),
                        limits_violation(-eta.y, ends.cop_x, f.z),
                    ];
                    out.cop.update(cop[0].max(cop[1]) / f.z, k, l, s);
                    out.torsion
                        .update((eta.z.abs() - limits.torsion * f.z) / f.z, k, l, s);
                }
                if let Some(extent) = &definition.surfaces[surface].extent {
                    let relative: Vector3<f64> =
                        at.end_position(l) - definition.surfaces[surface].origin;
                    let local = Vector2::new(
                        frame.column(0).dot(&relative),
                        frame.column(1).dot(&relative),
                    );
                    for i in 0..extent.vertices.len() {
                        let (normal, a) = extent.edge(i);
                        out.extent
                            .update(extent.margin - normal.dot(&(local - a)), k, l, s);
                    }
                }
            }
            out.force_balance
                .update((total_fz / (mass * gravity) - 1.0).abs(), k, 0, s);
        }
    }
    Ok(out)
}

/// Whether sample `j` of `samples` of interval `k` is end `l`'s touchdown:
/// the interval's end, before an interval in contact.
fn touches_down(
    definition: &sbcd_ocp::OcpDefinition,
    k: usize,
    l: usize,
    j: usize,
    samples: usize,
) -> bool {
    j == samples && k + 1 < definition.contacts.len() && definition.contacts.in_contact(k + 1, l)
}

/// The height (m) of `point` above `surface`'s plane, if its projection on
/// the plane lies within the surface's polygon (no margin; anywhere when
/// unbounded). `frame` is the surface's frame.
fn height_over(surface: &Surface, frame: &Matrix3<f64>, point: &Vector3<f64>) -> Option<f64> {
    let relative = point - surface.origin;
    if let Some(extent) = &surface.extent {
        let local = Vector2::new(
            frame.column(0).dot(&relative),
            frame.column(1).dot(&relative),
        );
        let inside = (0..extent.vertices.len()).all(|i| {
            let (normal, a) = extent.edge(i);
            normal.dot(&(local - a)) >= 0.0
        });
        if !inside {
            return None;
        }
    }
    Some(surface.normal.dot(&relative))
}

/// How far `moment` lies outside `[min f_z, max f_z]` (N m; ≤ 0 inside).
fn limits_violation(moment: f64, [min, max]: [f64; 2], fz: f64) -> f64 {
    (min * fz - moment).max(moment - max * fz)
}
