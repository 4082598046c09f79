//! Tasks: a robot, the OCP's parameters and a reference generator, turned
//! into an instantiated problem ([`OcpDefinition`]).
//!
//! Files: a task (`sbcd-task/2`) names its robot file (`sbcd-robot/1`) by a
//! path relative to the task file. The seed's robot and tasks
//! (docs/problem.md, section 7) are also available in code: [`RobotFile::seed_biped`],
//! [`Task::seed_still`], [`Task::seed_walk`].

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::bounded;
use crate::files::{
    BarrierJson, FileError, FormatVersion, LimitsJson, ModelJson, RobotJson, SurfaceJson,
    WeightsJson, parse_json, read_text,
};
use sbcd_model::layout::Layout;
use sbcd_ocp::{EndLimits, OcpDefinition, OcpError};
use sbcd_reference::{
    BaseAngles, Cycle, Phase, ReferenceError, ReferenceSpec, UnboundedReference, generate,
};

/// The `format` tag of a task file this program writes.
pub const TASK_FORMAT: &str = "sbcd-task/2";
/// The task-file tag of format version 1, still read (weights squared,
/// fixed barrier; see [`FormatVersion`]).
pub const TASK_FORMAT_V1: &str = "sbcd-task/1";
/// The `format` tag of a robot file.
pub const ROBOT_FORMAT: &str = "sbcd-robot/1";

/// One end of a robot file: its limits and its nominal position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotEndJson {
    /// Name.
    pub name: String,
    /// Nominal (initial) position, world frame (m).
    pub position: [f64; 3],
    /// Kinematic box lower corner (base frame, relative to the CoM, m).
    pub box_min: [f64; 3],
    /// Kinematic box upper corner (m).
    pub box_max: [f64; 3],
    /// Sole CoP range fore/aft `[min, max]` (m).
    pub cop_x: [f64; 2],
    /// Sole CoP range lateral `[min, max]` (m).
    pub cop_y: [f64; 2],
    /// Whether the end supports the CoM reference when in contact (a foot;
    /// `false` for a hand).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub support: bool,
    /// Reference CMP offset when in contact, in the yawed base frame (m;
    /// e.g. minus a quadruped's hip offset, for vertical stance forces).
    #[serde(default, skip_serializing_if = "is_origin")]
    pub cmp_offset: [f64; 3],
}

fn is_origin(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.abs() <= 0.0)
}

fn yes() -> bool {
    true
}

fn is_true(v: &bool) -> bool {
    *v
}

impl RobotEndJson {
    /// The end's limits.
    pub fn limits(&self) -> EndLimits {
        EndLimits {
            name: self.name.clone(),
            box_min: self.box_min.into(),
            box_max: self.box_max.into(),
            cop_x: self.cop_x,
            cop_y: self.cop_y,
        }
    }
}

/// A robot file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    /// Always [`ROBOT_FORMAT`].
    pub format: String,
    /// The robot's name.
    pub name: String,
    /// Mass (kg).
    pub mass: f64,
    /// Body-frame inertia, rows (kg m²).
    pub inertia: [[f64; 3]; 3],
    /// Body-frame momentum offset `L̂` (kg m²/s).
    #[serde(default)]
    pub momentum_offset: [f64; 3],
    /// Gravity's magnitude (m/s²).
    pub gravity: f64,
    /// Ends, in the order of the state.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_ENDS }>")]
    pub ends: Vec<RobotEndJson>,
}

/// One phase of a task's contact sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseJson {
    /// Duration (s).
    pub duration: f64,
    /// Intervals the phase is split into.
    #[serde(default = "one")]
    pub intervals: usize,
    /// Surface index of each end during the phase, or `null` (in the air).
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_ENDS }>")]
    pub contacts: Vec<Option<usize>>,
    /// Where each end is at the phase's end, or `null` (absent: every `null`).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "bounded::option_vec::<_, _, { bounded::MAX_ENDS }>"
    )]
    pub landing: Option<Vec<Option<[f64; 3]>>>,
    /// CoM waypoint at the phase's end (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com: Option<[f64; 3]>,
    /// Base angles at the phase's end (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<BaseJson>,
}

fn one() -> usize {
    1
}

