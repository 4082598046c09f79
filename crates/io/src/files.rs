//! JSON files: the instantiated problem and the solution (docs/problem.md, section 8),
//! read strictly (unknown fields are rejected) with errors that name the
//! file, the path of the field and the value.

use std::path::{Path, PathBuf};

use nalgebra::{DVector, Matrix3, Vector2, Vector3};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::bounded;

use sbcd_model::layout::{Layout, input, point, tangent};
use sbcd_solver::BarrierMode;

use sbcd_model::robot::{ModelParams, Robot, RotationScheme};
use sbcd_ocp::{
    BarrierParams, ContactSequence, EndLimits, Extent, Limits, OcpDefinition, OcpError,
    SbcdProblem, Surface, Trajectory, Weights,
};

/// The `format` tag of a problem file this program writes.
pub const PROBLEM_FORMAT: &str = "sbcd-problem/2";
/// The `format` tag of a solution file this program writes.
pub const SOLUTION_FORMAT: &str = "sbcd-solution/2";
/// The problem-file tag of format version 1, still read: its weights
/// multiplied the error (`½ ‖W e‖²`) and are squared on reading, and its
/// barrier is the fixed mode.
pub const PROBLEM_FORMAT_V1: &str = "sbcd-problem/1";
/// The solution-file tag of format version 1, still read.
pub const SOLUTION_FORMAT_V1: &str = "sbcd-solution/1";

/// A file format's version: which weights and barrier its fields mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FormatVersion {
    /// Weights multiply the error (`½ ‖W e‖²`); the barrier is fixed.
    V1,
    /// Weights are the diagonal of the quadratic form (`½ eᵀ diag(w) e`);
    /// the barrier has a mode.
    V2,
}

/// The `format` tag of a JSON text, found without parsing the rest (so that
/// a truncated or otherwise broken file is still reported as what it says
/// it is): the first `"format": "…"` pair of the text's top level.
pub fn sniff_format(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut depth = 0usize;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'{' | b'[' => depth += 1,
            b'}' | b']' => depth = depth.saturating_sub(1),
            b'"' => {
                let start = i + 1;
                let mut j = start;
                while j < bytes.len() && bytes[j] != b'"' {
                    j += if bytes[j] == b'\\' { 2 } else { 1 };
                }
                let key = text.get(start..j.min(bytes.len()))?;
                i = j;
                if depth == 1 && key == "format" {
                    let rest = text.get(j + 1..)?.trim_start();
                    let rest = rest.strip_prefix(':')?.trim_start();
                    let rest = rest.strip_prefix('"')?;
                    return rest.split('"').next().map(str::to_owned);
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// A file that cannot be used, with where and why.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FileError {
    /// The file cannot be read or written.
    #[error("{}: {action}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// What was attempted.
        action: &'static str,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid JSON of the expected shape.
    #[error("{}: at `{field}`: {message}", file.display())]
    Parse {
        /// The file.
        file: PathBuf,
        /// Path of the field where parsing failed (`.` for the root).
        field: String,
        /// The parser's message (it names the value and what was expected).
        message: String,
    },
    /// The file is of another kind than the one needed.
    #[error("{}: format: a {found:?} file; expected {expected}", file.display())]
    WrongKind {
        /// The file.
        file: PathBuf,
        /// What its `format` tag says it is.
        found: FileKind,
        /// What was needed.
        expected: &'static str,
    },
    /// An output that cannot be written where it was asked for
    /// ([`crate::paths::check_outputs`]).
    #[error("{field} {}: {reason}", file.display())]
    Output {
        /// The flag or argument that names it, as the user wrote it (`--out`).
        field: String,
        /// The output's path.
        file: PathBuf,
        /// Why not.
        reason: String,
    },
    /// A value is well formed but not acceptable.
    #[error("{}: {error}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Which field, which value, why.
        error: OcpError,
    },
}

impl FileError {
    /// Wraps a validation error with the file it came from.
    pub fn invalid(file: &Path, error: OcpError) -> Self {
        Self::Invalid {
            file: file.to_path_buf(),
            error,
        }
    }
}

/// Largest input file read (bytes): a 10 000-interval problem file is
/// about 25 MB.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// Reads a regular file as text, at most [`MAX_FILE_BYTES`] of it (a
/// larger file is an error; a FIFO or a device such as `/dev/zero` is
/// refused before it is opened: [`crate::paths::read_bounded`]).
pub fn read_text(file: &Path) -> Result<String, FileError> {
    let bytes = crate::paths::read_bounded(file, MAX_FILE_BYTES)?;
    String::from_utf8(bytes).map_err(|e| FileError::Io {
        file: file.to_path_buf(),
        action: "cannot read",
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text: {e}"),
        ),
    })
}

