//! What a scene shows and how it is filled into a `foxglove.SceneUpdate`.

use nalgebra::{UnitQuaternion, Vector3};
use sbcd_model::Sbcd;
use sbcd_model::layout::StateView;
use sbcd_ocp::{ContactSequence, SbcdProblem, Surface};

use foxglove::messages::{
    ArrowPrimitive, CubePrimitive, CylinderPrimitive, LinePrimitive, Point3, SceneEntity,
    SceneUpdate, SpherePrimitive, TextPrimitive, line_primitive::Type as LineType,
};

use crate::McapLogError;
use crate::solids::{Solid, SolidKind};
use crate::typed::{Primitive, SceneBuilder, color, identity_pose, point, pose, slots, vector};

/// Everything the drawings need besides the rollout: the model (its closed
/// form and its robot's mass), the ends, the contact schedule and the
/// surfaces, as plain data from the caller.
#[derive(Debug, Clone)]
pub struct SceneConfig {
    /// The model whose closed form draws the CoM between knots and whose
    /// robot's mass gives the contact forces `f_l = m λ_l² (p − p_l − r_l)`.
    pub model: Sbcd,
    /// Names of the ends, in layout order (e.g. `right_foot`, `left_foot`).
    pub end_names: Vec<String>,
    /// Contact schedule: per interval, per end, the surface index or `None` (swing).
    pub contacts: ContactSequence,
    /// Contact surfaces, indexed by `contacts`.
    pub surfaces: Vec<Surface>,
    /// Per end, the size of the box drawn for it (m): fore/aft, lateral,
    /// height in the end's frame; the box's bottom face is centred on the
    /// end's position.
    pub foot_sizes: Vec<Vector3<f64>>,
    /// Length of a force arrow per newton (m/N).
    pub force_scale: f64,
    /// Per end, where its leg is drawn from (hip or shoulder): base frame,
    /// relative to the CoM (m).
    pub hips: Vec<Vector3<f64>>,
    /// Size of the base's box in the animation (m): fore/aft, lateral, height.
    pub body_size: Vector3<f64>,
    /// Length of a leg (m), from its hip down to the end: sets the
    /// animation camera's distance.
    pub leg_length: f64,
    /// The box the iteration log's camera frames, `[min, max]` (world, m):
    /// the CoM and the footholds of a plan ([`Self::with_extent_of`]).
    pub extent: [Vector3<f64>; 2],
}

impl SceneConfig {
    /// A scene with the default look, for legs of the seed robot's length
    /// ([`SEED_LEG_LENGTH`]) from the CoM: a 0.2 × 0.1 × 0.03 m sole (the
    /// seed robot's centre-of-pressure range), the robot's weight drawn as
    /// an arrow [`WEIGHT_ARROW_LEGS`] of a leg long ([`Self::force_scale_for`]),
    /// a 0.2 × 0.3 × 0.3 m base; swings follow the model's lifted path.
    pub fn new(
        model: Sbcd,
        end_names: Vec<String>,
        contacts: ContactSequence,
        surfaces: Vec<Surface>,
    ) -> Self {
        let robot = model.robot();
        let force_scale = Self::force_scale_for(robot.mass * robot.gravity, SEED_LEG_LENGTH);
        let hips = vec![Vector3::zeros(); end_names.len()];
        let foot_sizes = vec![Vector3::new(0.2, 0.1, 0.03); end_names.len()];
        Self {
            model,
            end_names,
            contacts,
            surfaces,
            foot_sizes,
            force_scale,
            hips,
            body_size: Vector3::new(0.2, 0.3, 0.3),
            leg_length: SEED_LEG_LENGTH,
            extent: [Vector3::new(-0.5, -0.5, 0.0), Vector3::new(0.5, 0.5, 1.0)],
        }
    }

