//! References from a contact sequence: a list of phases, each with its
//! duration, the surface each end touches (or none), and optional landing
//! spots, CoM waypoints and base angles, turned into the contact rows,
//! reference states `x_0^ref … x_N^ref` and inputs `u_0^ref … u_{N−1}^ref`
//! of the problem (docs/problem.md, section 7).
//!
//! A phase of `n` intervals is split into `n` equal intervals of
//! `τ^ref = duration / n`, all with the phase's contacts. Per knot:
//!
//! - **ends**: an end in contact keeps its position; an end in the air
//!   moves linearly in time from where it lifted off to where it lands (its
//!   landing spot, given at the end of the phase it lands in; without one it
//!   lands where it lifted off); an end in the air that never lands again
//!   (a hand that does not grasp) keeps its lift-off offset from the CoM,
//!   turned with the base yaw;
//! - **CoM**: a phase's waypoint (at its end knot) where given; else, at knot
//!   `k`, the mean of the support ends (the robot's feet) in contact during
//!   interval `k` (all ends in contact if no foot is), at `com_height`
//!   above their mean height (at a take-off knot, those of the interval that
//!   ends there); at the last knot the mean of all support ends. Knots with
//!   neither (inside a flight) lie between their neighbours: linear in time
//!   across, and on the ballistic parabola of the gravity vertically;
//! - **base**: yaw and pitch waypoints at phase ends, linear in time between
//!   them (zero before the first), `q = R_z(yaw) R_y(pitch)`; end
//!   orientations are the identity;
//! - **velocities** are differences over `τ^ref` (zero at the last knot),
//!   momentum zero, `t^ref` the sum of the durations;
//! - **stiffness**: over the ends in contact, the minimum-norm least-squares
//!   `s` of `Σ s_l (p^ref − p_l^ref − r_l^ref) = g`,
//!   `λ_l^ref = sqrt(max(s_l, 0))`; ends in the air get 0. The CMP offset
//!   reference `r_l^ref` of an end in contact is the robot's, rotated by the
//!   base yaw (zero for the seed's biped), 0 in the air; moments are zero.
//!
//! A [`Cycle`] repeats the phases from one index on, shifted by a stride per
//! repetition: it fills a task longer than its listed phases and gives a
//! receding horizon its reference without end ([`UnboundedReference`]).

use nalgebra::{DMatrix, DVector, UnitQuaternion, Vector3};

use sbcd_model::layout::{Layout, input, point, write_quat, write_vec3};
use sbcd_ocp::ContactSequence;

/// Base angles at a phase's end (rad): `q = R_z(yaw) R_y(pitch)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseAngles {
    /// Rotation about world z (rad).
    pub yaw: f64,
    /// Rotation about the yawed y axis (rad; any value, e.g. −2π for a backflip).
    pub pitch: f64,
}

/// One phase of the contact sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Phase {
    /// Duration (s, > 0).
    pub duration: f64,
    /// Intervals the phase is split into (≥ 1).
    pub intervals: usize,
    /// Surface of each end during the phase (`None`: in the air).
    pub contacts: Vec<Option<usize>>,
    /// Where each end is at the phase's end (`None`: where it was, or, for
    /// an end in the air, where it lands later).
    pub landing: Vec<Option<Vector3<f64>>>,
    /// CoM waypoint at the phase's end (`None`: the rule of the module docs).
    pub com: Option<Vector3<f64>>,
    /// Base angles at the phase's end (`None`: interpolated).
    pub base: Option<BaseAngles>,
}

/// The phases from `from` on repeat without end, each repetition shifted by
/// `stride` (landing spots and CoM waypoints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// First phase of the repeated part.
    pub from: usize,
    /// Displacement per repetition (m).
    pub stride: Vector3<f64>,
}