/// Base angles in a task file (rad): `q = R_z(yaw) R_y(pitch)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseJson {
    /// Rotation about world z.
    #[serde(default)]
    pub yaw: f64,
    /// Rotation about the yawed y axis.
    #[serde(default)]
    pub pitch: f64,
}

/// How a task's phases repeat past its list.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleJson {
    /// First phase of the repeated part.
    pub from: usize,
    /// Displacement per repetition (m).
    pub stride: [f64; 3],
}

/// A task's reference: its contact sequence as phases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceJson {
    /// Height of the CoM reference above its support ends (m).
    pub com_height: f64,
    /// The phases.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_KNOTS }>")]
    pub phases: Vec<PhaseJson>,
    /// How the phases continue past the list (a task longer than its list,
    /// and a receding horizon's reference without end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle: Option<CycleJson>,
    /// Phases of the task (absent: the listed ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase_count: Option<usize>,
    /// How the task ends: `"moving"` (the default) or `"rest"` (standing).
    #[serde(default, skip_serializing_if = "TaskEnd::is_moving")]
    pub end: TaskEnd,
}

/// How a task ends (`reference.end`, docs/problem.md, section 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskEnd {
    /// The plan may end moving (a gait cut off mid-stride).
    #[default]
    Moving,
    /// The plan ends at rest at its reference end: the terminal weights of
    /// the CoM velocity and the angular momentum are raised to at least
    /// [`REST_VELOCITY_WEIGHT`] and [`REST_MOMENTUM_WEIGHT`].
    Rest,
}

impl TaskEnd {
    fn is_moving(&self) -> bool {
        *self == Self::Moving
    }
}

/// The least terminal weight of each CoM velocity component of a task that
/// ends at rest (cost `½ w v²`: 0.2 at 0.02 m/s). Chosen by measurement:
/// every shipped scene that ends standing then ends within 3 mm/s of rest,
/// and 100 leaves the stairs at 0.021 m/s (docs/problem.md, section 7).
pub const REST_VELOCITY_WEIGHT: f64 = 1000.0;
/// The least terminal weight of each angular momentum component of a task
/// that ends at rest.
pub const REST_MOMENTUM_WEIGHT: f64 = 100.0;

/// Raises the terminal CoM velocity and angular momentum weights to the
/// rest weights.
fn weigh_rest(weights: &mut sbcd_ocp::Weights) {
    use sbcd_model::layout::tangent;
    let w = &mut weights.terminal_state;
    for i in 0..3 {
        let v = &mut w[tangent::COM_VELOCITY + i];
        *v = v.max(REST_VELOCITY_WEIGHT);
        let l = &mut w[tangent::ANGULAR_MOMENTUM + i];
        *l = l.max(REST_MOMENTUM_WEIGHT);
    }
}

/// A task file (or a task built in code).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// Always [`TASK_FORMAT`].
    pub format: String,
    /// The task's name.
    pub name: String,
    /// Path of the robot file, relative to the task file.
    pub robot: String,
    /// Model parameters.
    #[serde(default)]
    pub model: ModelJson,
    /// Contact surfaces.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_SURFACES }>")]
    pub surfaces: Vec<SurfaceJson>,
    /// Limits.
    pub limits: LimitsJson,
    /// Barrier parameters.
    pub barrier: BarrierJson,
    /// `w_c`.
    pub complementarity_weight: f64,
    /// Tracking weights.
    pub weights: WeightsJson,
    /// The reference generator.
    pub reference: ReferenceJson,
}

/// A task that cannot be turned into a problem or a reference.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    /// A field of the task is out of range.
    #[error(transparent)]
    Invalid(#[from] OcpError),
    /// The reference generator rejected the gait.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
}

/// Whether a JSON text is a task file (else it should be a problem file).
pub fn is_task(text: &str) -> bool {
    #[derive(Deserialize)]
    struct Format {
        format: Option<String>,
    }
    serde_json::from_str::<Format>(text)
        .ok()
        .and_then(|f| f.format)
        .is_some_and(|f| f == TASK_FORMAT || f == TASK_FORMAT_V1)
}

impl RobotFile {
    /// Mass, inertia, momentum offset and gravity.
    pub fn robot_json(&self) -> RobotJson {
        RobotJson {
            mass: self.mass,
            inertia: self.inertia,
            momentum_offset: self.momentum_offset,
            gravity: self.gravity,
        }
    }