/// What a JSON file says it is, by its `format` tag ([`sniff_format`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FileKind {
    /// A task file (`sbcd-task/2` or `/1`).
    Task,
    /// A problem file (`sbcd-problem/2` or `/1`).
    Problem,
    /// A solution file (`sbcd-solution/2` or `/1`).
    Solution,
    /// A robot file (`sbcd-robot/1`).
    Robot,
}

impl FileKind {
    /// The kind `text` declares; an error names the file and the tag it
    /// found (or that it found none).
    pub fn of(file: &Path, text: &str) -> Result<Self, FileError> {
        let tag = sniff_format(text);
        let kind = match tag.as_deref() {
            Some(crate::task::TASK_FORMAT | crate::task::TASK_FORMAT_V1) => Self::Task,
            Some(PROBLEM_FORMAT | PROBLEM_FORMAT_V1) => Self::Problem,
            Some(SOLUTION_FORMAT | SOLUTION_FORMAT_V1) => Self::Solution,
            Some(crate::task::ROBOT_FORMAT) => Self::Robot,
            _ => {
                return Err(FileError::invalid(
                    file,
                    OcpError {
                        field: "format".into(),
                        value: tag.map_or("missing".into(), |t| format!("{t:?}")),
                        reason: format!(
                            "expected one of {:?}, {:?}, {:?}, {:?} (or a version-1 tag)",
                            crate::task::TASK_FORMAT,
                            PROBLEM_FORMAT,
                            SOLUTION_FORMAT,
                            crate::task::ROBOT_FORMAT
                        ),
                    },
                ));
            }
        };
        Ok(kind)
    }
}

/// Parses JSON text into `T`, naming the path of the field that fails.
pub fn parse_json<T: DeserializeOwned>(file: &Path, text: &str) -> Result<T, FileError> {
    if let Some((line, column)) = crate::bounded::overlong_string(text) {
        return Err(FileError::Parse {
            file: file.to_path_buf(),
            field: ".".into(),
            message: format!(
                "a string longer than {} KiB at line {line} column {column}",
                crate::bounded::MAX_STRING_BYTES >> 10
            ),
        });
    }
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut deserializer).map_err(|e| {
        let field = e.path().to_string();
        FileError::Parse {
            file: file.to_path_buf(),
            field,
            message: e.into_inner().to_string(),
        }
    })?;
    deserializer.end().map_err(|e| FileError::Parse {
        file: file.to_path_buf(),
        field: ".".into(),
        message: e.to_string(),
    })?;
    Ok(value)
}

/// Writes `value` as pretty JSON, through a temporary file renamed into
/// place ([`crate::paths::write_json_atomically`]).
pub fn write_json<T: Serialize>(file: &Path, value: &T) -> Result<(), FileError> {
    crate::paths::write_json_atomically(file, value)
}

/// Robot parameters as written in files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotJson {
    /// Mass (kg).
    pub mass: f64,
    /// Body-frame inertia, rows (kg m²).
    pub inertia: [[f64; 3]; 3],
    /// Body-frame momentum offset `L̂` (kg m²/s).
    #[serde(default)]
    pub momentum_offset: [f64; 3],
    /// Gravity's magnitude (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity: f64,
}

fn default_gravity() -> f64 {
    9.81
}

impl RobotJson {
    /// The robot (validated by the model when it is built).
    pub fn to_robot(&self) -> Robot {
        Robot {
            mass: self.mass,
            inertia: Matrix3::from_fn(|i, j| self.inertia[i][j]),
            momentum_offset: Vector3::from(self.momentum_offset),
            gravity: self.gravity,
        }
    }
    /// The file form of `robot`.
    pub fn from_robot(robot: &Robot) -> Self {
        Self {
            mass: robot.mass,
            inertia: std::array::from_fn(|i| std::array::from_fn(|j| robot.inertia[(i, j)])),
            momentum_offset: robot.momentum_offset.into(),
            gravity: robot.gravity,
        }
    }
}

/// Model parameters as written in files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelJson {
    /// `ε` of `λ̄² = Σ λ_l² + ε²`.
    pub epsilon: f64,
    /// Base-rotation sub-steps per interval.
    pub rotation_substeps: usize,
    /// How a sub-step integrates the base rotation (version 2; default
    /// `midpoint`; version-1 files are first order).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_scheme: Option<RotationSchemeJson>,
    /// Peak height of a swing's lifted path (m; default 0.05).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swing_height: Option<f64>,
}

/// [`RotationScheme`] as written in files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RotationSchemeJson {
    /// [`RotationScheme::FirstOrder`].
    FirstOrder,
    /// [`RotationScheme::Midpoint`].
    Midpoint,
}

impl From<RotationScheme> for RotationSchemeJson {
    fn from(s: RotationScheme) -> Self {
        match s {
            RotationScheme::FirstOrder => Self::FirstOrder,
            RotationScheme::Midpoint => Self::Midpoint,
        }
    }
}

