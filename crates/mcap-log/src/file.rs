//! The MCAP file shared by the iteration log and the animation: options,
//! schemas, metadata and attachment.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};

use crate::McapLogError;
use crate::path::open_output;
use crate::typed::ChannelSchema;
use sbcd_io::files::{ProblemFile, barrier_mode_name};
use sbcd_ocp::SbcdProblem;
use sbcd_solver::Settings;

/// Schema text of `sbcd.SolverIteration` (topic `/solver/iteration`).
pub const SOLVER_ITERATION_SCHEMA: &str = include_str!("../schemas/sbcd.SolverIteration.json");
/// Schema text of `sbcd.RolloutState` (topic `/rollout/state`).
pub const ROLLOUT_STATE_SCHEMA: &str = include_str!("../schemas/sbcd.RolloutState.json");
/// Schema text of `sbcd.AnimationState` (topic `/animation/state`).
pub const ANIMATION_STATE_SCHEMA: &str = include_str!("../schemas/sbcd.AnimationState.json");

/// How chunks are compressed (the fastest level of each). Compressing an
/// iteration costs more CPU than writing fewer bytes saves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogCompression {
    /// No compression: the least CPU; the iteration log's default.
    #[default]
    None,
    /// LZ4: about a third of the size.
    Lz4,
    /// Zstandard: about a fifth of the size; the animation's default
    /// (written after the solve).
    Zstd,
}

/// File-level options.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogOptions {
    /// Chunk compression.
    pub compression: LogCompression,
    /// Whether [`crate::McapObserver`] writes on a thread of its own
    /// (default), so that a solver iteration pays only for a copy of the
    /// iterate; `false` writes inside `observe`. The animation is written
    /// after the solve and ignores it.
    pub writer_thread: bool,
    /// Whether the file's Foxglove layout is also written beside it
    /// ([`crate::layout_path`]); it is always attached inside the file.
    pub layout_file: bool,
}

impl Default for LogOptions {
    /// No compression, a writer thread and a layout file: the iteration
    /// log's options.
    fn default() -> Self {
        Self {
            compression: LogCompression::None,
            writer_thread: true,
            layout_file: true,
        }
    }
}

impl LogOptions {
    /// Zstandard: the animation's options ([`crate::AnimationWriter::create`]).
    pub fn animation() -> Self {
        Self {
            compression: LogCompression::Zstd,
            ..Self::default()
        }
    }
}

/// What the caller knows about the problem, stored in the file besides the
/// messages: metadata records and the problem file as an attachment.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogInfo {
    /// Solver settings as key/value text (metadata record `solver_settings`).
    pub solver_settings: BTreeMap<String, String>,
    /// Problem summary as key/value text (metadata record `problem_summary`),
    /// e.g. horizon, ends, mass, source file.
    pub problem_summary: BTreeMap<String, String>,
    /// The problem file's JSON text, attached as `problem.json` when present.
    pub problem_json: Option<String>,
}

impl LogInfo {
    /// What `sbcd solve` stores about a solve of `problem` (named `name`)
    /// with `settings`: the main settings by name and every field in `all`,
    /// the problem's sizes, ends and mass, and its problem file.
    pub fn of_solve(name: &str, problem: &SbcdProblem, settings: &Settings) -> Self {
        let text = |pairs: &[(&str, String)]| -> BTreeMap<String, String> {
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect()
        };
        let barrier = &settings.barrier;
        let solver_settings = text(&[
            ("max_iterations", settings.max_iterations.to_string()),
            ("threads", settings.threads.to_string()),
            ("barrier_mode", barrier_mode_name(barrier.mode).to_string()),
            ("barrier_weight", barrier.weight.to_string()),
            ("barrier_final_weight", barrier.final_weight.to_string()),
            ("barrier_threshold", barrier.threshold.to_string()),
            (
                "decrease_tolerance",
                settings.decrease_tolerance.to_string(),
            ),
            ("gap_tolerance", settings.gap_tolerance.to_string()),
            ("all", format!("{settings:?}")),
        ]);
        let d = problem.definition();
        let layout = problem.layout();
        let ends: Vec<&str> = d.ends.iter().map(|e| e.name.as_str()).collect();
        let problem_summary = text(&[
            ("name", name.to_string()),
            ("horizon", d.contacts.len().to_string()),
            ("ends", ends.join(",")),
            ("state_size", layout.nx().to_string()),
            ("tangent_size", layout.ndx().to_string()),
            ("input_size", layout.nu().to_string()),
            ("mass_kg", d.robot.mass.to_string()),
        ]);
        Self {
            solver_settings,
            problem_summary,
            problem_json: serde_json::to_string(&ProblemFile::from_definition(d)).ok(),
        }
    }
}

pub(crate) type McapWriter = Writer<BufWriter<File>>;

