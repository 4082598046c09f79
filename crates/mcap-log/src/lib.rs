//! MCAP logging of SBCD solves, ready to open in Foxglove.
//!
//! [`McapObserver`] is a [`sbcd_solver::Observer`] that records every solver
//! iteration (iteration 0 is the initial guess) to one MCAP file; the
//! `i`-th iteration is logged at `i ×` [`ITERATION_PERIOD_NS`],
//! each message self-contained. The topics with a well-known Foxglove
//! schema are the Foxglove SDK's typed messages ([`foxglove::messages`]),
//! protobuf-encoded with the SDK's schemas; the solver's own figures are
//! JSON with a JSON Schema of their own:
//!
//! - `/rollout/scene`, `foxglove.SceneUpdate`: the surfaces as solids
//!   fixed by the first iteration (the ground a slab, a step a block down
//!   to the lowest floor, a wall a panel, a rail a bar), the CoM path
//!   (closed-form samples of each interval) and the CoM at every knot,
//!   every end's box where it touches a surface and changes, its lifted
//!   swing paths ([`sbcd_model::swing`]), its leg from the hip at the first and last knot and its name,
//!   the stance forces as arrows from the contact points (length ∝
//!   magnitude, the robot's weight [`WEIGHT_ARROW_LEGS`] of a leg,
//!   [`SceneConfig::force_scale`]), and the solver's status as text. An
//!   end that never touches a surface is not drawn. Each message first
//!   deletes the topic's entities, so it replaces the whole scene.
//! - `/solver/iteration`, `sbcd.SolverIteration`: every
//!   [`sbcd_solver::IterationInfo`] figure.
//! - `/rollout/state`, `sbcd.RolloutState`: flat per-knot and per-interval
//!   number arrays (CoM, velocity, angular momentum, time, per end position,
//!   force, moment, stiffness, CMP offset, contact) for the Plot panel's
//!   index mode.
//! - `/tf`, `foxglove.FrameTransforms`: the base pose at every knot as the
//!   chain `world` → `knot_0` → `knot_1` → … ([`knot_frame`]).
//! - `/solver/log`, `foxglove.Log`: the initial figures, barrier stages,
//!   regularisation retries, violated limits and non-finite figures as they
//!   happen, and why the solve stopped ([`McapObserver::finish_with_report`]).
//!
//! The file also holds metadata records (`sbcd_log`, `solver_settings`,
//! `problem_summary`), the problem file as the attachment `problem.json`,
//! its Foxglove layout ([`iteration_layout`], [`animation_layout`]) as the
//! attachment [`LAYOUT_ATTACHMENT`] (and, by default, beside the file:
//! [`layout_path`]),
//! every schema (the SDK's protobuf `FileDescriptorSet` of each
//! `foxglove.*` message, a JSON Schema of each `sbcd.*` one) and a summary section with statistics and chunk
//! indexes (the summary's and the attachments' CRCs computed, the data
//! section's and the chunks' left out as "not computed"). By default a thread of the observer's own writes the file
//! ([`LogOptions::writer_thread`]); each iteration is its own chunk, flushed
//! as soon as it is written, so a killed solve leaves every iteration
//! written so far readable without the summary.
//!
//! [`AnimationWriter`] writes the final plan in trajectory time at 50 Hz
//! (`/animation/scene`, `/tf`, `/animation/state`, and what does not move
//! once on `/animation/plan`).
//!
//! # The drawn quantities
//!
//! Everything is computed by `sbcd_model`, so the drawing is the
//! optimiser's own physics: the contact force of end `l` over interval `k`
//! at the interval's start, `f_l = m λ_l² (p_k − p_{l,k} − r_l)` with moment
//! `η_l = m λ_l² η̂_l` ([`sbcd_model::wrench::end_wrenches`]); the CoM between
//! knots by the closed form ([`sbcd_model::Sbcd::centroidal_at`]); in the
//! animation the base orientation by the model's rotation sub-steps.
//!
//! # Non-finite numbers
//!
//! JSON has no NaN or infinity, and none is ever written
//! ([`NON_FINITE_POLICY`]): in `/solver/iteration` a non-finite figure is
//! left out and its name listed in `non_finite` (so `min_constraint` is
//! absent for a problem without constraints, where it is `+∞`); everywhere
//! else (arrays, and the geometry of the protobuf messages, which a viewer
//! could not draw) a non-finite number is written as `0`, and
//! `/rollout/state.non_finite_values` counts the rollout's non-finite values.
//!
//! # Precision
//!
//! Geometry (scene, transforms) is in double precision; `/rollout/state`
//! arrays are written in single precision (about 7 significant digits,
//! enough for plots); `/solver/iteration` and `/animation/state` figures in
//! full double precision. Full-precision results belong in the solution file.
//!
//! # Cost
//!
//! The JSON messages are written as text into reused buffers (no JSON
//! trees); the protobuf messages are the SDK's structs, kept from message
//! to message and filled in place. After the first iteration, logging one
//! iteration allocates only what the MCAP writer itself does, on the writer
//! thread; the solver's thread copies the iterate into a buffer made at
//! creation. With no log requested, nothing of this crate is built.

mod animation;
mod error;
mod file;
mod iteration;
mod json;
mod layout;
#[cfg(feature = "live")]
mod live;
mod observer;
mod path;
mod scene;
mod solids;
mod typed;

pub use animation::{
    ANIMATION_PLAN_TOPIC, ANIMATION_RATE_HZ, ANIMATION_SCENE_TOPIC, ANIMATION_STATE_TOPIC,
    ANIMATION_TF_TOPIC, AnimationSummary, AnimationWriter, BASE_FRAME,
};
pub use error::McapLogError;
pub use file::{
    ANIMATION_STATE_SCHEMA, LogCompression, LogInfo, LogOptions, ROLLOUT_STATE_SCHEMA,
    SOLVER_ITERATION_SCHEMA,
};
pub use layout::{LAYOUT_ATTACHMENT, animation_layout, iteration_layout, layout_path, live_layout};
#[cfg(feature = "live")]
pub use live::{
    DEFAULT_LIVE_ADDRESS, LiveServer, LiveSummary, MIN_LIVE_PERIOD, parse_live_address,
};
pub use observer::{
    ITERATION_PERIOD_NS, LogSummary, McapObserver, PATH_SAMPLES_PER_INTERVAL, ROLLOUT_SCENE_TOPIC,
    ROLLOUT_STATE_TOPIC, ROLLOUT_TF_TOPIC, SOLVER_ITERATION_TOPIC, SOLVER_LOG_TOPIC, StopFlag,
    knot_frame,
};
pub use path::check_output_path;
pub use scene::{MIN_FOOT, SEED_LEG_LENGTH, SceneConfig, WEIGHT_ARROW_LEGS};

/// The fixed frame every entity is drawn in.
pub const WORLD_FRAME: &str = "world";

/// How non-finite numbers are kept out of the messages (also stored in
/// the `sbcd_log` metadata record).
pub const NON_FINITE_POLICY: &str = "never written: /solver/iteration leaves a non-finite figure out and lists its name in non_finite; arrays and geometry (JSON and protobuf) write 0 instead, counted in /rollout/state.non_finite_values";