impl From<RotationSchemeJson> for RotationScheme {
    fn from(s: RotationSchemeJson) -> Self {
        match s {
            RotationSchemeJson::FirstOrder => Self::FirstOrder,
            RotationSchemeJson::Midpoint => Self::Midpoint,
        }
    }
}

impl Default for ModelJson {
    fn default() -> Self {
        let p = ModelParams::default();
        Self {
            epsilon: p.epsilon,
            rotation_substeps: p.rotation_substeps,
            rotation_scheme: None,
            swing_height: None,
        }
    }
}

impl ModelJson {
    /// The file form of `params`, its scheme written out.
    pub fn from_params(params: &ModelParams) -> Self {
        Self {
            epsilon: params.epsilon,
            rotation_substeps: params.rotation_substeps,
            rotation_scheme: Some(params.rotation_scheme.into()),
            swing_height: Some(params.swing_height),
        }
    }

    /// The parameters these fields define in a file of `version`: without a
    /// `rotation_scheme`, version 2 is [`RotationScheme::Midpoint`] and
    /// version 1 (which has no such field) [`RotationScheme::FirstOrder`].
    pub fn to_params(&self, version: FormatVersion) -> Result<ModelParams, OcpError> {
        let rotation_scheme = match (version, self.rotation_scheme) {
            (FormatVersion::V1, Some(s)) => {
                return Err(OcpError {
                    field: "model.rotation_scheme".into(),
                    value: format!("{:?}", RotationScheme::from(s).name()),
                    reason: "is a field of format version 2 (version 1 is first order)".into(),
                });
            }
            (FormatVersion::V1, None) => RotationScheme::FirstOrder,
            (FormatVersion::V2, s) => s.map_or(RotationScheme::default(), Into::into),
        };
        Ok(ModelParams {
            epsilon: self.epsilon,
            rotation_substeps: self.rotation_substeps,
            rotation_scheme,
            swing_height: self
                .swing_height
                .unwrap_or(ModelParams::default().swing_height),
        })
    }
}

/// A contact surface as written in files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceJson {
    /// A point of the plane (m).
    pub origin: [f64; 3],
    /// Unit normal.
    pub normal: [f64; 3],
    /// Where an end may stand: a convex polygon, counter-clockwise, in the
    /// surface frame's `(x, y)` relative to the origin (absent: anywhere).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "bounded::option_vec::<_, _, { bounded::MAX_VERTICES }>"
    )]
    pub extent: Option<Vec<[f64; 2]>>,
    /// Distance an end in contact keeps inside every edge of the extent (m).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub margin: f64,
}

fn is_zero(v: &f64) -> bool {
    v.abs() <= 0.0
}

impl SurfaceJson {
    /// The in-memory surface.
    pub fn to_surface(&self) -> Surface {
        Surface {
            origin: self.origin.into(),
            normal: self.normal.into(),
            extent: self.extent.as_ref().map(|v| Extent {
                vertices: v.iter().map(|&[x, y]| Vector2::new(x, y)).collect(),
                margin: self.margin,
            }),
        }
    }

    /// The file form of a surface.
    pub fn from_surface(s: &Surface) -> Self {
        Self {
            origin: s.origin.into(),
            normal: s.normal.into(),
            extent: s
                .extent
                .as_ref()
                .map(|e| e.vertices.iter().map(|v| [v.x, v.y]).collect()),
            margin: s.extent.as_ref().map_or(0.0, |e| e.margin),
        }
    }
}

/// An end's limits as written in files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndJson {
    /// Name.
    pub name: String,
    /// Kinematic box lower corner (base frame, m).
    pub box_min: [f64; 3],
    /// Kinematic box upper corner (m).
    pub box_max: [f64; 3],
    /// Sole CoP range fore/aft `[min, max]` (m).
    pub cop_x: [f64; 2],
    /// Sole CoP range lateral `[min, max]` (m).
    pub cop_y: [f64; 2],
}

impl EndJson {
    /// In-memory form.
    pub fn to_limits(&self) -> EndLimits {
        EndLimits {
            name: self.name.clone(),
            box_min: self.box_min.into(),
            box_max: self.box_max.into(),
            cop_x: self.cop_x,
            cop_y: self.cop_y,
        }
    }
    /// File form.
    pub fn from_limits(e: &EndLimits) -> Self {
        Self {
            name: e.name.clone(),
            box_min: e.box_min.into(),
            box_max: e.box_max.into(),
            cop_x: e.cop_x,
            cop_y: e.cop_y,
        }
    }
}

/// Limits as written in files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsJson {
    /// `[τ_min, τ_max]` (s).
    pub duration: [f64; 2],
    /// `λ_max` (1/s).
    pub stiffness_max: f64,
    /// `μ`.
    pub friction: f64,
    /// `μ_z` (m).
    pub torsion: f64,
    /// `ς` (N).
    pub friction_smoothing: f64,
}

