//! Errors of the command line and their exit codes.

use sbcd_io::files::FileError;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input or usage (exit 2): the message names the file, field and value.
    #[error("{0}")]
    Input(String),
    /// Anything else (exit 1).
    #[error("{0}")]
    Other(String),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Other(_) => 1,
        }
    }
}

impl From<FileError> for CliError {
    fn from(error: FileError) -> Self {
        match error {
            // Failing to write an output is not the input's fault.
            FileError::Io {
                action: "cannot write",
                ..
            } => CliError::Other(error.to_string()),
            _ => CliError::Input(error.to_string()),
        }
    }
}