/// Everything a generator needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSpec {
    /// The listed phases.
    pub phases: Vec<Phase>,
    /// How the phases continue past the list (`None`: they do not).
    pub cycle: Option<Cycle>,
    /// Phases of the finite problem: the listed ones, then the cycle's.
    pub phase_count: usize,
    /// Height of the CoM reference above its support ends (m).
    pub com_height: f64,
    /// End positions at the start (m); their number is the number of ends.
    pub end_positions: Vec<Vector3<f64>>,
    /// Which ends set the CoM reference when in contact (feet, not hands).
    pub support: Vec<bool>,
    /// Reference CMP offset of each end in contact, in the yawed base frame
    /// (m; a quadruped's `−(hip offset)` makes its stance forces vertical).
    pub cmp_offsets: Vec<Vector3<f64>>,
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

/// Why a reference cannot be generated: the field (a path below
/// `reference`), its value and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("reference.{field} = {value}: {reason}")]
pub struct ReferenceError {
    /// Path of the field, e.g. `phases[3].duration`.
    pub field: String,
    /// The value, as written.
    pub value: String,
    /// What is wrong.
    pub reason: String,
}

impl From<ReferenceError> for sbcd_ocp::OcpError {
    /// The same field (below `reference`), value and reason.
    fn from(e: ReferenceError) -> Self {
        Self {
            field: format!("reference.{}", e.field),
            value: e.value,
            reason: e.reason,
        }
    }
}

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> ReferenceError {
    ReferenceError {
        field: field.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// Largest number of intervals a reference may have (the problem's own limit).
pub use sbcd_ocp::MAX_INTERVALS;

/// Shortest phase (s): a millisecond. Far shorter phases make the stiffness
/// fit's differences over `τ^ref` overflow (1e-300 s gives NaN).
pub const MIN_PHASE_DURATION: f64 = 1e-3;
/// Longest phase (s): a hundred seconds. Longer stance phases overflow the
/// closed form's `cosh(λ̄τ)` at the reference's stiffness (300 s gives NaN).
pub const MAX_PHASE_DURATION: f64 = 100.0;

fn check_spec(spec: &ReferenceSpec) -> Result<(), ReferenceError> {
    let n_ends = spec.end_positions.len();
    if n_ends == 0 || n_ends > sbcd_ocp::MAX_ENDS {
        return Err(invalid(
            "ends",
            n_ends,
            format!("the robot needs 1 ..= {} ends", sbcd_ocp::MAX_ENDS),
        ));
    }
    if spec.support.len() != n_ends {
        return Err(invalid(
            "support",
            spec.support.len(),
            format!("must have one entry per end ({n_ends})"),
        ));
    }
    if !(spec.com_height.is_finite() && spec.com_height.abs() < 1e3) {
        return Err(invalid(
            "com_height",
            format!("{:?}", spec.com_height),
            "must be finite and below 1 km",
        ));
    }
    if !(spec.gravity.is_finite() && spec.gravity > 0.0) {
        return Err(invalid(
            "gravity",
            format!("{:?}", spec.gravity),
            "must be positive and finite",
        ));
    }
    for (l, p) in spec.end_positions.iter().enumerate() {
        if !p.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
            return Err(invalid(
                format!("ends[{l}].position"),
                format!("{:?}", p.as_slice()),
                "must be finite and within 1000 km",
            ));
        }
    }
    for (l, r) in spec.cmp_offsets.iter().enumerate() {
        if !r.iter().all(|v| v.is_finite() && v.abs() < 1e3) {
            return Err(invalid(
                format!("ends[{l}].cmp_offset"),
                format!("{:?}", r.as_slice()),
                "must be finite and below 1 km",
            ));
        }
    }
    if spec.phases.is_empty() {
        return Err(invalid("phases", "[]", "at least one phase is needed"));
    }
    let mut intervals = 0usize;
    for (i, phase) in spec.phases.iter().enumerate() {
        let at = |f: &str| format!("phases[{i}].{f}");
        if !(MIN_PHASE_DURATION..=MAX_PHASE_DURATION).contains(&phase.duration) {
            return Err(invalid(
                at("duration"),
                format!("{:?}", phase.duration),
                format!("must be in {MIN_PHASE_DURATION} ..= {MAX_PHASE_DURATION} s"),
            ));
        }
        if phase.intervals == 0 || phase.intervals > MAX_INTERVALS {
            return Err(invalid(
                at("intervals"),
                phase.intervals,
                format!("must be in 1 ..= {MAX_INTERVALS}"),
            ));
        }
        intervals = intervals.saturating_add(phase.intervals);
        if phase.contacts.len() != n_ends {
            return Err(invalid(
                at("contacts"),
                phase.contacts.len(),
                format!("must have one entry per end ({n_ends})"),
            ));
        }
        if phase.landing.len() != n_ends {
            return Err(invalid(
                at("landing"),
                phase.landing.len(),
                format!("must have one entry per end ({n_ends})"),
            ));
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite() && x.abs() < 1e6);
        for (l, p) in phase.landing.iter().enumerate() {
            if let Some(p) = p
                && !finite(p)
            {
                return Err(invalid(
                    format!("phases[{i}].landing[{l}]"),
                    format!("{:?}", p.as_slice()),
                    "must be finite and within 1000 km",
                ));
            }
        }
        if let Some(c) = &phase.com
            && !finite(c)
        {
            return Err(invalid(
                at("com"),
                format!("{:?}", c.as_slice()),
                "must be finite and within 1000 km",
            ));
        }
        if let Some(b) = phase.base
            && !(b.yaw.is_finite()
                && b.pitch.is_finite()
                && b.yaw.abs() < 1e3
                && b.pitch.abs() < 1e3)
        {
            return Err(invalid(
                at("base"),
                format!("yaw {} pitch {}", b.yaw, b.pitch),
                "angles must be finite (rad)",
            ));
        }
    }
    if let Some(cycle) = spec.cycle {
        if cycle.from >= spec.phases.len() {
            return Err(invalid(
                "cycle.from",
                cycle.from,
                format!("must name a listed phase (there are {})", spec.phases.len()),
            ));
        }
        if !cycle.stride.iter().all(|v| v.is_finite() && v.abs() < 1e3) {
            return Err(invalid(
                "cycle.stride",
                format!("{:?}", cycle.stride.as_slice()),
                "must be finite and below 1 km",
            ));
        }
    }
    if spec.phase_count == 0 {
        return Err(invalid("phase_count", 0, "must be at least 1"));
    }
    if spec.phase_count > spec.phases.len() {
        let Some(cycle) = spec.cycle else {
            return Err(invalid(
                "phase_count",
                spec.phase_count,
                format!(
                    "exceeds the {} listed phases and there is no cycle",
                    spec.phases.len()
                ),
            ));
        };
        // The listed phases, then whole repetitions of the cycle, then the
        // first phases of one more.
        let cycle_phases = &spec.phases[cycle.from..];
        let per_cycle: usize = cycle_phases.iter().map(|p| p.intervals).sum();
        let extra = spec.phase_count - spec.phases.len();
        let (repeats, rest) = (extra / cycle_phases.len(), extra % cycle_phases.len());
        let partial: usize = cycle_phases[..rest].iter().map(|p| p.intervals).sum();
        intervals = intervals
            .saturating_add(per_cycle.saturating_mul(repeats))
            .saturating_add(partial);
    } else {
        intervals = spec.phases[..spec.phase_count]
            .iter()
            .map(|p| p.intervals)
            .sum();
    }
    if intervals > MAX_INTERVALS {
        return Err(invalid(
            "phase_count",
            spec.phase_count,
            format!("gives {intervals} intervals, more than {MAX_INTERVALS}"),
        ));
    }
    Ok(())
}

/// The phase at global index `p`: a listed one, or the cycle's repetition
/// with its spots shifted.
fn phase_at(spec: &ReferenceSpec, p: usize) -> (Phase, Vector3<f64>) {
    if p < spec.phases.len() {
        return (spec.phases[p].clone(), Vector3::zeros());
    }
    let cycle = spec.cycle.expect("phases past the list need a cycle");
    let length = spec.phases.len() - cycle.from;
    let offset = p - cycle.from;
    let shift = cycle.stride * (offset / length) as f64;
    let mut phase = spec.phases[cycle.from + offset % length].clone();
    for spot in phase.landing.iter_mut().flatten() {
        *spot += shift;
    }
    if let Some(c) = &mut phase.com {
        *c += shift;
    }
    (phase, shift)
}

/// Per-interval and per-knot quantities of `phase_count` phases.
#[derive(Debug, Clone, PartialEq)]
struct Expansion {
    /// Per interval: contacts, duration.
    contacts: Vec<Vec<Option<usize>>>,
    tau: Vec<f64>,
    /// Per knot: end positions, CoM, base angles, time.
    ends: Vec<Vec<Vector3<f64>>>,
    com: Vec<Vector3<f64>>,
    base: Vec<BaseAngles>,
    time: Vec<f64>,
    /// Per interval and end: the reference CMP offset (world frame).
    cmp: Vec<Vec<Vector3<f64>>>,
    /// First interval of each phase (and the total at the end).
    phase_start: Vec<usize>,
}

impl Expansion {
    fn new(spec: &ReferenceSpec, phase_count: usize, finite: bool) -> Self {
        let n_ends = spec.end_positions.len();
        let mut contacts = Vec::new();
        let mut tau = Vec::new();
        let mut phase_start = Vec::with_capacity(phase_count + 1);
        // Knot index → landing spots, CoM waypoint, base waypoint.
        let mut landing_at: Vec<(usize, usize, Vector3<f64>)> = Vec::new();
        let mut com_at: Vec<(usize, Vector3<f64>)> = Vec::new();
        let mut base_at: Vec<(usize, BaseAngles)> = Vec::new();
        for p in 0..phase_count {
            let (phase, _) = phase_at(spec, p);
            phase_start.push(contacts.len());
            for _ in 0..phase.intervals {
                contacts.push(phase.contacts.clone());
                tau.push(phase.duration / phase.intervals as f64);
            }
            let end_knot = contacts.len();
            for (l, spot) in phase.landing.iter().enumerate() {
                if let Some(s) = spot {
                    landing_at.push((end_knot, l, *s));
                }
            }
            if let Some(c) = phase.com {
                com_at.push((end_knot, c));
            }
            if let Some(b) = phase.base {
                base_at.push((end_knot, b));
            }
        }
        phase_start.push(contacts.len());
        let n = contacts.len();
        let mut time = Vec::with_capacity(n + 1);
        time.push(0.0);
        for k in 0..n {
            time.push(time[k] + tau[k]);
        }
        let (mut ends, free) = end_positions(spec, &contacts, &time, &landing_at);
        let com = com_reference(spec, &contacts, &ends, &time, &com_at, finite);
        let base = base_reference(&time, &base_at);
        carry_free_ends(&mut ends, &free, &com, &base);
        let cmp = (0..n)
            .map(|k| {
                let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), base[k].yaw);
                (0..n_ends)
                    .map(|l| match contacts[k][l] {
                        Some(_) => yaw * spec.cmp_offsets[l],
                        None => Vector3::zeros(),
                    })
                    .collect()
            })
            .collect();
        Self {
            contacts,
            tau,
            ends,
            com,
            base,
            time,
            cmp,
            phase_start,
        }
    }

    fn horizon(&self) -> usize {
        self.contacts.len()
    }

    /// The reference state of knot `k` (velocity toward knot `k + 1`, zero at the last).
    fn write_state(&self, k: usize, shift: &Vector3<f64>, time_shift: f64, x: &mut [f64]) {
        let n = self.horizon();
        let velocity = if k < n {
            (self.com[k + 1] - self.com[k]) / self.tau[k]
        } else {
            Vector3::zeros()
        };
        x.fill(0.0);
        write_vec3(x, point::COM, &(self.com[k] + shift));
        write_quat(x, point::BASE, &base_quaternion(self.base[k]));
        write_vec3(x, point::COM_VELOCITY, &velocity);
        x[point::TIME] = self.time[k] + time_shift;
        let layout = Layout::new(self.ends[k].len());
        for (l, p) in self.ends[k].iter().enumerate() {
            let at = layout.point_end(l);
            write_vec3(x, at + point::END_POSITION, &(p + shift));
            write_quat(x, at + point::END_ORIENTATION, &UnitQuaternion::identity());
        }
    }

    /// The reference input of interval `k`.
    fn write_input(&self, k: usize, gravity: f64, u: &mut [f64]) {
        let n_ends = self.ends[k].len();
        let layout = Layout::new(n_ends);
        let tau = self.tau[k];
        u.fill(0.0);
        u[input::DURATION] = tau;
        let in_contact: Vec<bool> = self.contacts[k].iter().map(Option::is_some).collect();
        let anchors: Vec<Vector3<f64>> = (0..n_ends)
            .map(|l| self.ends[k][l] + self.cmp[k][l])
            .collect();
        let stiffness = stiffness_reference(&self.com[k], &anchors, &in_contact, gravity);
        for l in 0..n_ends {
            let at = layout.input_end(l);
            let velocity = (self.ends[k + 1][l] - self.ends[k][l]) / tau;
            write_vec3(u, at + input::VELOCITY, &velocity);
            u[at + input::STIFFNESS] = stiffness[l];
            write_vec3(u, at + input::CMP_OFFSET, &self.cmp[k][l]);
        }
    }
}