impl From<LimitsJson> for Limits {
    fn from(l: LimitsJson) -> Self {
        Limits {
            duration: l.duration,
            stiffness_max: l.stiffness_max,
            friction: l.friction,
            torsion: l.torsion,
            friction_smoothing: l.friction_smoothing,
        }
    }
}

impl From<Limits> for LimitsJson {
    fn from(l: Limits) -> Self {
        LimitsJson {
            duration: l.duration,
            stiffness_max: l.stiffness_max,
            friction: l.friction,
            torsion: l.torsion,
            friction_smoothing: l.friction_smoothing,
        }
    }
}

/// Barrier parameters as written in files. Version 2 has `mode`,
/// `weight`, `final_weight` and `threshold`; version 1 had `weight` and
/// `threshold` (a fixed barrier) and optionally `saturation`, which this
/// program no longer implements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarrierJson {
    /// `interior-point` (the default) or `fixed` (version 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<String>,
    /// `w_b`: the first stage's weight, or the fixed weight.
    pub weight: f64,
    /// The last stage's weight (version 2, interior point; default 1e-8).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_weight: Option<f64>,
    /// `δ` at `weight`.
    pub threshold: f64,
    /// Version 1's bounded barrier, no longer implemented: rejected.
    #[serde(default, skip_serializing)]
    pub saturation: Option<f64>,
}

impl BarrierJson {
    /// The file form of version 2.
    pub fn from_params(b: &BarrierParams) -> Self {
        Self {
            mode: Some(barrier_mode_name(b.mode).into()),
            weight: b.weight,
            final_weight: Some(b.final_weight),
            threshold: b.threshold,
            saturation: None,
        }
    }

    /// The in-memory parameters of a file of `version` (values are checked
    /// by [`sbcd_ocp::SbcdProblem::new`]).
    pub fn to_params(&self, version: FormatVersion) -> Result<BarrierParams, OcpError> {
        let unsupported = |field: &str, value: String, reason: &str| OcpError {
            field: format!("barrier.{field}"),
            value,
            reason: reason.into(),
        };
        if let Some(saturation) = self.saturation {
            return Err(unsupported(
                "saturation",
                saturation.to_string(),
                "the bounded barrier of format version 1 is no longer supported: remove the field",
            ));
        }
        match version {
            FormatVersion::V1 => {
                if let Some(mode) = &self.mode {
                    return Err(unsupported(
                        "mode",
                        format!("{mode:?}"),
                        "is a field of format version 2 (version 1 has a fixed barrier)",
                    ));
                }
                if let Some(w) = self.final_weight {
                    return Err(unsupported(
                        "final_weight",
                        w.to_string(),
                        "is a field of format version 2 (version 1 has a fixed barrier)",
                    ));
                }
                Ok(BarrierParams::fixed(self.weight, self.threshold))
            }
            FormatVersion::V2 => {
                let mode = match self.mode.as_deref() {
                    None | Some("interior-point") => BarrierMode::InteriorPoint,
                    Some("fixed") => BarrierMode::Fixed,
                    Some(other) => {
                        return Err(unsupported(
                            "mode",
                            format!("{other:?}"),
                            "expected \"interior-point\" or \"fixed\"",
                        ));
                    }
                };
                let final_weight = match mode {
                    BarrierMode::Fixed => self.final_weight.unwrap_or(self.weight),
                    _ => self
                        .final_weight
                        .unwrap_or(BarrierParams::default().final_weight),
                };
                Ok(BarrierParams {
                    mode,
                    weight: self.weight,
                    final_weight,
                    threshold: self.threshold,
                })
            }
        }
    }
}

/// The file name of a barrier mode.
pub fn barrier_mode_name(mode: BarrierMode) -> &'static str {
    match mode {
        BarrierMode::Fixed => "fixed",
        _ => "interior-point",
    }
}

/// Version 1's weights multiplied the error: the same problem has each
/// weight squared in version 2.
pub fn square_weights(w: &mut Weights) {
    for v in w
        .state
        .iter_mut()
        .chain(w.input.iter_mut())
        .chain(w.terminal_state.iter_mut())
    {
        *v *= *v;
    }
}

/// One end of a state (`R` is `[f64; 4]` for points, `[f64; 3]` for weights).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndStateJson<R> {
    /// Position (m).
    pub position: [f64; 3],
    /// Orientation `[w, x, y, z]` (or a tangent 3-vector for weights).
    pub orientation: R,
}

