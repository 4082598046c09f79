//! `sbcd recover LOG`: rewrite an MCAP log that was cut short (a killed
//! solve) as a complete file with a summary, keeping every record that was
//! written whole: schemas, channels, messages, metadata and attachments.
//!
//! The log is read record by record from the start, the way a streaming
//! reader does, so the missing footer and summary do not matter; reading
//! stops at the first incomplete record. The copy goes to a new file, never
//! over the log.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use mcap::records::{MessageHeader, Record};

use crate::error::CliError;
use crate::output::{Output, check_outputs};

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
    let bytes = std::fs::read(log)
        .map_err(|e| CliError::Input(format!("{}: cannot read: {e}", log.display())))?;
    let temporary = out.with_extension("mcap.partial");
    let recovered = copy(log, &bytes, &temporary).inspect_err(|_| {
        let _ = std::fs::remove_file(&temporary);
    })?;
    std::fs::rename(&temporary, &out)
        .map_err(|e| CliError::Other(format!("{}: cannot write: {e}", out.display())))?;
    if json {
        let v = serde_json::json!({
            "log": log.display().to_string(),
            "out": out.display().to_string(),
            "recovered": recovered,
        });
        println!("{v}");
    }
    eprintln!(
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

/// Copies every complete record of `bytes` into a new MCAP file at `to`.
fn copy(log: &Path, bytes: &[u8], to: &Path) -> Result<Recovered, CliError> {
    let not_mcap =
        |e: mcap::McapError| CliError::Input(format!("{}: not an MCAP file: {e}", log.display()));
    let failed =
        |e: mcap::McapError| CliError::Other(format!("{}: cannot write: {e}", to.display()));
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let records = mcap::read::ChunkFlattener::new_with_options(bytes, options).map_err(not_mcap)?;
    let file = std::fs::File::create(to)
        .map_err(|e| CliError::Other(format!("{}: cannot write: {e}", to.display())))?;
    let mut writer = mcap::WriteOptions::new()
        .profile("")
        .create(std::io::BufWriter::new(file))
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
    Ok(recovered)
}