/// `R_z(yaw) R_y(pitch)`.
fn base_quaternion(b: BaseAngles) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), b.yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), b.pitch)
}

/// Per knot and end: the lift-off knot of an end in the air with nowhere to land.
type FreeEnds = Vec<Vec<Option<usize>>>;

/// End positions at every knot: held in contact, linear in time through the
/// air to a landing spot. An end in the air with nowhere to land (a hand
/// that never grasps, or the end of the horizon) is marked free: it keeps
/// its lift-off offset from the CoM ([`carry_free_ends`]).
fn end_positions(
    spec: &ReferenceSpec,
    contacts: &[Vec<Option<usize>>],
    time: &[f64],
    landing_at: &[(usize, usize, Vector3<f64>)],
) -> (Vec<Vec<Vector3<f64>>>, FreeEnds) {
    let n = contacts.len();
    let n_ends = spec.end_positions.len();
    let mut ends = vec![spec.end_positions.clone(); n + 1];
    // free[j][l]: the lift-off knot of a free end at knot j.
    let mut free = vec![vec![None; n_ends]; n + 1];
    for l in 0..n_ends {
        let landing = |knot: usize| {
            landing_at
                .iter()
                .rev()
                .find(|(k, e, _)| *k == knot && *e == l)
                .map(|(_, _, p)| *p)
        };
        let mut k = 0;
        while k < n {
            let from = ends[k][l];
            if contacts[k][l].is_some() {
                ends[k + 1][l] = landing(k + 1).unwrap_or(from);
                k += 1;
                continue;
            }
            // An airborne run of intervals k .. m, landing at knot m.
            let mut m = k + 1;
            while m < n && contacts[m][l].is_none() && landing(m).is_none() {
                m += 1;
            }
            match landing(m) {
                Some(to) => {
                    let span = time[m] - time[k];
                    for j in k + 1..=m {
                        let s = (time[j] - time[k]) / span;
                        ends[j][l] = from + (to - from) * s;
                    }
                }
                None if m == n || contacts[m][l].is_none() => {
                    for row in &mut free[k + 1..=m] {
                        row[l] = Some(k);
                    }
                }
                None => {
                    for row in &mut ends[k + 1..=m] {
                        row[l] = from;
                    }
                }
            }
            k = m;
        }
    }
    (ends, free)
}