    /// This scene with its [`Self::extent`] around the CoM at every knot of
    /// `states` and every foothold of an end (its position at a knot where
    /// it touches a surface); unchanged if none is finite.
    pub fn with_extent_of(mut self, states: &[nalgebra::DVector<f64>]) -> Self {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut add = |p: Vector3<f64>| {
            if p.iter().all(|x| x.is_finite()) {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        };
        for (k, x) in states.iter().enumerate() {
            if x.len() != self.model.layout().nx() {
                continue;
            }
            let x = StateView::new(x.as_slice());
            add(x.com());
            for l in 0..self.n_ends() {
                if self.touching(k, l).is_some() {
                    add(x.end_position(l));
                }
            }
        }
        if lo.x <= hi.x {
            self.extent = [lo, hi];
        }
        self
    }

    /// The scene of a problem, drawn from its robot: the legs start at the
    /// centres of the ends' kinematic boxes at CoM height (the robot file's
    /// `box_min`/`box_max`), the leg length is the deepest box centre below
    /// the CoM and sets the force scale, the base box spans the hips, and
    /// each end's box spans its centre-of-pressure ranges (at least
    /// [`MIN_FOOT`] wide, 3 cm high).
    pub fn from_problem(problem: &SbcdProblem) -> Self {
        let definition = problem.definition();
        let mut scene = Self::new(
            problem.model().clone(),
            definition.ends.iter().map(|e| e.name.clone()).collect(),
            definition.contacts.clone(),
            definition.surfaces.clone(),
        );
        scene.foot_sizes = definition
            .ends
            .iter()
            .map(|e| {
                let side = |range: [f64; 2]| (range[1] - range[0]).max(MIN_FOOT);
                Vector3::new(side(e.cop_x), side(e.cop_y), 0.03)
            })
            .collect();
        let centres: Vec<Vector3<f64>> = definition
            .ends
            .iter()
            .map(|e| 0.5 * (e.box_min + e.box_max))
            .collect();
        scene.hips = centres
            .iter()
            .map(|c| Vector3::new(c.x, c.y, 0.0))
            .collect();
        let leg = centres.iter().map(|c| -c.z).fold(0.0, f64::max);
        if leg > 0.0 {
            let robot = problem.model().robot();
            scene.force_scale = Self::force_scale_for(robot.mass * robot.gravity, leg);
            scene.leg_length = leg;
        }
        let spread = |a: usize| {
            scene
                .hips
                .iter()
                .map(|h| 2.0 * h[a].abs())
                .fold(0.0, f64::max)
        };
        scene.body_size = Vector3::new(spread(0) + 0.2, spread(1) + 0.1, 0.25);
        let (states, _) = problem.reference_guess();
        scene.with_extent_of(&states)
    }

    /// The force scale (m/N) that draws the robot's weight `weight` (N) as
    /// an arrow [`WEIGHT_ARROW_LEGS`] of a leg of length `leg` (m) long.
    pub fn force_scale_for(weight: f64, leg: f64) -> f64 {
        WEIGHT_ARROW_LEGS * leg / weight
    }

    /// Whether end `l` touches a surface in some interval (an end that
    /// never does is not drawn).
    pub fn ever_in_contact(&self, l: usize) -> bool {
        self.contacts
            .rows
            .iter()
            .any(|row| row.get(l).copied().flatten().is_some())
    }

    /// Number of ends.
    pub fn n_ends(&self) -> usize {
        self.end_names.len()
    }

    /// Checks every field; errors name the field and its value.
    pub fn validate(&self) -> Result<(), McapLogError> {
        fn bad(
            field: impl Into<String>,
            value: impl ToString,
            reason: &'static str,
        ) -> McapLogError {
            McapLogError::InvalidScene {
                field: field.into(),
                value: value.to_string(),
                reason,
            }
        }
        if self.end_names.len() != self.model.layout().n_ends {
            return Err(bad(
                "end_names",
                format!("{} names", self.end_names.len()),
                "needs one name per end of the model",
            ));
        }
        if self.end_names.is_empty() {
            return Err(bad("end_names", "[]", "needs at least one end"));
        }
        for (k, row) in self.contacts.rows.iter().enumerate() {
            if row.len() != self.end_names.len() {
                return Err(bad(
                    format!("contacts[{k}]"),
                    format!("{} entries", row.len()),
                    "needs one entry per end",
                ));
            }
            for (l, c) in row.iter().enumerate() {
                if let Some(i) = c
                    && *i >= self.surfaces.len()
                {
                    return Err(bad(
                        format!("contacts[{k}][{l}]"),
                        i,
                        "names a surface that does not exist",
                    ));
                }
            }
        }
        for (i, s) in self.surfaces.iter().enumerate() {
            if !s.origin.iter().all(|x| x.is_finite()) {
                return Err(bad(
                    format!("surfaces[{i}].origin"),
                    s.origin.transpose(),
                    "must be finite",
                ));
            }
            // As sbcd_ocp::SbcdProblem requires: the surface frame assumes it.
            let n = s.normal.norm();
            if !(n.is_finite() && (n - 1.0).abs() <= 1e-6) {
                return Err(bad(
                    format!("surfaces[{i}].normal"),
                    s.normal.transpose(),
                    "must be a unit vector",
                ));
            }
        }
        if self.foot_sizes.len() != self.end_names.len() {
            return Err(bad(
                "foot_sizes",
                format!("{} sizes", self.foot_sizes.len()),
                "needs one size per end",
            ));
        }
        if let Some((l, size)) = self
            .foot_sizes
            .iter()
            .enumerate()
            .find(|(_, size)| !size.iter().all(|x| x.is_finite() && *x > 0.0))
        {
            return Err(bad(
                format!("foot_sizes[{l}]"),
                size.transpose(),
                "must be finite and positive",
            ));
        }
        if !(self.force_scale.is_finite() && self.force_scale > 0.0) {
            return Err(bad(
                "force_scale",
                self.force_scale,
                "must be finite and positive",
            ));
        }
        if self.hips.len() != self.end_names.len() {
            return Err(bad(
                "hips",
                format!("{} hips", self.hips.len()),
                "needs one hip per end",
            ));
        }
        if let Some((l, h)) = self
            .hips
            .iter()
            .enumerate()
            .find(|(_, h)| !h.iter().all(|x| x.is_finite()))
        {
            return Err(bad(format!("hips[{l}]"), h.transpose(), "must be finite"));
        }
        if !self.body_size.iter().all(|x| x.is_finite() && *x > 0.0) {
            return Err(bad(
                "body_size",
                self.body_size.transpose(),
                "must be finite and positive",
            ));
        }
        if !(self.leg_length.is_finite() && self.leg_length > 0.0) {
            return Err(bad(
                "leg_length",
                self.leg_length,
                "must be finite and positive",
            ));
        }
        if let Some(v) = self
            .extent
            .iter()
            .find(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(bad("extent", v.transpose(), "must be finite"));
        }
        Ok(())
    }

    /// Contact of end `l` during interval `k` (the last interval's for the
    /// terminal knot; `None` when there is no interval at all).
    pub(crate) fn contact(&self, k: usize, l: usize) -> Option<usize> {
        let rows = &self.contacts.rows;
        let row = rows.get(k).or_else(|| rows.last())?;
        row.get(l).copied().flatten()
    }

    /// The surface end `l` touches at knot `k`: interval `k`'s, else interval
    /// `k − 1`'s (a knot where a swing starts or ends is on the ground).
    pub(crate) fn touching(&self, k: usize, l: usize) -> Option<usize> {
        let during = |i: usize| {
            self.contacts
                .rows
                .get(i)
                .and_then(|row| row.get(l).copied().flatten())
        };
        during(k).or_else(|| k.checked_sub(1).and_then(during))
    }
}

/// The length of the seed robot's legs (m): the depth of its kinematic
/// boxes' centres below the CoM.
pub const SEED_LEG_LENGTH: f64 = 0.7;
/// The robot's weight is drawn as an arrow this fraction of a leg long: the
/// largest forces of the scenes (about 2.3 m g, the backflip's take-off)
/// stay shorter than a leg.
pub const WEIGHT_ARROW_LEGS: f64 = 0.35;
/// The smallest side of a drawn foot (m): a point foot is still seen.
pub const MIN_FOOT: f64 = 0.06;

/// The drawn part of a surface: a rectangle in its plane, in the surface
/// frame's x and y ([`Surface::frame`]) around its origin (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SurfacePatch {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

/// How far a patch reaches beyond the outermost contact point (m).
const PATCH_MARGIN: f64 = 0.3;
/// Side of the patch of a surface that nothing touches (m).
const LONE_PATCH: f64 = 1.0;

/// One patch per surface covering every contact of `states` with it
/// (both knots of each stance interval), fixed for a whole file so the
/// ground does not move.
pub(crate) fn surface_patches(
    config: &SceneConfig,
    states: &[nalgebra::DVector<f64>],
) -> Vec<SurfacePatch> {
    let frames: Vec<_> = config.surfaces.iter().map(|s| s.frame()).collect();
    let mut bounds = vec![[[f64::INFINITY; 2], [f64::NEG_INFINITY; 2]]; config.surfaces.len()];
    for (k, x) in states.iter().enumerate() {
        let x = StateView::new(x.as_slice());
        for l in 0..config.n_ends() {
            let Some(i) = config.touching(k, l) else {
                continue;
            };
            let local = frames[i].transpose() * (x.end_position(l) - config.surfaces[i].origin);
            if !(local.x.is_finite() && local.y.is_finite()) {
                continue;
            }
            let [lo, hi] = &mut bounds[i];
            for a in 0..2 {
                lo[a] = lo[a].min(local[a]);
                hi[a] = hi[a].max(local[a]);
            }
        }
    }
    let widest = config
        .foot_sizes
        .iter()
        .map(|size| size.x.max(size.y))
        .fold(0.0, f64::max);
    let reach = PATCH_MARGIN + 0.5 * widest;
    bounds
        .into_iter()
        .map(|[lo, hi]| {
            if lo[0] <= hi[0] {
                SurfacePatch {
                    min: [lo[0] - reach, lo[1] - reach],
                    max: [hi[0] + reach, hi[1] + reach],
                }
            } else {
                let h = 0.5 * LONE_PATCH;
                SurfacePatch {
                    min: [-h, -h],
                    max: [h, h],
                }
            }
        })
        .collect()
}

/// RGBA, each in [0, 1].
pub(crate) type Rgba = [f64; 4];

const END_COLOURS: [[f64; 3]; 6] = [
    [0.85, 0.25, 0.2],
    [0.2, 0.45, 0.85],
    [0.2, 0.7, 0.3],
    [0.6, 0.3, 0.75],
    [0.9, 0.6, 0.1],
    [0.2, 0.7, 0.7],
];
const COM_COLOUR: Rgba = [1.0, 0.55, 0.0, 1.0];
/// Light grey: unlike the ends' hues, the viewer's frame axes (red, green,
/// blue) and its frame links (yellow).
const FORCE_COLOUR: Rgba = [0.9, 0.9, 0.92, 1.0];
const SURFACE_COLOUR: Rgba = [0.42, 0.42, 0.45, 1.0];
/// Blocks (steps, platforms) in two shades, so that neighbours read apart.
const BLOCK_COLOURS: [Rgba; 2] = [[0.5, 0.5, 0.55, 1.0], [0.6, 0.6, 0.64, 1.0]];
/// Walls are see-through: a wall between the camera and the robot must not
/// hide it.
const WALL_COLOUR: Rgba = [0.55, 0.55, 0.6, 0.4];
const RAIL_COLOUR: Rgba = [0.8, 0.65, 0.35, 1.0];
const BODY_COLOUR: Rgba = [0.7, 0.7, 0.75, 0.5];
const TEXT_COLOUR: Rgba = [1.0, 1.0, 1.0, 1.0];

/// Colours of end `l`: its box on the ground (its own hue), its box in the
/// air and its swing path (pale). Opaque, as Foxglove draws translucent
/// shapes in an unstable order.
pub(crate) fn end_colours(l: usize) -> [Rgba; 2] {
    let [r, g, b] = END_COLOURS[l % END_COLOURS.len()];
    let pale = |c: f64| 0.55 + 0.45 * c;
    [[r, g, b, 1.0], [pale(r), pale(g), pale(b), 1.0]]
}

/// One end's box.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Foot {
    pub end: usize,
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    /// The surface the end touches, or `None` in the air.
    pub contact: Option<usize>,
}

