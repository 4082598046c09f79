//! The files a command writes: checked before any work is done, and written
//! through a temporary file in the same folder that is renamed into place
//! once complete, so that an interrupted write never leaves half a file or
//! destroys what was there.

use std::path::{Path, PathBuf};

use crate::error::CliError;

/// One planned output: the flag that names it and its path.
pub struct Output<'a> {
    /// The flag, e.g. `--out`.
    pub flag: &'static str,
    /// Where it goes.
    pub path: &'a Path,
}

/// An absolute path with `.` and `..` removed and, where it exists, every
/// symbolic link of its folder resolved: two names of one file compare
/// equal.
fn identity(path: &Path) -> PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    if let Ok(canonical) = absolute.canonicalize() {
        return canonical;
    }
    match (absolute.parent(), absolute.file_name()) {
        (Some(folder), Some(name)) => folder
            .canonicalize()
            .unwrap_or_else(|_| folder.to_path_buf())
            .join(name),
        _ => absolute,
    }
}

/// Checks every output before the command runs: none is an input or
/// another output (whatever `force` says), none exists unless `force`,
/// none is a folder or a dangling symbolic link, and each one's folder
/// exists and takes a new file.
pub fn check_outputs(
    inputs: &[&Path],
    outputs: &[Output<'_>],
    force: bool,
) -> Result<(), CliError> {
    let bad = |o: &Output<'_>, why: String| {
        CliError::Input(format!("{} {}: {why}", o.flag, o.path.display()))
    };
    for (i, o) in outputs.iter().enumerate() {
        let id = identity(o.path);
        if let Some(input) = inputs.iter().find(|p| identity(p) == id) {
            return Err(bad(
                o,
                format!("is the input {}; choose another path", input.display()),
            ));
        }
        if let Some(other) = outputs[..i].iter().find(|p| identity(p.path) == id) {
            return Err(bad(
                o,
                format!("is also the {} output; choose another path", other.flag),
            ));
        }
        match std::fs::symlink_metadata(o.path) {
            Ok(meta) if meta.file_type().is_symlink() && std::fs::metadata(o.path).is_err() => {
                return Err(bad(o, "is a dangling symbolic link".into()));
            }
            Ok(_) if o.path.is_dir() => return Err(bad(o, "is a folder".into())),
            Ok(_) if !force => {
                return Err(bad(o, "already exists (use --force to replace it)".into()));
            }
            _ => {}
        }
        let folder = match o.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if !folder.is_dir() {
            return Err(bad(
                o,
                format!("folder {} does not exist", folder.display()),
            ));
        }
        // A file the folder takes now is one it will take after the solve.
        let probe = temporary_path(o.path);
        std::fs::write(&probe, b"")
            .and_then(|()| std::fs::remove_file(&probe))
            .map_err(|e| {
                bad(
                    o,
                    format!("folder {} does not take a new file: {e}", folder.display()),
                )
            })?;
    }
    Ok(())
}

/// A hidden name next to `path` for its temporary file.
fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.partial", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file in the same folder,
/// renamed into place once complete.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    let temporary = temporary_path(path);
    let failed =
        |e: std::io::Error| CliError::Other(format!("{}: cannot write: {e}", path.display()));
    std::fs::write(&temporary, bytes).map_err(failed)?;
    std::fs::rename(&temporary, path).map_err(|e| {
        let _ = std::fs::remove_file(&temporary);
        failed(e)
    })
}

/// [`write_atomically`] of `value` as pretty JSON.
pub fn write_json_atomically<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::Other(format!("{}: cannot serialise: {e}", path.display())))?;
    write_atomically(path, (text + "\n").as_bytes())
}