/// Moves each free end with the CoM and the base yaw: at knot `j` it keeps
/// the offset it had from the CoM at its lift-off knot, turned by the yaw
/// since.
fn carry_free_ends(
    ends: &mut [Vec<Vector3<f64>>],
    free: &[Vec<Option<usize>>],
    com: &[Vector3<f64>],
    base: &[BaseAngles],
) {
    for j in 0..ends.len() {
        for l in 0..ends[j].len() {
            if let Some(k) = free[j][l] {
                let turn =
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), base[j].yaw - base[k].yaw);
                ends[j][l] = com[j] + turn * (ends[k][l] - com[k]);
            }
        }
    }
}

/// CoM reference at every knot (see the module docs).
fn com_reference(
    spec: &ReferenceSpec,
    contacts: &[Vec<Option<usize>>],
    ends: &[Vec<Vector3<f64>>],
    time: &[f64],
    com_at: &[(usize, Vector3<f64>)],
    finite: bool,
) -> Vec<Vector3<f64>> {
    let n = contacts.len();
    let n_ends = spec.end_positions.len();
    let over = |knot: usize, chosen: &[usize]| -> Vector3<f64> {
        let mean =
            chosen.iter().map(|&l| ends[knot][l]).sum::<Vector3<f64>>() / chosen.len() as f64;
        Vector3::new(mean.x, mean.y, mean.z + spec.com_height)
    };
    let mut defined: Vec<Option<Vector3<f64>>> = (0..=n)
        .map(|k| {
            if let Some((_, c)) = com_at.iter().rev().find(|(j, _)| *j == k) {
                return Some(*c);
            }
            if k == n && finite {
                let support: Vec<usize> = (0..n_ends).filter(|&l| spec.support[l]).collect();
                let chosen = if support.is_empty() {
                    (0..n_ends).collect()
                } else {
                    support
                };
                return Some(over(k, &chosen));
            }
            if k == n {
                return None;
            }
            // A take-off knot (interval k in the air) stands on the ends of the
            // interval that ends there.
            let stance = if contacts[k].iter().any(Option::is_some) || k == 0 {
                k
            } else {
                k - 1
            };
            let touching: Vec<usize> = (0..n_ends)
                .filter(|&l| contacts[stance][l].is_some())
                .collect();
            let feet: Vec<usize> = touching
                .iter()
                .copied()
                .filter(|&l| spec.support[l])
                .collect();
            let chosen = if feet.is_empty() { touching } else { feet };
            (!chosen.is_empty()).then(|| over(k, &chosen))
        })
        .collect();
    // Knot 0 always has a value: its own rule or, in the air, its ends' mean.
    if defined[0].is_none() {
        defined[0] = Some(over(0, &(0..n_ends).collect::<Vec<_>>()));
    }
    let mut com = Vec::with_capacity(n + 1);
    for k in 0..=n {
        if let Some(c) = defined[k] {
            com.push(c);
            continue;
        }
        let a = (0..k)
            .rev()
            .find(|&j| defined[j].is_some())
            .expect("knot 0 is defined");
        let b = (k + 1..=n).find(|&j| defined[j].is_some());
        let ca = defined[a].expect("defined");
        let Some(b) = b else {
            com.push(ca);
            continue;
        };
        let cb = defined[b].expect("defined");
        let (t, ta, tb) = (time[k], time[a], time[b]);
        let s = (t - ta) / (tb - ta);
        let mut c = ca + (cb - ca) * s;
        c.z += 0.5 * spec.gravity * (t - ta) * (tb - t);
        com.push(c);
    }
    com
}