/// A state as written in files (`R = [f64; 4]`) or its weights (`R = [f64; 3]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateJson<R> {
    /// CoM position (m).
    pub com: [f64; 3],
    /// Base orientation `[w, x, y, z]` (or a tangent 3-vector for weights).
    pub base: R,
    /// CoM velocity (m/s).
    pub com_velocity: [f64; 3],
    /// Angular momentum about the CoM (kg m²/s).
    pub angular_momentum: [f64; 3],
    /// Time (s).
    pub time: f64,
    /// Per end.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_ENDS }>")]
    pub ends: Vec<EndStateJson<R>>,
}

/// A state point in files.
pub type StatePointJson = StateJson<[f64; 4]>;
/// State weights in files (orientations as tangent 3-vectors).
pub type StateWeightsJson = StateJson<[f64; 3]>;

fn slice3(v: &[f64], at: usize) -> [f64; 3] {
    [v[at], v[at + 1], v[at + 2]]
}
fn slice4(v: &[f64], at: usize) -> [f64; 4] {
    [v[at], v[at + 1], v[at + 2], v[at + 3]]
}

impl StatePointJson {
    /// File form of a flat state point.
    pub fn from_flat(layout: &Layout, x: &[f64]) -> Self {
        Self {
            com: slice3(x, point::COM),
            base: slice4(x, point::BASE),
            com_velocity: slice3(x, point::COM_VELOCITY),
            angular_momentum: slice3(x, point::ANGULAR_MOMENTUM),
            time: x[point::TIME],
            ends: (0..layout.n_ends)
                .map(|l| EndStateJson {
                    position: slice3(x, layout.point_end(l) + point::END_POSITION),
                    orientation: slice4(x, layout.point_end(l) + point::END_ORIENTATION),
                })
                .collect(),
        }
    }
    /// The flat point; `field` names this state in errors.
    pub fn to_flat(&self, layout: &Layout, field: &str) -> Result<DVector<f64>, OcpError> {
        check_ends(field, self.ends.len(), layout)?;
        let mut x = DVector::zeros(layout.nx());
        let xs = x.as_mut_slice();
        xs[point::COM..point::COM + 3].copy_from_slice(&self.com);
        xs[point::BASE..point::BASE + 4].copy_from_slice(&self.base);
        xs[point::COM_VELOCITY..point::COM_VELOCITY + 3].copy_from_slice(&self.com_velocity);
        xs[point::ANGULAR_MOMENTUM..point::ANGULAR_MOMENTUM + 3]
            .copy_from_slice(&self.angular_momentum);
        xs[point::TIME] = self.time;
        for (l, e) in self.ends.iter().enumerate() {
            let at = layout.point_end(l);
            xs[at + point::END_POSITION..at + point::END_POSITION + 3].copy_from_slice(&e.position);
            xs[at + point::END_ORIENTATION..at + point::END_ORIENTATION + 4]
                .copy_from_slice(&e.orientation);
        }
        Ok(x)
    }
}

impl StateWeightsJson {
    /// File form of flat tangent weights.
    pub fn from_flat(layout: &Layout, w: &[f64]) -> Self {
        Self {
            com: slice3(w, tangent::COM),
            base: slice3(w, tangent::BASE),
            com_velocity: slice3(w, tangent::COM_VELOCITY),
            angular_momentum: slice3(w, tangent::ANGULAR_MOMENTUM),
            time: w[tangent::TIME],
            ends: (0..layout.n_ends)
                .map(|l| EndStateJson {
                    position: slice3(w, layout.tangent_end(l) + tangent::END_POSITION),
                    orientation: slice3(w, layout.tangent_end(l) + tangent::END_ORIENTATION),
                })
                .collect(),
        }
    }
    /// Flat tangent weights; `field` names them in errors.
    pub fn to_flat(&self, layout: &Layout, field: &str) -> Result<DVector<f64>, OcpError> {
        check_ends(field, self.ends.len(), layout)?;
        let mut w = DVector::zeros(layout.ndx());
        let ws = w.as_mut_slice();
        ws[tangent::COM..tangent::COM + 3].copy_from_slice(&self.com);
        ws[tangent::BASE..tangent::BASE + 3].copy_from_slice(&self.base);
        ws[tangent::COM_VELOCITY..tangent::COM_VELOCITY + 3].copy_from_slice(&self.com_velocity);
        ws[tangent::ANGULAR_MOMENTUM..tangent::ANGULAR_MOMENTUM + 3]
            .copy_from_slice(&self.angular_momentum);
        ws[tangent::TIME] = self.time;
        for (l, e) in self.ends.iter().enumerate() {
            let at = layout.tangent_end(l);
            ws[at + tangent::END_POSITION..at + tangent::END_POSITION + 3]
                .copy_from_slice(&e.position);
            ws[at + tangent::END_ORIENTATION..at + tangent::END_ORIENTATION + 3]
                .copy_from_slice(&e.orientation);
        }
        Ok(w)
    }
}

