//! Errors of the logging crate.

use std::path::PathBuf;

/// What went wrong while preparing or writing a log.
#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    /// The output file exists and overwriting was not allowed.
    #[error("output file {path} already exists (pass --force to overwrite it)")]
    FileExists {
        /// The output path.
        path: PathBuf,
    },
    /// The output path names a directory.
    #[error("output path {path} is a directory, not a file")]
    IsADirectory {
        /// The output path.
        path: PathBuf,
    },
    /// The folder that should hold the output does not exist or is not a folder.
    #[error("cannot write {path}: folder {folder} does not exist or is not a folder")]
    FolderMissing {
        /// The output path.
        path: PathBuf,
        /// Its parent folder.
        folder: PathBuf,
    },
    /// The output file could not be created or written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The output path.
        path: PathBuf,
        /// The operating system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("MCAP writer failed on {path}: {source}")]
    Mcap {
        /// The output path.
        path: PathBuf,
        /// The writer's reason.
        #[source]
        source: mcap::McapError,
    },
    /// The thread writing the log stopped (it panicked or could not start).
    #[error("the thread writing {path} stopped")]
    WriterThread {
        /// The output path.
        path: PathBuf,
    },
    /// A field of the scene configuration is unusable.
    #[error("scene configuration: {field} = {value}: {reason}")]
    InvalidScene {
        /// The field, e.g. `contacts[3][1]`.
        field: String,
        /// Its value as text.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
    },
    /// The rollout does not match the scene configuration (sizes).
    #[error("rollout does not match the scene: {field} is {found}, expected {expected}")]
    RolloutMismatch {
        /// What was compared, e.g. `states[0].len()`.
        field: String,
        /// The size the scene configuration implies.
        expected: usize,
        /// The size found in the rollout.
        found: usize,
    },
    /// The live server could not start or stopped.
    #[error("live server at {address}: {reason}")]
    Live {
        /// The address served, `HOST:PORT`.
        address: String,
        /// Why.
        reason: String,
    },
}