/// Base angles at every knot: waypoints, linear in time between them.
fn base_reference(time: &[f64], base_at: &[(usize, BaseAngles)]) -> Vec<BaseAngles> {
    let mut anchors: Vec<(usize, BaseAngles)> = vec![(0, BaseAngles::default())];
    for &(k, b) in base_at {
        if k == 0 {
            anchors[0].1 = b;
        } else {
            anchors.push((k, b));
        }
    }
    (0..time.len())
        .map(|k| {
            let before = anchors
                .iter()
                .rev()
                .find(|(j, _)| *j <= k)
                .expect("knot 0 anchors");
            match anchors.iter().find(|(j, _)| *j > k) {
                None => before.1,
                Some(after) => {
                    let s = (time[k] - time[before.0]) / (time[after.0] - time[before.0]);
                    BaseAngles {
                        yaw: before.1.yaw + (after.1.yaw - before.1.yaw) * s,
                        pitch: before.1.pitch + (after.1.pitch - before.1.pitch) * s,
                    }
                }
            }
        })
        .collect()
}

/// Least-squares stiffness reference of the ends in contact, each pulling
/// from its anchor `p_l + r_l`.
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
    // Minimum-norm least squares via the SVD (overdetermined for one or two
    // ends, possibly rank deficient for coplanar ones).
    let svd = m.svd(true, true);
    let s = svd
        .solve(&g, 1e-12)
        .unwrap_or_else(|_| DVector::zeros(stance.len()));
    for (j, &l) in stance.iter().enumerate() {
        stiffness[l] = if s[j].is_finite() {
            s[j].max(0.0).sqrt()
        } else {
            0.0
        };
    }
    stiffness
}