/// One force arrow from a contact point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Force {
    pub end: usize,
    pub origin: Vector3<f64>,
    pub force: Vector3<f64>,
}

/// The shapes of one scene, in buffers reused from message to message; an
/// empty part is left out of the message.
#[derive(Debug, Default)]
pub(crate) struct SceneDraw {
    /// CoM path (line strip).
    pub com_path: Vec<Vector3<f64>>,
    /// CoM markers (spheres).
    pub com_points: Vec<Vector3<f64>>,
    /// Base box (animation only): CoM position and base orientation.
    pub body: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    pub feet: Vec<Foot>,
    /// Swing paths: end and a straight piece of its lifted path.
    pub swings: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
    pub forces: Vec<Force>,
    /// Legs: end, hip (world) and end position.
    pub legs: Vec<(usize, Vector3<f64>, Vector3<f64>)>,
    /// Where each end's name is written: end and anchor.
    pub end_labels: Vec<(usize, Vector3<f64>)>,
    /// Label text (lines separated by `\n`), its anchor (its centre) and
    /// its size: a line's height in the world (m), or `None` for 14 pixels
    /// on screen at any distance.
    pub label: String,
    pub label_at: Vector3<f64>,
    pub label_font: Option<f64>,
}

impl SceneDraw {
    pub fn clear(&mut self) {
        self.com_path.clear();
        self.com_points.clear();
        self.body = None;
        self.feet.clear();
        self.swings.clear();
        self.forces.clear();
        self.legs.clear();
        self.end_labels.clear();
        self.label.clear();
        self.label_at = Vector3::zeros();
        self.label_font = None;
    }