    /// Reads and checks a robot file ([`RobotFile::validate`]); errors name
    /// the robot file and its fields.
    pub fn load(file: &Path) -> Result<Self, FileError> {
        let robot: RobotFile = parse_json(file, &read_text(file)?)?;
        robot.validate().map_err(|e| FileError::invalid(file, e))?;
        Ok(robot)
    }

    /// Checks the robot with the fields' names of its file: the format tag,
    /// mass, inertia, momentum offset and gravity (the model's rules), and
    /// the ends (1 ..= 16, each its own name, positions within 1000 km,
    /// CMP offsets within 1 km, boxes and CoP ranges as a problem's).
    pub fn validate(&self) -> Result<(), OcpError> {
        let bad = |field: String, value: String, reason: String| OcpError {
            field,
            value,
            reason,
        };
        if self.format != ROBOT_FORMAT {
            return Err(bad(
                "format".into(),
                format!("{:?}", self.format),
                format!("expected {ROBOT_FORMAT:?}"),
            ));
        }
        self.robot_json().to_robot().validate().map_err(|e| {
            let mut e = OcpError::from(e);
            e.field = e.field.trim_start_matches("robot.").to_owned();
            e
        })?;
        if self.ends.is_empty() || self.ends.len() > sbcd_ocp::MAX_ENDS {
            return Err(bad(
                "ends".into(),
                format!("{} ends", self.ends.len()),
                format!("a robot needs 1 ..= {} ends", sbcd_ocp::MAX_ENDS),
            ));
        }
        for (l, e) in self.ends.iter().enumerate() {
            let within = |v: &[f64; 3], bound: f64| v.iter().all(|x| x.abs() <= bound);
            if !within(&e.position, sbcd_ocp::bounds::POSITION) {
                return Err(bad(
                    format!("ends[{l}].position"),
                    format!("{:?}", e.position),
                    "must be finite and within 1000 km".into(),
                ));
            }
            if !within(&e.cmp_offset, sbcd_ocp::bounds::LOCAL_LENGTH) {
                return Err(bad(
                    format!("ends[{l}].cmp_offset"),
                    format!("{:?}", e.cmp_offset),
                    "must be finite and within 1 km".into(),
                ));
            }
        }
        let limits: Vec<EndLimits> = self.ends.iter().map(RobotEndJson::limits).collect();
        sbcd_ocp::validate_ends(&limits)
    }

    /// The seed's biped (docs/problem.md, section 7): 10 kg, I = diag(0.25, 0.25, 0.15),
    /// right foot at (0, −0.14, 0), left foot at (0, 0.14, 0).
    pub fn seed_biped() -> Self {
        let foot = |name: &str, y: f64, y_box: [f64; 2]| RobotEndJson {
            name: name.into(),
            position: [0.0, y, 0.0],
            box_min: [-0.4, y_box[0], -0.9],
            box_max: [0.4, y_box[1], -0.5],
            cop_x: [-0.1, 0.1],
            cop_y: [-0.05, 0.05],
            support: true,
            cmp_offset: [0.0; 3],
        };
        Self {
            format: ROBOT_FORMAT.into(),
            name: "seed-biped".into(),
            mass: 10.0,
            inertia: [[0.25, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 0.15]],
            momentum_offset: [0.0; 3],
            gravity: 9.81,
            ends: vec![
                foot("right_foot", -0.14, [-0.35, 0.05]),
                foot("left_foot", 0.14, [-0.05, 0.35]),
            ],
        }
    }
}

/// The shipped still task (`data/tasks/still.json`), embedded.
const STILL_JSON: &str = include_str!("../../../data/tasks/still.json");
/// The shipped walk task (`data/tasks/walk.json`), embedded.
const WALK_JSON: &str = include_str!("../../../data/tasks/walk.json");

/// A version-1 task file: its reference was a named gait.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskV1 {
    format: String,
    name: String,
    robot: String,
    #[serde(default)]
    model: ModelJson,
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_SURFACES }>")]
    surfaces: Vec<SurfaceJson>,
    limits: LimitsJson,
    barrier: BarrierJson,
    complementarity_weight: f64,
    weights: WeightsJson,
    reference: GaitJson,
}