/// Generates the reference of `spec`'s `phase_count` phases.
pub fn generate(spec: &ReferenceSpec) -> Result<Reference, ReferenceError> {
    check_spec(spec)?;
    let e = Expansion::new(spec, spec.phase_count, true);
    let layout = Layout::new(spec.end_positions.len());
    let n = e.horizon();
    let states = (0..=n)
        .map(|k| {
            let mut x = DVector::zeros(layout.nx());
            e.write_state(k, &Vector3::zeros(), 0.0, x.as_mut_slice());
            x
        })
        .collect();
    let inputs = (0..n)
        .map(|k| {
            let mut u = DVector::zeros(layout.nu());
            e.write_input(k, spec.gravity, u.as_mut_slice());
            u
        })
        .collect();
    Ok(Reference {
        contacts: ContactSequence {
            rows: e.contacts.clone(),
        },
        states,
        inputs,
    })
}

/// A reference without an end, for a receding horizon: the contact row,
/// reference state and input of any global interval or knot `j ≥ 0`, so a
/// planner can slide its window forward for ever.
///
/// It follows the rules of [`generate`] at every knot, except that there is
/// no last knot: knot `j`'s CoM follows interval `j`'s contacts and its
/// velocity points to knot `j + 1` (where [`generate`] ends a task at rest
/// over its support ends). It needs a [`Cycle`]. The listed phases and three
/// repetitions of the cycle are expanded once; a later index maps onto the
/// middle repetition, shifted by the stride, so every query is `O(1)` and
/// allocation-free.
#[derive(Debug, Clone, PartialEq)]
pub struct UnboundedReference {
    expansion: Expansion,
    stride: Vector3<f64>,
    /// First interval of the middle repetition, and intervals per repetition.
    middle: usize,
    period: usize,
    /// Duration of one repetition (s).
    period_time: f64,
    /// Reference inputs of the expansion's intervals (stiffness solved once).
    inputs: Vec<DVector<f64>>,
    gravity: f64,
    com_height: f64,
}