    /// Adds end `l`'s box unless it repeats the end's previous box (same
    /// pose and contact): a foot standing still is drawn once.
    pub fn push_foot(&mut self, foot: Foot) {
        let repeat = self
            .feet
            .iter()
            .rev()
            .find(|f| f.end == foot.end)
            .is_some_and(|f| {
                f.contact == foot.contact
                    && (f.position - foot.position).amax() < 1e-6
                    && f.orientation.angle_to(&foot.orientation) < 1e-6
            });
        if !repeat {
            self.feet.push(foot);
        }
    }
}

/// A scene's fixed parts: which ends are drawn, their entity ids, names
/// and colours.
#[derive(Debug, Default)]
pub(crate) struct SceneStyle {
    /// Per end: whether it is drawn (it touches a surface at some time).
    shown: Vec<bool>,
    /// Per end: colour on the ground, in the air.
    end_colours: Vec<[Rgba; 2]>,
    /// Per end: `feet/<name>`, `swings/<name>`, `forces/<name>` and `legs/<name>`.
    end_ids: Vec<[String; 4]>,
}

impl SceneStyle {
    pub fn new(config: &SceneConfig) -> Self {
        Self {
            shown: (0..config.n_ends())
                .map(|l| config.ever_in_contact(l))
                .collect(),
            end_colours: (0..config.n_ends()).map(end_colours).collect(),
            end_ids: config
                .end_names
                .iter()
                .map(|n| ["feet", "swings", "forces", "legs"].map(|kind| format!("{kind}/{n}")))
                .collect(),
        }
    }
}

