//! What a scene shows and how it is written as a `foxglove.SceneUpdate`.

use nalgebra::{UnitQuaternion, Vector3};
use sbcd_model::Sbcd;
use sbcd_ocp::{ContactSequence, SbcdProblem, Surface};

use crate::McapLogError;
use crate::json::JsonWriter;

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
    /// Size of the box drawn for each end (m): fore/aft, lateral, height in
    /// the end's frame; the box's bottom face is centred on the end's position.
    pub foot_size: Vector3<f64>,
    /// Length of a force arrow per newton (m/N).
    pub force_scale: f64,
    /// Peak height of a swing foot's arc in the animation (m).
    pub swing_height: f64,
}

impl SceneConfig {
    /// A scene with the default look: a 0.2 × 0.1 × 0.03 m sole (the seed
    /// robot's centre-of-pressure range), 4 mm per newton of force
    /// (m g ≈ 0.4 m for 10 kg) and 5 cm swing arcs.
    pub fn new(
        model: Sbcd,
        end_names: Vec<String>,
        contacts: ContactSequence,
        surfaces: Vec<Surface>,
    ) -> Self {
        Self {
            model,
            end_names,
            contacts,
            surfaces,
            foot_size: Vector3::new(0.2, 0.1, 0.03),
            force_scale: 0.004,
            swing_height: 0.05,
        }
    }