fn check_ends(field: &str, got: usize, layout: &Layout) -> Result<(), OcpError> {
    if got != layout.n_ends {
        return Err(OcpError {
            field: format!("{field}.ends"),
            value: got.to_string(),
            reason: format!("must have one entry per end ({})", layout.n_ends),
        });
    }
    Ok(())
}

/// One end of an input in files.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndInputJson {
    /// Linear velocity (m/s).
    pub velocity: [f64; 3],
    /// Angular velocity, world frame (rad/s).
    pub angular_velocity: [f64; 3],
    /// Stiffness `λ` (1/s).
    pub stiffness: f64,
    /// CMP offset `r` (m).
    pub cmp_offset: [f64; 3],
    /// Scaled moment `η̂` (m²; the moment is `m λ² η̂`).
    pub moment: [f64; 3],
}

/// An input (or its weights) in files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputJson {
    /// Phase duration `τ` (s).
    pub duration: f64,
    /// Per end.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_ENDS }>")]
    pub ends: Vec<EndInputJson>,
}

impl InputJson {
    /// File form of a flat input.
    pub fn from_flat(layout: &Layout, u: &[f64]) -> Self {
        Self {
            duration: u[input::DURATION],
            ends: (0..layout.n_ends)
                .map(|l| {
                    let at = layout.input_end(l);
                    EndInputJson {
                        velocity: slice3(u, at + input::VELOCITY),
                        angular_velocity: slice3(u, at + input::ANGULAR_VELOCITY),
                        stiffness: u[at + input::STIFFNESS],
                        cmp_offset: slice3(u, at + input::CMP_OFFSET),
                        moment: slice3(u, at + input::MOMENT),
                    }
                })
                .collect(),
        }
    }
    /// The flat input; `field` names it in errors.
    pub fn to_flat(&self, layout: &Layout, field: &str) -> Result<DVector<f64>, OcpError> {
        check_ends(field, self.ends.len(), layout)?;
        let mut u = DVector::zeros(layout.nu());
        let us = u.as_mut_slice();
        us[input::DURATION] = self.duration;
        for (l, e) in self.ends.iter().enumerate() {
            let at = layout.input_end(l);
            us[at + input::VELOCITY..at + input::VELOCITY + 3].copy_from_slice(&e.velocity);
            us[at + input::ANGULAR_VELOCITY..at + input::ANGULAR_VELOCITY + 3]
                .copy_from_slice(&e.angular_velocity);
            us[at + input::STIFFNESS] = e.stiffness;
            us[at + input::CMP_OFFSET..at + input::CMP_OFFSET + 3].copy_from_slice(&e.cmp_offset);
            us[at + input::MOMENT..at + input::MOMENT + 3].copy_from_slice(&e.moment);
        }
        Ok(u)
    }
}

/// Reference trajectories in a problem file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceJson {
    /// `N + 1` states.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_KNOTS }>")]
    pub states: Vec<StatePointJson>,
    /// `N` inputs.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_KNOTS }>")]
    pub inputs: Vec<InputJson>,
}

/// Weights in a problem or task file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsJson {
    /// Running state weights.
    pub state: StateWeightsJson,
    /// Input weights.
    pub input: InputJson,
    /// Terminal state weights.
    pub terminal_state: StateWeightsJson,
}

impl WeightsJson {
    /// Every weight squared: version 1's weights multiplied the error.
    pub fn squared(&self) -> Self {
        let sq3 = |v: [f64; 3]| v.map(|x| x * x);
        let state = |w: &StateWeightsJson| StateWeightsJson {
            com: sq3(w.com),
            base: sq3(w.base),
            com_velocity: sq3(w.com_velocity),
            angular_momentum: sq3(w.angular_momentum),
            time: w.time * w.time,
            ends: w
                .ends
                .iter()
                .map(|e| EndStateJson {
                    position: sq3(e.position),
                    orientation: sq3(e.orientation),
                })
                .collect(),
        };
        Self {
            state: state(&self.state),
            terminal_state: state(&self.terminal_state),
            input: InputJson {
                duration: self.input.duration * self.input.duration,
                ends: self
                    .input
                    .ends
                    .iter()
                    .map(|e| EndInputJson {
                        velocity: sq3(e.velocity),
                        angular_velocity: sq3(e.angular_velocity),
                        stiffness: e.stiffness * e.stiffness,
                        cmp_offset: sq3(e.cmp_offset),
                        moment: sq3(e.moment),
                    })
                    .collect(),
            },
        }
    }

    /// Flat weights.
    pub fn to_weights(&self, layout: &Layout) -> Result<Weights, OcpError> {
        Ok(Weights {
            state: self.state.to_flat(layout, "weights.state")?,
            input: self.input.to_flat(layout, "weights.input")?,
            terminal_state: self
                .terminal_state
                .to_flat(layout, "weights.terminal_state")?,
        })
    }
    /// File form.
    pub fn from_weights(layout: &Layout, w: &Weights) -> Self {
        Self {
            state: StateWeightsJson::from_flat(layout, w.state.as_slice()),
            input: InputJson::from_flat(layout, w.input.as_slice()),
            terminal_state: StateWeightsJson::from_flat(layout, w.terminal_state.as_slice()),
        }
    }
}

