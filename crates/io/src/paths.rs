//! Which files a command may read and write: one input check and one output
//! policy, shared by every `sbcd` command and the Python package.
//!
//! - **Inputs** are regular files (a FIFO, a device such as `/dev/zero` or a
//!   folder is refused before it is opened, so nothing blocks or reads
//!   without end), read at most up to a stated number of bytes:
//!   [`open_input`], [`read_bounded`].
//! - **Outputs** are checked before any work starts ([`check_outputs`]):
//!   none is an input or another output (two names of one file compare
//!   equal), none is anything but a regular file, none exists unless
//!   `force`, and each one's folder takes a new file.
//! - **Writing** goes through a temporary file with a unique name in the
//!   output's folder, renamed over the output once complete
//!   ([`write_atomically`], or [`Temporary`] for a file written in parts):
//!   an interrupted write never leaves half a file nor destroys what was
//!   there, and the temporary name is never an existing file (an input, or
//!   another run's temporary file).
//!
//! A command calls [`check_outputs`] with its inputs and every output it
//! was given, then reads, works, and writes each output with
//! [`write_atomically`] or a [`Temporary`]. Every error is a
//! [`FileError`] naming the file, the flag (or argument) and the reason.

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::files::FileError;

/// One planned output: the flag (or argument) that names it and its path.
#[derive(Debug, Clone, Copy)]
pub struct Output<'a> {
    /// The flag as the user wrote it, e.g. `--out` (Python: the argument, `mcap`).
    pub flag: &'a str,
    /// Where it goes.
    pub path: &'a Path,
}

/// What kind of thing a path is, in words, when it is not a regular file.
fn not_regular(meta: &std::fs::Metadata) -> Option<&'static str> {
    let kind = meta.file_type();
    if kind.is_file() {
        return None;
    }
    if kind.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if kind.is_fifo() {
            return Some("a FIFO (named pipe)");
        }
        if kind.is_socket() {
            return Some("a socket");
        }
        if kind.is_char_device() || kind.is_block_device() {
            return Some("a device");
        }
    }
    Some("not a regular file")
}

fn io_error(file: &Path, action: &'static str, source: std::io::Error) -> FileError {
    FileError::Io {
        file: file.to_path_buf(),
        action,
        source,
    }
}

/// Opens `file` for reading if it is a regular file (checked before it is
/// opened: opening a FIFO with no writer would block).
pub fn open_input(file: &Path) -> Result<File, FileError> {
    let meta = std::fs::metadata(file).map_err(|e| io_error(file, "cannot read", e))?;
    if let Some(kind) = not_regular(&meta) {
        return Err(io_error(
            file,
            "cannot read",
            std::io::Error::other(format!("is {kind}; expected a regular file")),
        ));
    }
    File::open(file).map_err(|e| io_error(file, "cannot read", e))
}