/// Version 1's reference: `still` (every end on one surface) or `walk`
/// (two ends: double support, right stance, double support, left stance;
/// each swing lands `step_length` ahead of the stance foot).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct GaitJson {
    gait: String,
    #[serde(default)]
    intervals: Option<usize>,
    #[serde(default)]
    steps: Option<usize>,
    #[serde(default)]
    step_length: Option<f64>,
    phase_duration: f64,
    com_height: f64,
    #[serde(default)]
    surface: usize,
}

impl GaitJson {
    /// Checks the fields version 1 had, by their names in it, before any
    /// phase is listed: the steps (their phases are listed one by one)
    /// and intervals within the interval limit, the duration within the
    /// generator's, the surface one of the task's.
    fn validate(&self, surfaces: usize) -> Result<(), OcpError> {
        let bad = |field: &str, value: String, reason: String| OcpError {
            field: format!("reference.{field}"),
            value,
            reason,
        };
        let max = sbcd_ocp::MAX_INTERVALS;
        if let Some(n) = self.intervals
            && !(1..=max).contains(&n)
        {
            return Err(bad(
                "intervals",
                n.to_string(),
                format!("must be in 1 ..= {max}"),
            ));
        }
        if let Some(n) = self.steps
            && !(1..=max / 2).contains(&n)
        {
            let reason = format!(
                "must be in 1 ..= {} (2 intervals a step, at most {max})",
                max / 2
            );
            return Err(bad("steps", n.to_string(), reason));
        }
        if let Some(d) = self.step_length
            && !(d.is_finite() && d.abs() < 1e3)
        {
            return Err(bad(
                "step_length",
                d.to_string(),
                "must be finite and below 1 km".into(),
            ));
        }
        let (min, max) = (
            sbcd_reference::MIN_PHASE_DURATION,
            sbcd_reference::MAX_PHASE_DURATION,
        );
        if !(min..=max).contains(&self.phase_duration) {
            let value = format!("{:?}", self.phase_duration);
            return Err(bad(
                "phase_duration",
                value,
                format!("must be in {min} ..= {max} s"),
            ));
        }
        if self.surface >= surfaces {
            let reason = format!("unknown surface (there are {surfaces})");
            return Err(bad("surface", self.surface.to_string(), reason));
        }
        Ok(())
    }

    /// The phases version 1's generator described, for `robot`.
    fn to_reference(&self, robot: &RobotFile) -> Result<ReferenceJson, OcpError> {
        let missing = |field: &str| OcpError {
            field: format!("reference.{field}"),
            value: "missing".into(),
            reason: format!("required for gait {:?}", self.gait),
        };
        let n_ends = robot.ends.len();
        let on = Some(self.surface);
        let phase =
            |contacts: Vec<Option<usize>>, landing: Option<Vec<Option<[f64; 3]>>>| PhaseJson {
                duration: self.phase_duration,
                intervals: 1,
                contacts,
                landing,
                com: None,
                base: None,
            };
        match self.gait.as_str() {
            "still" => Ok(ReferenceJson {
                com_height: self.com_height,
                phases: vec![phase(vec![on; n_ends], None)],
                cycle: Some(CycleJson {
                    from: 0,
                    stride: [0.0; 3],
                }),
                phase_count: Some(self.intervals.ok_or_else(|| missing("intervals"))?),
                end: TaskEnd::Moving,
            }),
            "walk" => {
                let steps = self.steps.ok_or_else(|| missing("steps"))?;
                let d = self.step_length.ok_or_else(|| missing("step_length"))?;
                if n_ends != 2 {
                    return Err(OcpError {
                        field: "reference.gait".into(),
                        value: "\"walk\"".into(),
                        reason: format!(
                            "needs exactly 2 ends (right, left), the robot has {n_ends}"
                        ),
                    });
                }
                // Every phase listed, the landing spots accumulated as version 1
                // did (each swing lands d ahead of the other foot), so that its
                // problems come back to the last bit; the cycle continues them.
                let (mut feet, mut phases) =
                    ([robot.ends[0].position, robot.ends[1].position], Vec::new());
                // Whole gait periods (4 phases) after the first two phases, at
                // least one, so that the last period can be the cycle.
                let listed = 2 + 4 * (2 * steps).saturating_sub(2).div_ceil(4).max(1);
                for k in 0..listed {
                    let landing = match k % 4 {
                        1 => {
                            feet[1][0] = feet[0][0] + d;
                            Some(vec![None, Some(feet[1])])
                        }
                        3 => {
                            feet[0][0] = feet[1][0] + d;
                            Some(vec![Some(feet[0]), None])
                        }
                        _ => None,
                    };
                    let contacts = match k % 4 {
                        1 => vec![on, None],
                        3 => vec![None, on],
                        _ => vec![on, on],
                    };
                    phases.push(phase(contacts, landing));
                }
                Ok(ReferenceJson {
                    com_height: self.com_height,
                    phases,
                    cycle: Some(CycleJson {
                        from: listed - 4,
                        stride: [2.0 * d, 0.0, 0.0],
                    }),
                    phase_count: Some(2 * steps),
                    end: TaskEnd::Moving,
                })
            }
            other => Err(OcpError {
                field: "reference.gait".into(),
                value: format!("{other:?}"),
                reason: "expected \"still\" or \"walk\"".into(),
            }),
        }
    }
}