    /// The scene of a problem: its model, end names, contact schedule and
    /// surfaces; the foot box spans the widest centre-of-pressure ranges of
    /// the ends (3 cm high).
    pub fn from_problem(problem: &SbcdProblem) -> Self {
        let definition = problem.definition();
        let mut scene = Self::new(
            problem.model().clone(),
            definition.ends.iter().map(|e| e.name.clone()).collect(),
            definition.contacts.clone(),
            definition.surfaces.clone(),
        );
        let (mut length, mut width) = (0.0f64, 0.0f64);
        for e in &definition.ends {
            length = length.max(e.cop_x[1] - e.cop_x[0]);
            width = width.max(e.cop_y[1] - e.cop_y[0]);
        }
        if length > 0.0 && width > 0.0 {
            scene.foot_size = Vector3::new(length, width, 0.03);
        }
        scene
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
            let n = s.normal.norm();
            if !(n.is_finite() && n > 1e-12) {
                return Err(bad(
                    format!("surfaces[{i}].normal"),
                    s.normal.transpose(),
                    "must be finite and non-zero",
                ));
            }
        }
        if !self.foot_size.iter().all(|x| x.is_finite() && *x > 0.0) {
            return Err(bad(
                "foot_size",
                self.foot_size.transpose(),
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
        if !(self.swing_height.is_finite() && self.swing_height >= 0.0) {
            return Err(bad(
                "swing_height",
                self.swing_height,
                "must be finite and non-negative",
            ));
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
const FORCE_COLOUR: Rgba = [0.95, 0.85, 0.1, 0.95];
const SURFACE_COLOUR: Rgba = [0.55, 0.55, 0.55, 0.6];
const BODY_COLOUR: Rgba = [0.7, 0.7, 0.75, 0.5];
const TEXT_COLOUR: Rgba = [1.0, 1.0, 1.0, 1.0];

/// Colour of end `l`'s box: the end's own hue, solid in contact, pale and
/// translucent in swing.
pub(crate) fn foot_colour(l: usize, in_contact: bool) -> Rgba {
    let [r, g, b] = END_COLOURS[l % END_COLOURS.len()];
    if in_contact {
        [r, g, b, 0.95]
    } else {
        [0.6 + 0.4 * r, 0.6 + 0.4 * g, 0.6 + 0.4 * b, 0.35]
    }
}

/// One end's box.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Foot {
    pub end: usize,
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    /// The surface the end touches, or `None` in swing.
    pub contact: Option<usize>,
}

/// One force arrow from a contact point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Force {
    pub end: usize,
    pub origin: Vector3<f64>,
    pub force: Vector3<f64>,
}

/// The shapes of one scene, in buffers reused from message to message.
#[derive(Debug, Default)]
pub(crate) struct SceneDraw {
    /// CoM path (line strip).
    pub com_path: Vec<Vector3<f64>>,
    /// CoM markers (spheres).
    pub com_points: Vec<Vector3<f64>>,
    /// Base box (animation only): CoM position and base orientation.
    pub body: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    pub feet: Vec<Foot>,
    pub forces: Vec<Force>,
    /// Label text and its anchor.
    pub label: String,
    pub label_at: Vector3<f64>,
}

impl SceneDraw {
    pub fn clear(&mut self) {
        self.com_path.clear();
        self.com_points.clear();
        self.body = None;
        self.feet.clear();
        self.forces.clear();
        self.label.clear();
        self.label_at = Vector3::zeros();
    }
}

/// Cached JSON fragments of a scene: colours, escaped entity ids.
#[derive(Debug, Default)]
pub(crate) struct SceneFragments {
    /// Per end: colour in contact, colour in swing.
    foot_colours: Vec<(String, String)>,
    /// Per end: `feet/<name>` and `forces/<name>`, JSON-escaped with quotes.
    end_ids: Vec<(String, String)>,
    com: String,
    force: String,
    surface: String,
    body: String,
    text: String,
}

fn colour_literal(c: &Rgba) -> String {
    let mut w = JsonWriter::default();
    w.raw("\"color\":{\"r\":");
    w.fixed6(c[0]);
    w.raw(",\"g\":");
    w.fixed6(c[1]);
    w.raw(",\"b\":");
    w.fixed6(c[2]);
    w.raw(",\"a\":");
    w.fixed6(c[3]);
    w.raw("}");
    String::from_utf8(w.buf).unwrap_or_default()
}

fn quoted(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

impl SceneFragments {
    pub fn new(config: &SceneConfig) -> Self {
        Self {
            foot_colours: (0..config.n_ends())
                .map(|l| {
                    (
                        colour_literal(&foot_colour(l, true)),
                        colour_literal(&foot_colour(l, false)),
                    )
                })
                .collect(),
            end_ids: config
                .end_names
                .iter()
                .map(|n| (quoted(&format!("feet/{n}")), quoted(&format!("forces/{n}"))))
                .collect(),
            com: colour_literal(&COM_COLOUR),
            force: colour_literal(&FORCE_COLOUR),
            surface: colour_literal(&SURFACE_COLOUR),
            body: colour_literal(&BODY_COLOUR),
            text: colour_literal(&TEXT_COLOUR),
        }
    }
}

const PRIMITIVES: [&str; 8] = [
    "arrows",
    "cubes",
    "spheres",
    "cylinders",
    "lines",
    "triangles",
    "texts",
    "models",
];

fn vec3_fields(w: &mut JsonWriter, v: &Vector3<f64>) {
    w.raw("{\"x\":");
    w.fixed6(v.x);
    w.raw(",\"y\":");
    w.fixed6(v.y);
    w.raw(",\"z\":");
    w.fixed6(v.z);
    w.raw("}");
}

/// `"pose":{…}` (Foxglove quaternions are x, y, z, w).
fn pose(w: &mut JsonWriter, p: &Vector3<f64>, q: &UnitQuaternion<f64>) {
    w.raw("\"pose\":{\"position\":");
    vec3_fields(w, p);
    w.raw(",\"orientation\":{\"x\":");
    w.fixed6(q.i);
    w.raw(",\"y\":");
    w.fixed6(q.j);
    w.raw(",\"z\":");
    w.fixed6(q.k);
    w.raw(",\"w\":");
    w.fixed6(q.w);
    w.raw("}}");
}

const IDENTITY_POSE: &str = "\"pose\":{\"position\":{\"x\":0,\"y\":0,\"z\":0},\"orientation\":{\"x\":0,\"y\":0,\"z\":0,\"w\":1}}";

/// Opens an entity (`id` already quoted) and writes its non-primitive
/// fields; zero lifetime keeps it until the next message replaces it.
fn begin_entity(w: &mut JsonWriter, first: bool, quoted_id: &str, stamp_ns: u64) {
    if !first {
        w.raw(",");
    }
    w.raw("{\"timestamp\":{\"sec\":");
    w.uint(stamp_ns / 1_000_000_000);
    w.raw(",\"nsec\":");
    w.uint(stamp_ns % 1_000_000_000);
    w.raw("},\"frame_id\":\"");
    w.raw(crate::WORLD_FRAME);
    w.raw("\",\"id\":");
    w.raw(quoted_id);
    w.raw(",\"lifetime\":{\"sec\":0,\"nsec\":0},\"frame_locked\":false,\"metadata\":[],\"");
}

/// Writes empty arrays for the primitive kinds other than `used` and closes
/// the entity (the `used` array was opened by [`begin_entity`]'s caller).
fn end_entity(w: &mut JsonWriter, used: &str) {
    w.raw("]");
    for kind in PRIMITIVES {
        if kind != used {
            w.raw(",\"");
            w.raw(kind);
            w.raw("\":[]");
        }
    }
    w.raw("}");
}

fn open_primitives(w: &mut JsonWriter, kind: &str) {
    w.raw(kind);
    w.raw("\":[");
}

fn cube(
    w: &mut JsonWriter,
    first: bool,
    c: &Vector3<f64>,
    q: &UnitQuaternion<f64>,
    size: &Vector3<f64>,
    colour: &str,
) {
    w.raw(if first { "{" } else { ",{" });
    pose(w, c, q);
    w.raw(",\"size\":");
    vec3_fields(w, size);
    w.raw(",");
    w.raw(colour);
    w.raw("}");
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

/// Writes a whole `foxglove.SceneUpdate` for `draw`; entity ids are fixed
/// (`surfaces`, `com_path`, `com`, `body`, `feet/<end>`, `forces/<end>`,
/// `label`), so each message replaces the previous one's entities.
/// Geometry is rounded to 1e-6 (µm, µrad).
pub(crate) fn write_scene_update(
    w: &mut JsonWriter,
    config: &SceneConfig,
    fragments: &SceneFragments,
    draw: &SceneDraw,
    stamp_ns: u64,
) {
    w.raw("{\"deletions\":[],\"entities\":[");

    // Ground: a thin slab per surface, top face on the plane, under the ends touching it.
    begin_entity(w, true, "\"surfaces\"", stamp_ns);
    open_primitives(w, "cubes");
    for (i, s) in config.surfaces.iter().enumerate() {
        let n = s.normal.normalize();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        let touching = draw.feet.iter().any(|f| f.contact == Some(i));
        for f in draw
            .feet
            .iter()
            .filter(|f| !touching || f.contact == Some(i))
        {
            lo = lo.inf(&f.position);
            hi = hi.sup(&f.position);
        }
        let (centre, extent) = if lo.iter().chain(hi.iter()).all(|x| x.is_finite()) {
            ((lo + hi) * 0.5, (hi - lo).max())
        } else {
            (s.origin, 0.0)
        };
        let on_plane = centre - n * n.dot(&(centre - s.origin));
        let side = extent + 1.0;
        let thickness = 0.01;
        let q = rotation_onto(&Vector3::z(), &n, &Vector3::x());
        cube(
            w,
            i == 0,
            &(on_plane - n * (0.5 * thickness)),
            &q,
            &Vector3::new(side, side, thickness),
            &fragments.surface,
        );
    }
    end_entity(w, "cubes");

    begin_entity(w, false, "\"com_path\"", stamp_ns);
    open_primitives(w, "lines");
    w.raw("{\"type\":0,"); // LINE_STRIP
    w.raw(IDENTITY_POSE);
    w.raw(",\"thickness\":0.01,\"scale_invariant\":false,\"points\":[");
    for (j, p) in draw.com_path.iter().enumerate() {
        if j > 0 {
            w.raw(",");
        }
        vec3_fields(w, p);
    }
    w.raw("],");
    w.raw(&fragments.com);
    w.raw(",\"colors\":[],\"indices\":[]}");
    end_entity(w, "lines");

    begin_entity(w, false, "\"com\"", stamp_ns);
    open_primitives(w, "spheres");
    for (j, p) in draw.com_points.iter().enumerate() {
        w.raw(if j == 0 {
            "{\"pose\":{\"position\":"
        } else {
            ",{\"pose\":{\"position\":"
        });
        vec3_fields(w, p);
        w.raw(",\"orientation\":{\"x\":0,\"y\":0,\"z\":0,\"w\":1}},\"size\":{\"x\":0.035,\"y\":0.035,\"z\":0.035},");
        w.raw(&fragments.com);
        w.raw("}");
    }
    end_entity(w, "spheres");

    if let Some((p, q)) = &draw.body {
        begin_entity(w, false, "\"body\"", stamp_ns);
        open_primitives(w, "cubes");
        cube(w, true, p, q, &Vector3::new(0.2, 0.3, 0.4), &fragments.body);
        end_entity(w, "cubes");
    }

    let half_up = Vector3::new(0.0, 0.0, 0.5 * config.foot_size.z);
    for (l, (feet_id, forces_id)) in fragments.end_ids.iter().enumerate() {
        begin_entity(w, false, feet_id, stamp_ns);
        open_primitives(w, "cubes");
        let (stance, swing) = &fragments.foot_colours[l];
        for (j, f) in draw.feet.iter().filter(|f| f.end == l).enumerate() {
            let centre = f.position + f.orientation * half_up;
            let colour = if f.contact.is_some() { stance } else { swing };
            cube(
                w,
                j == 0,
                &centre,
                &f.orientation,
                &config.foot_size,
                colour,
            );
        }
        end_entity(w, "cubes");

        begin_entity(w, false, forces_id, stamp_ns);
        open_primitives(w, "arrows");
        let mut first = true;
        for f in draw.forces.iter().filter(|f| f.end == l) {
            let magnitude = f.force.norm();
            if !(magnitude.is_finite() && magnitude > MIN_ARROW_FORCE) {
                continue;
            }
            let length = magnitude * config.force_scale;
            let head = (0.3 * length).min(0.05);
            let q = rotation_onto(&Vector3::x(), &f.force, &Vector3::z());
            w.raw(if first { "{" } else { ",{" });
            first = false;
            pose(w, &f.origin, &q);
            w.raw(",\"shaft_length\":");
            w.fixed6(length - head);
            w.raw(",\"shaft_diameter\":0.012,\"head_length\":");
            w.fixed6(head);
            w.raw(",\"head_diameter\":0.03,");
            w.raw(&fragments.force);
            w.raw("}");
        }
        end_entity(w, "arrows");
    }

    begin_entity(w, false, "\"label\"", stamp_ns);
    open_primitives(w, "texts");
    w.raw("{");
    pose(w, &draw.label_at, &UnitQuaternion::identity());
    w.raw(",\"billboard\":true,\"font_size\":14,\"scale_invariant\":true,");
    w.raw(&fragments.text);
    w.raw(",\"text\":");
    w.string(&draw.label);
    w.raw("}");
    end_entity(w, "texts");

    w.raw("]}");
}
