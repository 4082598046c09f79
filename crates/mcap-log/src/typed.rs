//! The well-known messages as the Foxglove SDK's typed structs
//! ([`foxglove::messages`]), protobuf-encoded with the SDK's schemas (a
//! `FileDescriptorSet` per message type), and the custom messages' JSON
//! schemas: what a channel carries ([`ChannelSchema`]).
//!
//! The structs are kept from message to message and filled in place
//! ([`SceneBuilder`] reuses its entities and their primitives), so once
//! they have grown to size, building and encoding a message allocates
//! nothing. Geometry is written as it is, in double precision; a
//! non-finite coordinate is written as 0 (the log's policy,
//! [`crate::NON_FINITE_POLICY`]).

use foxglove::messages::{
    Color, Point3, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp,
    scene_entity_deletion,
};
use foxglove::{Encode, Schema};
use nalgebra::{UnitQuaternion, Vector3};

/// A channel's schema and the encoding of its messages.
#[derive(Debug, Clone)]
pub(crate) struct ChannelSchema {
    pub schema: Schema,
    /// `protobuf` or `json`.
    pub message_encoding: &'static str,
}

impl ChannelSchema {
    /// A well-known message type's protobuf schema, from the SDK.
    pub fn typed<T: Encode>() -> Self {
        Self {
            schema: T::get_schema().expect("the SDK's well-known messages have a schema"),
            message_encoding: "protobuf",
        }
    }

    /// A custom message's JSON Schema (`text`), titled `name`.
    pub fn json(name: &str, text: &'static str) -> Self {
        Self {
            schema: Schema::new(name, "jsonschema", text.as_bytes()),
            message_encoding: "json",
        }
    }
}

/// Encodes `message` into `buf` (emptied first, capacity kept).
pub(crate) fn encode_into<T: Encode>(message: &T, buf: &mut Vec<u8>) {
    buf.clear();
    // A Vec grows to any message: encoding into it cannot run out of room.
    let _ = message.encode(buf);
}

/// `x`, or 0 if it is not finite.
fn finite(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

/// A log time in nanoseconds as a Foxglove time (seconds saturate in 2106).
pub(crate) fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

pub(crate) fn vector(v: &Vector3<f64>) -> foxglove::messages::Vector3 {
    foxglove::messages::Vector3 {
        x: finite(v.x),
        y: finite(v.y),
        z: finite(v.z),
    }
}

pub(crate) fn point(v: &Vector3<f64>) -> Point3 {
    Point3 {
        x: finite(v.x),
        y: finite(v.y),
        z: finite(v.z),
    }
}

/// Foxglove's quaternion order is x, y, z, w.
pub(crate) fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: finite(q.i),
        y: finite(q.j),
        z: finite(q.k),
        w: finite(q.w),
    }
}

pub(crate) fn pose(p: &Vector3<f64>, q: &UnitQuaternion<f64>) -> Option<Pose> {
    Some(Pose {
        position: Some(vector(p)),
        orientation: Some(quaternion(q)),
    })
}

/// The identity pose (the primitive's points are in the entity's frame).
pub(crate) fn identity_pose() -> Option<Pose> {
    pose(&Vector3::zeros(), &UnitQuaternion::identity())
}

/// RGBA, each in [0, 1].
pub(crate) fn color(c: &[f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

/// The primitive kinds of an entity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Primitive {
    Arrows,
    Cubes,
    Spheres,
    Cylinders,
    Lines,
    Triangles,
    Texts,
}

/// The first `n` elements of `items`, reused as they are (the caller
/// overwrites them) and made as needed.
pub(crate) fn slots<T: Default>(items: &mut Vec<T>, n: usize) -> &mut [T] {
    items.truncate(n);
    items.resize_with(n, T::default);
    items
}

/// A `foxglove.SceneUpdate` filled in place, message after message: it
/// deletes every entity of its topic, then draws the entities added since
/// [`SceneBuilder::begin`]. Entities left over from a longer message are
/// kept aside for the next one, with their buffers.
#[derive(Debug, Default)]
pub(crate) struct SceneBuilder {
    message: SceneUpdate,
    spare: Vec<SceneEntity>,
    used: usize,
    stamp: Option<Timestamp>,
}

impl SceneBuilder {
    /// Starts a message at `stamp_ns`: one deletion of every entity, no entity.
    pub fn begin(&mut self, stamp_ns: u64) {
        self.stamp = Some(timestamp(stamp_ns));
        self.message.entities.append(&mut self.spare);
        self.used = 0;
        let deletion: &mut SceneEntityDeletion = &mut slots(&mut self.message.deletions, 1)[0];
        deletion.timestamp = self.stamp;
        deletion.r#type = scene_entity_deletion::Type::All as i32;
        deletion.id.clear();
    }

    /// Adds the entity `id` in frame `world` (zero lifetime: kept until the
    /// next message deletes it), holding primitives of `kind` only. Its
    /// `kind` list is left for the caller to fill: emptied for the kinds
    /// without buffers of their own, kept as it was (to be overwritten
    /// through [`slots`]) for lines, triangles and texts.
    pub fn entity(&mut self, id: &str, kind: Primitive) -> &mut SceneEntity {
        if self.used == self.message.entities.len() {
            self.message.entities.push(SceneEntity::default());
        }
        let e = &mut self.message.entities[self.used];
        self.used += 1;
        e.timestamp = self.stamp;
        e.frame_id.clear();
        e.frame_id.push_str(crate::WORLD_FRAME);
        e.id.clear();
        e.id.push_str(id);
        e.lifetime = Some(foxglove::messages::Duration::default());
        e.frame_locked = false;
        e.metadata.clear();
        e.arrows.clear();
        e.cubes.clear();
        e.spheres.clear();
        e.cylinders.clear();
        e.models.clear();
        if kind != Primitive::Lines {
            e.lines.clear();
        }
        if kind != Primitive::Triangles {
            e.triangles.clear();
        }
        if kind != Primitive::Texts {
            e.texts.clear();
        }
        e
    }

    /// Ends the message: the entities added since [`SceneBuilder::begin`].
    pub fn finish(&mut self) -> &SceneUpdate {
        self.spare.extend(self.message.entities.drain(self.used..));
        &self.message
    }
}