impl UnboundedReference {
    /// The reference without end of `spec` (its `phase_count` is ignored).
    pub fn new(spec: &ReferenceSpec) -> Result<Self, ReferenceError> {
        let mut checked = spec.clone();
        checked.phase_count = spec.phases.len();
        check_spec(&checked)?;
        let Some(cycle) = spec.cycle else {
            return Err(invalid(
                "cycle",
                "none",
                "a reference without end needs a cycle",
            ));
        };
        let length = spec.phases.len() - cycle.from;
        let expansion = Expansion::new(spec, cycle.from + 3 * length, false);
        let middle = expansion.phase_start[cycle.from + length];
        let period = expansion.phase_start[cycle.from + 2 * length] - middle;
        let period_time = expansion.time[middle + period] - expansion.time[middle];
        // The cycle must close: its ends return shifted by the stride.
        let first = expansion.phase_start[cycle.from];
        for (l, (a, b)) in expansion.ends[first]
            .iter()
            .zip(&expansion.ends[first + period])
            .enumerate()
        {
            if (b - a - cycle.stride).norm() > 1e-9 {
                return Err(invalid(
                    "cycle.stride",
                    format!("{:?}", cycle.stride.as_slice()),
                    format!(
                        "end {l} moves by {:?} over one cycle, not by the stride",
                        (b - a).as_slice()
                    ),
                ));
            }
        }
        let layout = Layout::new(spec.end_positions.len());
        let inputs = (0..expansion.horizon())
            .map(|k| {
                let mut u = DVector::zeros(layout.nu());
                expansion.write_input(k, spec.gravity, u.as_mut_slice());
                u
            })
            .collect();
        Ok(Self {
            expansion,
            stride: cycle.stride,
            middle,
            period,
            period_time,
            inputs,
            gravity: spec.gravity,
            com_height: spec.com_height,
        })
    }

