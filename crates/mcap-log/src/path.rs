//! Output path checks, done before any solving starts.

use std::fs::{self, File, OpenOptions};
use std::io::ErrorKind;
use std::path::{Path, PathBuf};

use crate::McapLogError;

fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn io_error(path: &Path, source: std::io::Error) -> McapLogError {
    McapLogError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Checks that `path` can be written as a new log, without changing anything
/// on disk: it is not a directory, it does not exist unless `force`, and its
/// folder exists and accepts a new file (probed by creating and removing
/// `path` itself; an existing file is probed by opening it for appending).
///
/// Call it for every output before solving; [`crate::McapObserver::create`]
/// and [`crate::AnimationWriter::create`] repeat the checks when they open the file.
pub fn check_output_path(path: &Path, force: bool) -> Result<(), McapLogError> {
    match fs::metadata(path) {
        Ok(meta) if meta.is_dir() => Err(McapLogError::IsADirectory {
            path: path.to_path_buf(),
        }),
        Ok(_) if !force => Err(McapLogError::FileExists {
            path: path.to_path_buf(),
        }),
        Ok(_) => OpenOptions::new()
            .append(true)
            .open(path)
            .map(drop)
            .map_err(|e| io_error(path, e)),
        Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::NotADirectory) => {
            let folder = folder_of(path);
            if !folder.is_dir() {
                return Err(McapLogError::FolderMissing {
                    path: path.to_path_buf(),
                    folder,
                });
            }
            let probe = OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
                .map_err(|e| io_error(path, e))?;
            drop(probe);
            fs::remove_file(path).map_err(|e| io_error(path, e))
        }
        Err(e) => Err(io_error(path, e)),
    }
}

/// Opens `path` for a new log after the checks of [`check_output_path`]:
/// without `force` the file is created only if absent (no race with another
/// writer), with `force` an existing file is truncated.
pub(crate) fn open_output(path: &Path, force: bool) -> Result<File, McapLogError> {
    if let Ok(meta) = fs::metadata(path) {
        if meta.is_dir() {
            return Err(McapLogError::IsADirectory {
                path: path.to_path_buf(),
            });
        }
        if !force {
            return Err(McapLogError::FileExists {
                path: path.to_path_buf(),
            });
        }
    } else {
        let folder = folder_of(path);
        if !folder.is_dir() {
            return Err(McapLogError::FolderMissing {
                path: path.to_path_buf(),
                folder,
            });
        }
    }
    let mut options = OpenOptions::new();
    options.write(true);
    if force {
        options.create(true).truncate(true);
    } else {
        options.create_new(true);
    }
    options.open(path).map_err(|e| match e.kind() {
        ErrorKind::AlreadyExists => McapLogError::FileExists {
            path: path.to_path_buf(),
        },
        _ => io_error(path, e),
    })
}