/// A line primitive of `kind` with no points yet, reusing the entity's
/// first line (and its buffers).
fn line<'e>(
    e: &'e mut SceneEntity,
    kind: LineType,
    thickness: f64,
    c: &Rgba,
) -> &'e mut Vec<Point3> {
    let line: &mut LinePrimitive = &mut slots(&mut e.lines, 1)[0];
    line.r#type = kind as i32;
    line.pose = identity_pose();
    line.thickness = thickness;
    line.scale_invariant = false;
    line.points.clear();
    line.color = color(c);
    line.colors.clear();
    line.indices.clear();
    &mut line.points
}

fn cube(
    c: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
    size: &Vector3<f64>,
    colour: &Rgba,
) -> CubePrimitive {
    CubePrimitive {
        pose: pose(c, q),
        size: Some(vector(size)),
        color: color(colour),
    }
}

/// Fills `text` as a billboard label at `at`, `font` pixels high on
/// screen, or `world_font` m high in the world if given.
fn text(
    text: &mut TextPrimitive,
    at: &Vector3<f64>,
    (font, world_font): (f64, Option<f64>),
    colour: &Rgba,
    words: &str,
) {
    text.pose = pose(at, &UnitQuaternion::identity());
    text.billboard = true;
    text.font_size = world_font.unwrap_or(font);
    text.scale_invariant = world_font.is_none();
    text.color = color(colour);
    text.text.clear();
    text.text.push_str(words);
}