/// Reads a regular file, at most `limit` bytes of it: a larger file is an
/// error naming the limit, and nothing beyond `limit + 1` bytes is read.
pub fn read_bounded(file: &Path, limit: u64) -> Result<Vec<u8>, FileError> {
    let too_large = || {
        io_error(
            file,
            "cannot read",
            std::io::Error::other(format!("larger than the {} MiB input limit", limit >> 20)),
        )
    };
    let handle = open_input(file)?;
    // A file known to be too large is refused before any of it is read.
    let size = handle.metadata().map(|m| m.len()).unwrap_or(0);
    if size > limit {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(size as usize);
    handle
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| io_error(file, "cannot read", e))?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// An absolute path with `.` and `..` removed and, where it exists, every
/// symbolic link resolved: two names of one file compare equal.
pub fn identity(path: &Path) -> PathBuf {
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

/// The folder a file named `path` goes in.
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Checks every output before the command runs: none is an input or
/// another output (whatever `force` says), none exists unless `force`,
/// none is a folder, a device, a FIFO or a dangling symbolic link, and each
/// one's folder exists and takes a new file.
pub fn check_outputs(
    inputs: &[&Path],
    outputs: &[Output<'_>],
    force: bool,
) -> Result<(), FileError> {
    let bad = |o: &Output<'_>, reason: String| FileError::Output {
        field: o.flag.to_owned(),
        file: o.path.to_path_buf(),
        reason,
    };
    for (i, o) in outputs.iter().enumerate() {
        if o.path.file_name().is_none() {
            return Err(bad(o, "names no file".into()));
        }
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
            Ok(_) => {
                let Ok(meta) = std::fs::metadata(o.path) else {
                    return Err(bad(o, "is a dangling symbolic link".into()));
                };
                if let Some(kind) = not_regular(&meta) {
                    return Err(bad(o, format!("is {kind}; an output is a regular file")));
                }
                if !force {
                    return Err(bad(o, "already exists (use --force to replace it)".into()));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(bad(o, format!("cannot be inspected: {e}"))),
        }
        let folder = folder_of(o.path);
        if !folder.is_dir() {
            return Err(bad(
                o,
                format!("folder {} does not exist", folder.display()),
            ));
        }
        // A file the folder takes now is one it will take after the work.
        Temporary::create(o.path)
            .map(Temporary::discard)
            .map_err(|e| {
                bad(
                    o,
                    format!("folder {} does not take a new file: {e}", folder.display()),
                )
            })?;
    }
    Ok(())
}

/// Temporary names made by this process so far (with the process id, a
/// name no other run uses at the same time).
static TEMPORARIES: AtomicU64 = AtomicU64::new(0);

/// Longest part of the output's name kept in its temporary's name (bytes):
/// the temporary's name stays far below the 255-byte limit of a file name.
const NAME_PREFIX_BYTES: usize = 64;

/// A hidden name next to `path` for its temporary file: a prefix of the
/// output's name, the process id and a counter.
fn temporary_name(path: &Path, attempt: u64) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut end = name.len().min(NAME_PREFIX_BYTES);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    path.with_file_name(format!(
        ".{}.{}-{attempt}.sbcd-partial",
        &name[..end],
        std::process::id()
    ))
}

/// A file being written in place of `target`: created under a new, unique
/// name in the same folder (never an existing file), renamed over `target`
/// by [`Temporary::commit`], removed if dropped uncommitted.
#[derive(Debug)]
pub struct Temporary {
    target: PathBuf,
    path: PathBuf,
    file: Option<File>,
}

impl Temporary {
    /// Creates the temporary file of `target`.
    pub fn create(target: &Path) -> std::io::Result<Self> {
        loop {
            let attempt = TEMPORARIES.fetch_add(1, Ordering::Relaxed);
            let path = temporary_name(target, attempt);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(file) => {
                    return Ok(Self {
                        target: target.to_path_buf(),
                        path,
                        file: Some(file),
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    /// The temporary file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The open file to write.
    pub fn file(&mut self) -> &mut File {
        self.file.as_mut().expect("open until committed")
    }

    /// Flushes the file to disk and renames it over the target.
    pub fn commit(mut self) -> Result<(), FileError> {
        let file = self.file.take().expect("open until committed");
        let target = self.target.clone();
        file.sync_all()
            .and_then(|()| std::fs::rename(&self.path, &target))
            .map_err(|e| io_error(&target, "cannot write", e))
        // `self` drops here: the temporary is gone either way.
    }

    /// Removes the temporary file.
    pub fn discard(self) {}
}

impl Drop for Temporary {
    fn drop(&mut self) {
        self.file = None;
        // After a commit the name is the target's: nothing is left to remove.
        if std::fs::symlink_metadata(&self.path).is_ok() {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Writes `bytes` to `path` through a [`Temporary`], renamed into place once complete.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let mut temporary = Temporary::create(path).map_err(|e| io_error(path, "cannot write", e))?;
    temporary
        .file()
        .write_all(bytes)
        .map_err(|e| io_error(path, "cannot write", e))?;
    temporary.commit()
}

/// [`write_atomically`] of `value` as pretty JSON with a final newline.
pub fn write_json_atomically<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), FileError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| io_error(path, "cannot write", std::io::Error::other(e)))?;
    write_atomically(path, (text + "\n").as_bytes())
}