/// The problem file (docs/problem.md, section 8): a fully instantiated OCP that any
/// solver can be run on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// Always [`PROBLEM_FORMAT`].
    pub format: String,
    /// Robot.
    pub robot: RobotJson,
    /// Model parameters.
    pub model: ModelJson,
    /// Contact surfaces.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_SURFACES }>")]
    pub surfaces: Vec<SurfaceJson>,
    /// Ends.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_ENDS }>")]
    pub ends: Vec<EndJson>,
    /// Limits.
    pub limits: LimitsJson,
    /// Barrier.
    pub barrier: BarrierJson,
    /// `w_c`.
    pub complementarity_weight: f64,
    /// Surface index or null, per interval and end.
    #[serde(
        deserialize_with = "bounded::vec_of_vecs::<_, _, { bounded::MAX_KNOTS }, { bounded::MAX_ENDS }>"
    )]
    pub contacts: Vec<Vec<Option<usize>>>,
    /// `x_0`.
    pub initial_state: StatePointJson,
    /// References.
    pub reference: ReferenceJson,
    /// Weights.
    pub weights: WeightsJson,
    /// Whether the rows inside the intervals are on (version 2; optional,
    /// default off, [`SbcdProblem::set_interior_rows`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interior_rows: Option<bool>,
}

impl ProblemFile {
    /// The file form of a problem: its definition and whether its rows
    /// inside the intervals are on (written out).
    pub fn of_problem(problem: &SbcdProblem) -> Self {
        Self {
            interior_rows: Some(problem.interior_rows()),
            ..Self::from_definition(problem.definition())
        }
    }

    /// The validated problem of this file: its definition
    /// ([`Self::to_definition`], [`SbcdProblem::new`]) with the rows inside
    /// the intervals as `interior_rows` says (default off).
    pub fn to_problem(&self) -> Result<SbcdProblem, OcpError> {
        let interior_rows = match (self.version()?, self.interior_rows) {
            (FormatVersion::V1, Some(on)) => {
                return Err(OcpError {
                    field: "interior_rows".into(),
                    value: on.to_string(),
                    reason: "is a field of format version 2 (version 1 has no rows inside \
                             the intervals)"
                        .into(),
                });
            }
            (_, on) => on.unwrap_or(false),
        };
        let mut problem = SbcdProblem::new(self.to_definition()?)?;
        problem.set_interior_rows(interior_rows);
        Ok(problem)
    }

    /// The file form of a definition.
    pub fn from_definition(d: &OcpDefinition) -> Self {
        let layout = Layout::new(d.ends.len());
        Self {
            format: PROBLEM_FORMAT.into(),
            robot: RobotJson::from_robot(&d.robot),
            model: ModelJson::from_params(&d.params),
            surfaces: d.surfaces.iter().map(SurfaceJson::from_surface).collect(),
            ends: d.ends.iter().map(EndJson::from_limits).collect(),
            limits: d.limits.into(),
            barrier: BarrierJson::from_params(&d.barrier),
            complementarity_weight: d.complementarity_weight,
            contacts: d.contacts.rows.clone(),
            initial_state: StatePointJson::from_flat(&layout, d.initial_state.as_slice()),
            reference: ReferenceJson {
                states: d
                    .reference_states
                    .iter()
                    .map(|x| StatePointJson::from_flat(&layout, x.as_slice()))
                    .collect(),
                inputs: d
                    .reference_inputs
                    .iter()
                    .map(|u| InputJson::from_flat(&layout, u.as_slice()))
                    .collect(),
            },
            weights: WeightsJson::from_weights(&layout, &d.weights),
            interior_rows: None,
        }
    }

    /// The format version of this file.
    pub fn version(&self) -> Result<FormatVersion, OcpError> {
        match self.format.as_str() {
            PROBLEM_FORMAT => Ok(FormatVersion::V2),
            PROBLEM_FORMAT_V1 => Ok(FormatVersion::V1),
            other => Err(OcpError {
                field: "format".into(),
                value: format!("{other:?}"),
                reason: format!("expected {PROBLEM_FORMAT:?} (or {PROBLEM_FORMAT_V1:?})"),
            }),
        }
    }