/// A prism over a convex polygon as one triangle list: the top face as a
/// fan, the bottom face and the sides.
fn prism_triangles(points: &mut Vec<Point3>, top: &[Vector3<f64>], depth: &Vector3<f64>) {
    let n = top.len();
    let bottom = |i: usize| top[i] + depth;
    let fans = (1..n.saturating_sub(1)).flat_map(|i| {
        [
            top[0],
            top[i],
            top[i + 1],
            bottom(0),
            bottom(i + 1),
            bottom(i),
        ]
    });
    let sides = (0..n).flat_map(|i| {
        let j = (i + 1) % n;
        [top[i], bottom(i), bottom(j), top[i], bottom(j), top[j]]
    });
    points.extend(fans.chain(sides).map(|p| point(&p)));
}

/// Rotation taking `from` (unit) onto the direction of `to`.
fn rotation_onto(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    flip_axis: &Vector3<f64>,
) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        if from.dot(to) < 0.0 {
            UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_unchecked(*flip_axis),
                std::f64::consts::PI,
            )
        } else {
            UnitQuaternion::identity()
        }
    })
}

/// Forces below this magnitude get no arrow (N).
const MIN_ARROW_FORCE: f64 = 1e-3;

/// Adds the surfaces' solids as the entities `surfaces` (boxes), `rails`
/// (cylinders) and `surface_prisms` (triangles), each only if it has one.
fn add_solids(b: &mut SceneBuilder, solids: &[Solid]) {
    if solids.iter().any(|s| matches!(s, Solid::Box { .. })) {
        let e = b.entity("surfaces", Primitive::Cubes);
        for s in solids {
            if let Solid::Box {
                centre,
                orientation,
                size,
                kind,
            } = s
            {
                let colour = match kind {
                    SolidKind::Ground => &SURFACE_COLOUR,
                    SolidKind::Block(odd) => &BLOCK_COLOURS[usize::from(*odd)],
                    SolidKind::Wall => &WALL_COLOUR,
                };
                e.cubes.push(cube(centre, orientation, size, colour));
            }
        }
    }
    if solids.iter().any(|s| matches!(s, Solid::Bar { .. })) {
        let e = b.entity("rails", Primitive::Cylinders);
        for s in solids {
            if let Solid::Bar {
                centre,
                orientation,
                diameter,
                length,
            } = s
            {
                e.cylinders.push(CylinderPrimitive {
                    pose: pose(centre, orientation),
                    size: Some(vector(&Vector3::new(*diameter, *diameter, *length))),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: color(&RAIL_COLOUR),
                });
            }
        }
    }
    let prisms = solids
        .iter()
        .filter(|s| matches!(s, Solid::Prism { .. }))
        .count();
    if prisms > 0 {
        let e = b.entity("surface_prisms", Primitive::Triangles);
        let lists = slots(&mut e.triangles, prisms);
        let tops = solids.iter().filter_map(|s| match s {
            Solid::Prism { top, depth } => Some((top, depth)),
            _ => None,
        });
        for (list, (top, depth)) in lists.iter_mut().zip(tops) {
            list.pose = identity_pose();
            list.points.clear();
            prism_triangles(&mut list.points, top, depth);
            list.color = color(&BLOCK_COLOURS[0]);
            list.colors.clear();
            list.indices.clear();
        }
    }
}

