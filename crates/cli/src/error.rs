//! Errors of the command line and their exit codes.

use sbcd_io::files::FileError;
use sbcd_mcap::McapLogError;
use sbcd_solver::SettingsError;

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

    /// A flag's value out of its range: `--flag value: reason`.
    pub fn flag(flag: &str, value: impl std::fmt::Display, reason: impl std::fmt::Display) -> Self {
        CliError::Input(format!("{flag} {value}: {reason}"))
    }

    /// A solver setting out of range, named by the flag that sets it.
    pub fn setting(error: SettingsError) -> Self {
        let flag = match error.field {
            "threads" => "--threads",
            "max_iterations" => "--max-iter",
            other => return CliError::Input(format!("solver settings: {other}: {error}")),
        };
        CliError::flag(flag, error.value, format!("must be {}", error.requirement))
    }
}

/// Checks that a count given by `flag` is in `1 ..= max`.
pub fn check_count(flag: &str, value: usize, max: usize) -> Result<(), CliError> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(CliError::flag(
            flag,
            value,
            format!("must be in 1 ..= {max}"),
        ))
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

impl From<McapLogError> for CliError {
    /// A log's bad path or scene is the user's input; anything else is not.
    fn from(error: McapLogError) -> Self {
        match error {
            McapLogError::FileExists { .. }
            | McapLogError::IsADirectory { .. }
            | McapLogError::FolderMissing { .. }
            | McapLogError::InvalidScene { .. } => CliError::Input(error.to_string()),
            _ => CliError::Other(error.to_string()),
        }
    }
}
