//! `sbcd recover LOG`: rewrite an MCAP log that was cut short (a killed
//! solve) as a complete file with a summary, keeping every record that was
//! written whole: schemas, channels, messages, metadata and attachments.
//!
//! The log is read record by record from the start, the way a streaming
//! reader does, so the missing footer and summary do not matter; reading
//! stops at the first incomplete record. The copy goes to a new file, never
//! over the log: through a temporary file with a unique name
//! ([`sbcd_io::paths::Temporary`]), renamed into place once complete.
//!
//! The log must be a regular file of at most [`MAX_LOG_BYTES`] that starts
//! with the MCAP magic; anything else (an empty file, a JSON file, random
//! bytes, `/dev/zero`, a FIFO) is refused with exit 2 before anything is
//! written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use mcap::records::{MessageHeader, Record};

use sbcd_io::paths::{Output, Temporary, check_outputs, open_input, read_bounded};

use crate::error::CliError;
use crate::{err, out};

/// Largest log read (bytes): the whole log is held in memory while it is copied.
pub const MAX_LOG_BYTES: u64 = 4 << 30;

/// The first bytes of every MCAP file.
const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// What a recovery kept.
#[derive(Debug, Default, serde::Serialize)]
pub struct Recovered {
    /// Messages copied.
    pub messages: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// Metadata records copied.
    pub metadata: u64,
    /// Why reading stopped before the end of a complete file (`None`: the
    /// data section ended normally).
    pub stopped_at: Option<String>,
}

/// The default name of the copy: `LOG` with `.recovered.mcap` for its extension.
pub fn default_output(log: &Path) -> PathBuf {
    log.with_extension("recovered.mcap")
}

/// Runs `sbcd recover`.
pub fn run(log: &Path, out: Option<&Path>, force: bool, json: bool) -> Result<ExitCode, CliError> {
    let out = out.map_or_else(|| default_output(log), Path::to_path_buf);
    check_outputs(
        &[log],
        &[Output {
            flag: "--out",
            path: &out,
        }],
        force,
    )?;
    check_magic(log)?;
    let bytes = read_bounded(log, MAX_LOG_BYTES)?;
    let mut temporary = Temporary::create(&out)
        .map_err(|e| CliError::Other(format!("{}: cannot write: {e}", out.display())))?;
    let recovered = copy(&bytes, &mut temporary)?;
    temporary.commit()?;
    if json {
        let v = serde_json::json!({
            "log": log.display().to_string(),
            "out": out.display().to_string(),
            "recovered": recovered,
        });
        out!("{v}");
    }
    err!(
        "wrote {} ({} messages{})",
        out.display(),
        recovered.messages,
        recovered
            .stopped_at
            .as_deref()
            .map_or(String::new(), |why| format!("; the log ended early: {why}"))
    );
    Ok(ExitCode::SUCCESS)
}

/// Refuses a file that does not start with the MCAP magic (read before the
/// rest of the file, so that a large file of anything else costs nothing).
fn check_magic(log: &Path) -> Result<(), CliError> {
    use std::io::Read;
    let mut start = Vec::with_capacity(MCAP_MAGIC.len());
    open_input(log)?
        .take(MCAP_MAGIC.len() as u64)
        .read_to_end(&mut start)
        .map_err(|e| CliError::Input(format!("{}: cannot read: {e}", log.display())))?;
    if start != MCAP_MAGIC {
        let what = if start.is_empty() {
            "it is empty".to_string()
        } else {
            format!("it starts with {:?}", String::from_utf8_lossy(&start))
        };
        return Err(CliError::Input(format!(
            "{}: not an MCAP file: {what}, not the MCAP magic",
            log.display()
        )));
    }
    Ok(())
}

/// Copies every complete record of `bytes` into the temporary file `to`.
fn copy(bytes: &[u8], to: &mut Temporary) -> Result<Recovered, CliError> {
    let path = to.path().to_path_buf();
    let failed =
        |e: mcap::McapError| CliError::Other(format!("{}: cannot write: {e}", path.display()));
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let records = mcap::read::ChunkFlattener::new_with_options(bytes, options)
        .map_err(|e| CliError::Input(format!("not an MCAP file: {e}")))?;
    let mut writer = mcap::WriteOptions::new()
        .profile("")
        .create(std::io::BufWriter::new(to.file()))
        .map_err(failed)?;
    let mut recovered = Recovered::default();
    let mut topics_by_channel = BTreeMap::new();
    for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                recovered.stopped_at = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Schema { header, data } => {
                writer
                    .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(failed)?;
            }
            Record::Channel(c) => {
                writer
                    .add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(failed)?;
                topics_by_channel.insert(c.id, c.topic.clone());
            }
            Record::Message { header, data } => {
                let header = MessageHeader { ..header };
                writer
                    .write_to_known_channel(&header, &data)
                    .map_err(failed)?;
                recovered.messages += 1;
                if let Some(topic) = topics_by_channel.get(&header.channel_id) {
                    *recovered.topics.entry(topic.clone()).or_insert(0) += 1;
                }
            }
            Record::Metadata(m) => {
                writer.write_metadata(&m).map_err(failed)?;
                recovered.metadata += 1;
            }
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    writer.finish().map_err(failed)?;
    writer
        .into_inner()
        .into_inner()
        .map_err(|e| CliError::Other(format!("{}: cannot write: {}", path.display(), e.error())))?;
    Ok(recovered)
}
