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

use crate::files::{
    BarrierJson, EndInputJson, EndStateJson, FileError, FormatVersion, InputJson, LimitsJson,
    ModelJson, RobotJson, StateWeightsJson, SurfaceJson, WeightsJson, parse_json, read_text,
    square_weights,
};
use sbcd_model::layout::Layout;
use sbcd_model::robot::ModelParams;
use sbcd_ocp::{BarrierParams, EndLimits, OcpDefinition, OcpError, Surface};
use sbcd_reference::{Gait, ReferenceError, ReferenceSpec, UnboundedReference, generate};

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
    pub ends: Vec<RobotEndJson>,
}

/// The reference generator of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceJson {
    /// `still` or `walk`.
    pub gait: String,
    /// Intervals of a `still` task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervals: Option<usize>,
    /// Swings of a `walk` task (`N = 2 × steps`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
    /// How far ahead of the stance foot a swing foot lands (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_length: Option<f64>,
    /// Reference phase duration (s).
    pub phase_duration: f64,
    /// Reference CoM height (m).
    pub com_height: f64,
    /// Index of the surface the robot stands on.
    #[serde(default)]
    pub surface: usize,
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

    /// Reads and checks a robot file.
    pub fn load(file: &Path) -> Result<Self, FileError> {
        let robot: RobotFile = parse_json(file, &read_text(file)?)?;
        if robot.format != ROBOT_FORMAT {
            return Err(FileError::invalid(
                file,
                OcpError {
                    field: "format".into(),
                    value: format!("{:?}", robot.format),
                    reason: format!("expected {ROBOT_FORMAT:?}"),
                },
            ));
        }
        Ok(robot)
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

/// Seed weights (docs/problem.md, section 7, seed table 1): `p_y`, `p_z` 500, `v` as
/// given, `p_l` 100, `q_l` 1e-4, every other entry 1.
fn seed_weights(n_ends: usize, com_velocity: f64) -> WeightsJson {
    let state = StateWeightsJson {
        com: [1.0, 500.0, 500.0],
        base: [1.0; 3],
        com_velocity: [com_velocity; 3],
        angular_momentum: [1.0; 3],
        time: 1.0,
        ends: vec![
            EndStateJson {
                position: [100.0; 3],
                orientation: [1e-4; 3]
            };
            n_ends
        ],
    };
    let input = InputJson {
        duration: 1.0,
        ends: vec![
            EndInputJson {
                velocity: [1.0; 3],
                angular_velocity: [1.0; 3],
                stiffness: 1.0,
                cmp_offset: [1.0; 3],
                moment: [1.0; 3],
            };
            n_ends
        ],
    };
    WeightsJson {
        terminal_state: state.clone(),
        state,
        input,
    }
}

impl Task {
    fn seed(name: &str, com_velocity_weight: f64, reference: ReferenceJson) -> Self {
        Self {
            format: TASK_FORMAT.into(),
            name: name.into(),
            robot: "../robots/seed-biped.json".into(),
            model: ModelJson::default(),
            surfaces: vec![SurfaceJson {
                origin: [0.0; 3],
                normal: [0.0, 0.0, 1.0],
            }],
            limits: LimitsJson {
                duration: [0.4, 10.0],
                stiffness_max: 50.0,
                friction: 0.5,
                torsion: 0.6,
                friction_smoothing: 1e-3,
            },
            barrier: BarrierJson::from_params(&BarrierParams::default()),
            complementarity_weight: 1000.0,
            weights: seed_weights(2, com_velocity_weight),
            reference,
        }
    }

    /// The seed's still task: 4 intervals on both feet (seed algorithm 1).
    pub fn seed_still() -> Self {
        Self::seed(
            "still",
            100.0,
            ReferenceJson {
                gait: "still".into(),
                intervals: Some(4),
                steps: None,
                step_length: None,
                phase_duration: 1.0,
                com_height: 0.72,
                surface: 0,
            },
        )
    }

    /// The seed's walking task with `steps` swings (the seed: 12, N = 24).
    pub fn seed_walk(steps: usize) -> Self {
        Self::seed(
            "walk",
            1.0,
            ReferenceJson {
                gait: "walk".into(),
                intervals: None,
                steps: Some(steps),
                step_length: Some(0.2),
                phase_duration: 1.0,
                com_height: 0.72,
                surface: 0,
            },
        )
    }

    /// Reads a task file and the robot file it names.
    pub fn load(file: &Path) -> Result<(Self, RobotFile), FileError> {
        let task: Task = parse_json(file, &read_text(file)?)?;
        task.version().map_err(|e| FileError::invalid(file, e))?;
        let robot = RobotFile::load(&task.robot_path(file))?;
        Ok((task, robot))
    }

    /// The robot file's path, resolved against the task file's folder.
    pub fn robot_path(&self, task_file: &Path) -> PathBuf {
        task_file
            .parent()
            .unwrap_or(Path::new("."))
            .join(&self.robot)
    }

    /// The gait of the reference generator.
    pub fn gait(&self) -> Result<Gait, OcpError> {
        let r = &self.reference;
        let missing = |field: &str| OcpError {
            field: format!("reference.{field}"),
            value: "missing".into(),
            reason: format!("required for gait {:?}", r.gait),
        };
        match r.gait.as_str() {
            "still" => Ok(Gait::Still {
                intervals: r.intervals.ok_or_else(|| missing("intervals"))?,
            }),
            "walk" => Ok(Gait::Walk {
                steps: r.steps.ok_or_else(|| missing("steps"))?,
                step_length: r.step_length.ok_or_else(|| missing("step_length"))?,
            }),
            other => Err(OcpError {
                field: "reference.gait".into(),
                value: format!("{other:?}"),
                reason: "expected \"still\" or \"walk\"".into(),
            }),
        }
    }

    /// The format version of this task.
    pub fn version(&self) -> Result<FormatVersion, OcpError> {
        match self.format.as_str() {
            TASK_FORMAT => Ok(FormatVersion::V2),
            TASK_FORMAT_V1 => Ok(FormatVersion::V1),
            other => Err(OcpError {
                field: "format".into(),
                value: format!("{other:?}"),
                reason: format!("expected {TASK_FORMAT:?} (or {TASK_FORMAT_V1:?})"),
            }),
        }
    }

    /// The reference generator's description for `robot`.
    pub fn reference_spec(&self, robot: &RobotFile) -> Result<ReferenceSpec, OcpError> {
        Ok(ReferenceSpec {
            gait: self.gait()?,
            phase_duration: self.reference.phase_duration,
            com_height: self.reference.com_height,
            end_positions: robot
                .ends
                .iter()
                .map(|e| Vector3::from(e.position))
                .collect(),
            surface: self.reference.surface,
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
        if self.reference.surface >= self.surfaces.len() {
            return Err(OcpError {
                field: "reference.surface".into(),
                value: self.reference.surface.to_string(),
                reason: format!("unknown surface (there are {})", self.surfaces.len()),
            });
        }
        let spec = self.reference_spec(robot)?;
        let mut weights = self.weights.to_weights(&layout)?;
        if version == FormatVersion::V1 {
            square_weights(&mut weights);
        }
        let reference = generate(&spec).map_err(|e| OcpError {
            field: "reference".into(),
            value: String::new(),
            reason: e.to_string(),
        })?;
        Ok(OcpDefinition {
            robot: robot.robot_json().to_robot(),
            params: ModelParams {
                epsilon: self.model.epsilon,
                rotation_substeps: self.model.rotation_substeps,
            },
            surfaces: self
                .surfaces
                .iter()
                .map(|s| Surface {
                    origin: s.origin.into(),
                    normal: s.normal.into(),
                })
                .collect(),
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