/// Fills a whole `foxglove.SceneUpdate`: it first deletes every entity of
/// its topic, then draws the surfaces' `solids` (if given) and the
/// non-empty parts of `draw` as the entities `surfaces`, `rails`,
/// `surface_prisms`, `com_path`, `com`, `body`, `feet/<end>`,
/// `swings/<end>`, `legs/<end>`, `forces/<end>`, `end_names` and `label`.
/// An end that never touches a surface is left out.
pub(crate) fn fill_scene_update<'b>(
    b: &'b mut SceneBuilder,
    config: &SceneConfig,
    style: &SceneStyle,
    solids: Option<&[Solid]>,
    draw: &SceneDraw,
    stamp_ns: u64,
) -> &'b SceneUpdate {
    b.begin(stamp_ns);
    if let Some(solids) = solids {
        add_solids(b, solids);
    }

    if !draw.com_path.is_empty() {
        let e = b.entity("com_path", Primitive::Lines);
        let points = line(e, LineType::LineStrip, 0.01, &COM_COLOUR);
        points.extend(draw.com_path.iter().map(point));
    }

    if !draw.com_points.is_empty() {
        let e = b.entity("com", Primitive::Spheres);
        let size = Vector3::repeat(0.035);
        e.spheres
            .extend(draw.com_points.iter().map(|p| SpherePrimitive {
                pose: pose(p, &UnitQuaternion::identity()),
                size: Some(vector(&size)),
                color: color(&COM_COLOUR),
            }));
    }

    if let Some((p, q)) = &draw.body {
        let e = b.entity("body", Primitive::Cubes);
        e.cubes.push(cube(p, q, &config.body_size, &BODY_COLOUR));
    }

    for (l, [feet_id, swings_id, forces_id, legs_id]) in style.end_ids.iter().enumerate() {
        if !style.shown[l] {
            continue;
        }
        let half_up = Vector3::new(0.0, 0.0, 0.5 * config.foot_sizes[l].z);
        let [ground, air] = &style.end_colours[l];
        if draw.legs.iter().any(|leg| leg.0 == l) {
            let e = b.entity(legs_id, Primitive::Lines);
            let points = line(e, LineType::LineList, 0.012, ground);
            for (_, hip, end) in draw.legs.iter().filter(|leg| leg.0 == l) {
                points.extend([point(hip), point(end)]);
            }
        }
        if draw.feet.iter().any(|f| f.end == l) {
            let e = b.entity(feet_id, Primitive::Cubes);
            for f in draw.feet.iter().filter(|f| f.end == l) {
                let centre = f.position + f.orientation * half_up;
                let colour = if f.contact.is_some() { ground } else { air };
                e.cubes
                    .push(cube(&centre, &f.orientation, &config.foot_sizes[l], colour));
            }
        }
        if draw.swings.iter().any(|s| s.0 == l) {
            let e = b.entity(swings_id, Primitive::Lines);
            let points = line(e, LineType::LineList, 0.008, air);
            for (_, from, to) in draw.swings.iter().filter(|s| s.0 == l) {
                points.extend([point(&(from + half_up)), point(&(to + half_up))]);
            }
        }
        let drawn = |f: &&Force| {
            let magnitude = f.force.norm();
            f.end == l && magnitude.is_finite() && magnitude > MIN_ARROW_FORCE
        };
        if draw.forces.iter().any(|f| drawn(&f)) {
            let e = b.entity(forces_id, Primitive::Arrows);
            for f in draw.forces.iter().filter(drawn) {
                let length = f.force.norm() * config.force_scale;
                let head = (0.3 * length).min(0.05);
                let q = rotation_onto(&Vector3::x(), &f.force, &Vector3::z());
                e.arrows.push(ArrowPrimitive {
                    pose: pose(&f.origin, &q),
                    shaft_length: length - head,
                    shaft_diameter: 0.012,
                    head_length: head,
                    head_diameter: 0.03,
                    color: color(&FORCE_COLOUR),
                });
            }
        }
    }

    let named = |at: &&(usize, Vector3<f64>)| style.shown[at.0];
    let names = draw.end_labels.iter().filter(named).count();
    if names > 0 {
        let e = b.entity("end_names", Primitive::Texts);
        let texts = slots(&mut e.texts, names);
        for (t, (l, at)) in texts.iter_mut().zip(draw.end_labels.iter().filter(named)) {
            let colour = &style.end_colours[*l][1];
            text(t, at, (13.0, None), colour, &config.end_names[*l]);
        }
    }

    if !draw.label.is_empty() {
        let e = b.entity("label", Primitive::Texts);
        let t = &mut slots(&mut e.texts, 1)[0];
        let size = (14.0, draw.label_font);
        text(t, &draw.label_at, size, &TEXT_COLOUR, &draw.label);
    }

    b.finish()
}