pub(crate) fn mcap_error(path: &Path, source: mcap::McapError) -> McapLogError {
    McapLogError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

/// Opens a writer whose chunks are built in memory and written whole (a
/// chunk larger than the small file buffer goes straight to the OS), so a
/// killed writer never leaves a chunk with a placeholder header: the file
/// ends in a truncated record that readers stop at.
pub(crate) fn open_writer(
    path: &Path,
    force: bool,
    options: &LogOptions,
    chunk_size: Option<u64>,
) -> Result<McapWriter, McapLogError> {
    let file = open_output(path, force)?;
    let compression = match options.compression {
        LogCompression::None => None,
        LogCompression::Lz4 => Some(mcap::Compression::Lz4),
        LogCompression::Zstd => Some(mcap::Compression::Zstd),
    };
    WriteOptions::new()
        .compression(compression)
        .compression_level(1)
        .library(concat!("sbcd-mcap/", env!("CARGO_PKG_VERSION")))
        .chunk_size(chunk_size)
        .disable_seeking(true)
        // No chunk CRCs and no data-section CRC (0: "not computed"): with the
        // chunk CRCs off, mcap 0.26 leaves the chunks out of the data section's
        // CRC, a wrong CRC that strict readers (`validate_crcs`) reject; with
        // them on, hashing every chunk costs the writer thread about 45 µs per
        // iteration of the walk (buffers allocated afresh per chunk). The
        // summary's and each attachment's CRC are computed.
        .calculate_chunk_crcs(false)
        .calculate_data_section_crc(false)
        // Compression runs on the thread that writes (zstd's own workers off).
        .compression_threads(0)
        .create(BufWriter::with_capacity(1 << 13, file))
        .map_err(|e| mcap_error(path, e))
}

/// Writes the info records: `sbcd_log` (what this file is), the caller's
/// metadata, the problem attachment and the layout attachment
/// ([`crate::LAYOUT_ATTACHMENT`]).
pub(crate) fn write_info(
    writer: &mut McapWriter,
    path: &Path,
    kind: &str,
    info: &LogInfo,
    layout: &str,
) -> Result<(), McapLogError> {
    let about: BTreeMap<String, String> = [
        ("format", "sbcd-mcap/1"),
        ("content", kind),
        ("library", concat!("sbcd-mcap/", env!("CARGO_PKG_VERSION"))),
        ("frame", crate::WORLD_FRAME),
        ("non_finite_policy", crate::NON_FINITE_POLICY),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    for (name, map) in [
        ("sbcd_log", &about),
        ("solver_settings", &info.solver_settings),
        ("problem_summary", &info.problem_summary),
    ] {
        writer
            .write_metadata(&Metadata {
                name: name.to_string(),
                metadata: map.clone(),
            })
            .map_err(|e| mcap_error(path, e))?;
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    let attachments = [
        info.problem_json
            .as_deref()
            .map(|text| ("problem.json", text)),
        Some((crate::LAYOUT_ATTACHMENT, layout)),
    ];
    for (name, text) in attachments.into_iter().flatten() {
        writer
            .attach(&Attachment {
                log_time: 0,
                create_time: now,
                name: name.to_string(),
                media_type: "application/json".to_string(),
                data: Cow::Borrowed(text.as_bytes()),
            })
            .map_err(|e| mcap_error(path, e))?;
    }
    Ok(())
}

/// Registers a channel on `topic` with its schema, returning the channel id.
pub(crate) fn add_channel(
    writer: &mut McapWriter,
    path: &Path,
    topic: &str,
    schema: &ChannelSchema,
) -> Result<u16, McapLogError> {
    let s = &schema.schema;
    let schema_id = writer
        .add_schema(&s.name, &s.encoding, &s.data)
        .map_err(|e| mcap_error(path, e))?;
    writer
        .add_channel(schema_id, topic, schema.message_encoding, &BTreeMap::new())
        .map_err(|e| mcap_error(path, e))
}

/// Writes one message with log and publish time `log_time_ns`.
pub(crate) fn write_message(
    writer: &mut McapWriter,
    path: &Path,
    channel_id: u16,
    sequence: u32,
    log_time_ns: u64,
    data: &[u8],
) -> Result<(), McapLogError> {
    writer
        .write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence,
                log_time: log_time_ns,
                publish_time: log_time_ns,
            },
            data,
        )
        .map_err(|e| mcap_error(path, e))
}

/// Writes the summary section and flushes the file.
pub(crate) fn finish_writer(
    mut writer: McapWriter,
    path: &Path,
) -> Result<mcap::Summary, McapLogError> {
    let summary = writer.finish().map_err(|e| mcap_error(path, e))?;
    let mut inner = writer.into_inner();
    std::io::Write::flush(&mut inner).map_err(|e| McapLogError::Io {
        path: PathBuf::from(path),
        source: e,
    })?;
    Ok(summary)
}

/// Where a writer's messages go: an MCAP file ([`McapOut`]) or, with the
/// `live` feature, the channels of a live server. Channels are numbered
/// by [`MessageOut::add_channel`]; one iteration's messages form a batch.
pub(crate) trait MessageOut: Send {
    /// Registers a channel on `topic` with its schema, returning its id.
    fn add_channel(&mut self, topic: &str, schema: &ChannelSchema) -> Result<u16, McapLogError>;
    /// Writes one message with log and publish time `log_time_ns`.
    fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), McapLogError>;
    /// Ends a batch (in a file: the chunk, handed to the OS).
    fn end_batch(&mut self) -> Result<(), McapLogError>;
    /// Closes the output (in a file: writes the summary section).
    fn finish(self: Box<Self>) -> Result<(), McapLogError>;
}

/// An open MCAP file as a [`MessageOut`].
pub(crate) struct McapOut {
    pub writer: McapWriter,
    pub path: PathBuf,
}

impl MessageOut for McapOut {
    fn add_channel(&mut self, topic: &str, schema: &ChannelSchema) -> Result<u16, McapLogError> {
        add_channel(&mut self.writer, &self.path, topic, schema)
    }

    fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time_ns: u64,
        data: &[u8],
    ) -> Result<(), McapLogError> {
        write_message(
            &mut self.writer,
            &self.path,
            channel,
            sequence,
            log_time_ns,
            data,
        )
    }

    fn end_batch(&mut self) -> Result<(), McapLogError> {
        self.writer.flush().map_err(|e| mcap_error(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<(), McapLogError> {
        finish_writer(self.writer, &self.path).map(drop)
    }
}