impl TaskV1 {
    /// The version-2 task of the problem this file defined: weights squared
    /// (they multiplied the error), the fixed barrier, the gait as phases.
    fn upgrade(self, robot: &RobotFile) -> Result<Task, OcpError> {
        let barrier = self.barrier.to_params(FormatVersion::V1)?;
        self.reference.validate(self.surfaces.len())?;
        Ok(Task {
            format: TASK_FORMAT.into(),
            name: self.name,
            robot: self.robot,
            model: ModelJson {
                rotation_scheme: Some(
                    self.model
                        .to_params(FormatVersion::V1)?
                        .rotation_scheme
                        .into(),
                ),
                ..self.model
            },
            surfaces: self.surfaces,
            limits: self.limits,
            barrier: BarrierJson::from_params(&barrier),
            complementarity_weight: self.complementarity_weight,
            weights: self.weights.squared(),
            reference: self.reference.to_reference(robot)?,
        })
    }
}

impl Task {
    /// The seed's still task: 4 intervals on both feet (the shipped
    /// `data/tasks/still.json`).
    pub fn seed_still() -> Self {
        serde_json::from_str(STILL_JSON).expect("the shipped still task parses")
    }

    /// The seed's walk with `steps` swings (`N = 2 × steps`; the shipped
    /// `data/tasks/walk.json` has 12).
    pub fn seed_walk(steps: usize) -> Self {
        let mut task: Self = serde_json::from_str(WALK_JSON).expect("the shipped walk task parses");
        task.reference.phase_count = Some(2 * steps);
        task
    }

    /// Reads a task file and the robot file it names.
    /// A version-1 file is read as the version-2 task of the problem it
    /// defined (see [`FormatVersion`]).
    pub fn load(file: &Path) -> Result<(Self, RobotFile), FileError> {
        Self::parse(file, &read_text(file)?)
    }

    /// [`Task::load`] of a task file's text, already read from `file`.
    pub fn parse(file: &Path, text: &str) -> Result<(Self, RobotFile), FileError> {
        match crate::files::sniff_format(text).as_deref() {
            Some(TASK_FORMAT_V1) => {
                let old: TaskV1 = parse_json(file, text)?;
                let robot = RobotFile::load(&robot_path(file, &old.robot))?;
                let task = old
                    .upgrade(&robot)
                    .map_err(|e| FileError::invalid(file, e))?;
                Ok((task, robot))
            }
            _ => {
                let task: Task = parse_json(file, text)?;
                task.version().map_err(|e| FileError::invalid(file, e))?;
                let robot = RobotFile::load(&task.robot_path(file))?;
                Ok((task, robot))
            }
        }
    }

    /// The robot file's path, resolved against the task file's folder.
    pub fn robot_path(&self, task_file: &Path) -> PathBuf {
        robot_path(task_file, &self.robot)
    }

    /// The format version of this task: always 2 in memory (a version-1
    /// file is upgraded when it is loaded).
    pub fn version(&self) -> Result<FormatVersion, OcpError> {
        match self.format.as_str() {
            TASK_FORMAT => Ok(FormatVersion::V2),
            other => Err(OcpError {
                field: "format".into(),
                value: format!("{other:?}"),
                reason: format!(
                    "expected {TASK_FORMAT:?} ({TASK_FORMAT_V1:?} files are upgraded by Task::load)"
                ),
            }),
        }
    }