    /// The in-memory definition (sizes checked here; values by
    /// [`sbcd_ocp::SbcdProblem::new`]). A version-1 file becomes the
    /// problem it defined: weights squared, fixed barrier.
    pub fn to_definition(&self) -> Result<OcpDefinition, OcpError> {
        let version = self.version()?;
        let layout = Layout::new(self.ends.len());
        let mut weights = self.weights.to_weights(&layout)?;
        if version == FormatVersion::V1 {
            square_weights(&mut weights);
        }
        Ok(OcpDefinition {
            robot: self.robot.to_robot(),
            params: self.model.to_params(version)?,
            surfaces: self.surfaces.iter().map(SurfaceJson::to_surface).collect(),
            ends: self.ends.iter().map(EndJson::to_limits).collect(),
            limits: self.limits.into(),
            barrier: self.barrier.to_params(version)?,
            complementarity_weight: self.complementarity_weight,
            contacts: ContactSequence {
                rows: self.contacts.clone(),
            },
            initial_state: self.initial_state.to_flat(&layout, "initial_state")?,
            reference_states: self
                .reference
                .states
                .iter()
                .enumerate()
                .map(|(k, x)| x.to_flat(&layout, &format!("reference.states[{k}]")))
                .collect::<Result<_, _>>()?,
            reference_inputs: self
                .reference
                .inputs
                .iter()
                .enumerate()
                .map(|(k, u)| u.to_flat(&layout, &format!("reference.inputs[{k}]")))
                .collect::<Result<_, _>>()?,
            weights,
        })
    }
}

/// One end's wrench in a solution (world frame, at the interval's start).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchJson {
    /// Force `f_l` (N).
    pub force: [f64; 3],
    /// Moment `η_l` (N m).
    pub moment: [f64; 3],
}

/// The solution file (docs/problem.md, section 8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolutionFile {
    /// Always [`SOLUTION_FORMAT`].
    pub format: String,
    /// Solver status, e.g. `converged`.
    pub status: String,
    /// Iterations taken.
    pub iterations: usize,
    /// Wall-clock solve time (s).
    pub solve_time_s: f64,
    /// `J` and its parts, as the table [`sbcd_ocp::CostPart`] names them.
    #[serde(with = "crate::cost_json")]
    pub cost: sbcd_ocp::CostBreakdown,
    /// `N + 1` states.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_KNOTS }>")]
    pub states: Vec<StatePointJson>,
    /// `N` inputs.
    #[serde(deserialize_with = "bounded::vec::<_, _, { bounded::MAX_KNOTS }>")]
    pub inputs: Vec<InputJson>,
    /// Per interval, per end.
    #[serde(
        deserialize_with = "bounded::vec_of_vecs::<_, _, { bounded::MAX_KNOTS }, { bounded::MAX_ENDS }>"
    )]
    pub wrenches: Vec<Vec<WrenchJson>>,
}

impl SolutionFile {
    /// The solution file of a solve: its status and counts from `report`,
    /// the cost and wrenches from `figures` (of `states` and `inputs`), the
    /// barrier terms as the solve ended.
    pub fn of_solve(
        layout: Layout,
        report: &sbcd_solver::SolveReport,
        states: &[DVector<f64>],
        inputs: &[DVector<f64>],
        figures: &sbcd_ocp::SolutionFigures,
    ) -> Self {
        Self {
            format: SOLUTION_FORMAT.into(),
            status: report.status.name().into(),
            iterations: report.iterations,
            solve_time_s: report.solve_time_s,
            cost: {
                let mut cost = figures.cost;
                cost[sbcd_ocp::CostPart::Limit] = report.barrier_cost;
                cost
            },
            states: states
                .iter()
                .map(|x| StatePointJson::from_flat(&layout, x.as_slice()))
                .collect(),
            inputs: inputs
                .iter()
                .map(|u| InputJson::from_flat(&layout, u.as_slice()))
                .collect(),
            wrenches: figures
                .wrenches
                .iter()
                .map(|ends| {
                    ends.iter()
                        .map(|w| WrenchJson {
                            force: w.force.into(),
                            moment: w.moment.into(),
                        })
                        .collect()
                })
                .collect(),
        }
    }

    /// The flat states and inputs of this solution for `layout` (either
    /// format version: states and inputs mean the same in both).
    pub fn to_flat(&self, layout: &Layout) -> Result<Trajectory, OcpError> {
        if self.format != SOLUTION_FORMAT && self.format != SOLUTION_FORMAT_V1 {
            return Err(OcpError {
                field: "format".into(),
                value: format!("{:?}", self.format),
                reason: format!("expected {SOLUTION_FORMAT:?} (or {SOLUTION_FORMAT_V1:?})"),
            });
        }
        let states = self
            .states
            .iter()
            .enumerate()
            .map(|(k, x)| x.to_flat(layout, &format!("states[{k}]")))
            .collect::<Result<_, _>>()?;
        let inputs = self
            .inputs
            .iter()
            .enumerate()
            .map(|(k, u)| u.to_flat(layout, &format!("inputs[{k}]")))
            .collect::<Result<_, _>>()?;
        Ok((states, inputs))
    }
}