    /// Maps a global index onto the expansion: (index, repetitions added).
    fn map(&self, j: usize) -> (usize, usize) {
        let end = self.middle + self.period;
        if j < end {
            return (j, 0);
        }
        let repetitions = (j - self.middle) / self.period;
        (j - repetitions * self.period, repetitions)
    }

    /// Number of ends.
    pub fn n_ends(&self) -> usize {
        self.expansion.ends[0].len()
    }

    /// The flat layout of the states and inputs it writes.
    pub fn layout(&self) -> Layout {
        Layout::new(self.n_ends())
    }

    /// Intervals after which the contact pattern repeats (one cycle):
    /// interval `j + period` is interval `j` moved along by the stride.
    pub fn period(&self) -> usize {
        self.period
    }

    /// Height of the CoM reference above its support ends (m).
    pub fn com_height(&self) -> f64 {
        self.com_height
    }

    /// Gravity's magnitude the stiffness reference balances (m/s²).
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// Surface of end `end` during global interval `interval` (`None`: in the air).
    pub fn surface(&self, interval: usize, end: usize) -> Option<usize> {
        let (k, _) = self.map(interval);
        self.expansion.contacts[k][end]
    }

    /// Writes the contact row of global interval `interval` (one entry per end).
    pub fn write_contacts(&self, interval: usize, row: &mut [Option<usize>]) {
        for (end, entry) in row.iter_mut().enumerate() {
            *entry = self.surface(interval, end);
        }
    }

    /// Position of end `end` at global knot `knot` (m).
    pub fn end_position(&self, knot: usize, end: usize) -> Vector3<f64> {
        let (k, r) = self.map(knot);
        self.expansion.ends[k][end] + self.stride * r as f64
    }

    /// CoM reference at global knot `knot` (m).
    pub fn com(&self, knot: usize) -> Vector3<f64> {
        let (k, r) = self.map(knot);
        self.expansion.com[k] + self.stride * r as f64
    }

    /// Writes the reference state of global knot `knot` into `x` (length `nx`).
    pub fn write_state(&self, knot: usize, x: &mut [f64]) {
        let (k, r) = self.map(knot);
        let shift = self.stride * r as f64;
        self.expansion
            .write_state(k, &shift, self.period_time * r as f64, x);
    }

    /// Writes the reference input of global interval `interval` into `u`
    /// (length `nu`).
    pub fn write_input(&self, interval: usize, u: &mut [f64]) {
        let (k, _) = self.map(interval);
        u.copy_from_slice(self.inputs[k].as_slice());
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