    /// The reference generator's description for `robot` (surface indices
    /// and per-end lists checked here, values by the generator).
    pub fn reference_spec(&self, robot: &RobotFile) -> Result<ReferenceSpec, OcpError> {
        let r = &self.reference;
        let n_ends = robot.ends.len();
        let bad = |field: String, value: String, reason: String| OcpError {
            field,
            value,
            reason,
        };
        if !(robot.gravity.is_finite() && robot.gravity > 0.0) {
            return Err(bad(
                "robot.gravity".into(),
                robot.gravity.to_string(),
                "must be finite and > 0 (its magnitude: the gravity vector points up)".into(),
            ));
        }
        let mut phases = Vec::with_capacity(r.phases.len());
        for (i, p) in r.phases.iter().enumerate() {
            if p.contacts.len() != n_ends {
                return Err(bad(
                    format!("reference.phases[{i}].contacts"),
                    format!("{:?}", p.contacts),
                    format!("must have one entry per end ({n_ends})"),
                ));
            }
            for (l, c) in p.contacts.iter().enumerate() {
                if let Some(s) = c
                    && *s >= self.surfaces.len()
                {
                    return Err(bad(
                        format!("reference.phases[{i}].contacts[{l}]"),
                        s.to_string(),
                        format!("unknown surface (there are {})", self.surfaces.len()),
                    ));
                }
            }
            let landing = match &p.landing {
                None => vec![None; n_ends],
                Some(l) if l.len() == n_ends => l.iter().map(|s| s.map(Vector3::from)).collect(),
                Some(l) => {
                    return Err(bad(
                        format!("reference.phases[{i}].landing"),
                        l.len().to_string(),
                        format!("must have one entry per end ({n_ends})"),
                    ));
                }
            };
            phases.push(Phase {
                duration: p.duration,
                intervals: p.intervals,
                contacts: p.contacts.clone(),
                landing,
                com: p.com.map(Vector3::from),
                base: p.base.map(|b| BaseAngles {
                    yaw: b.yaw,
                    pitch: b.pitch,
                }),
            });
        }
        Ok(ReferenceSpec {
            phases,
            cycle: r.cycle.map(|c| Cycle {
                from: c.from,
                stride: c.stride.into(),
            }),
            phase_count: r.phase_count.unwrap_or(r.phases.len()),
            com_height: r.com_height,
            end_positions: robot
                .ends
                .iter()
                .map(|e| Vector3::from(e.position))
                .collect(),
            support: robot.ends.iter().map(|e| e.support).collect(),
            cmp_offsets: robot
                .ends
                .iter()
                .map(|e| Vector3::from(e.cmp_offset))
                .collect(),
            gravity: robot.gravity,
        })
    }

    /// The task's gait without its length, for a receding horizon (a
    /// planner's window slides along it).
    pub fn unbounded_reference(&self, robot: &RobotFile) -> Result<UnboundedReference, TaskError> {
        Ok(UnboundedReference::new(&self.reference_spec(robot)?)?)
    }

    /// Instantiates the problem: generates the reference and the initial
    /// state (the reference at knot 0, at rest). A version-1 task becomes
    /// the problem it defined (weights squared, fixed barrier).
    pub fn instantiate(&self, robot: &RobotFile) -> Result<OcpDefinition, OcpError> {
        let version = self.version()?;
        let layout = Layout::new(robot.ends.len());
        let spec = self.reference_spec(robot)?;
        let mut weights = self.weights.to_weights(&layout)?;
        if self.reference.end == TaskEnd::Rest {
            weigh_rest(&mut weights);
        }
        let reference = generate(&spec)?;
        Ok(OcpDefinition {
            robot: robot.robot_json().to_robot(),
            params: self.model.to_params(version)?,
            surfaces: self.surfaces.iter().map(SurfaceJson::to_surface).collect(),
            ends: robot.ends.iter().map(RobotEndJson::limits).collect(),
            limits: self.limits.into(),
            barrier: self.barrier.to_params(version)?,
            complementarity_weight: self.complementarity_weight,
            initial_state: reference.initial_state(),
            contacts: reference.contacts,
            reference_states: reference.states,
            reference_inputs: reference.inputs,
            weights,
        })
    }
}

/// `robot`'s path resolved against the task file's folder.
fn robot_path(task_file: &Path, robot: &str) -> PathBuf {
    task_file.parent().unwrap_or(Path::new(".")).join(robot)
}
