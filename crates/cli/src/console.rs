//! What a command prints: writes to stdout and stderr that never panic.
//!
//! `println!` and `eprintln!` panic when their stream fails (`| head`,
//! `> /dev/full`), which would skip the files a command still has to
//! write. Every command prints through [`out!`](crate::out) and
//! [`err!`](crate::err) instead:
//!
//! - a closed pipe (`EPIPE`) ends the output quietly, as `cat` and `rg`
//!   do: nothing more is written to that stream and the command goes on to
//!   write its files;
//! - any other failure of stdout (a full disk) is remembered, and the
//!   command exits 1 naming it once its files are written
//!   ([`stdout_failure`]); a failing stderr has nowhere to be reported and
//!   is ignored.

use std::io::{ErrorKind, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once a stream has been closed by its reader: later writes are skipped.
static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);
static STDERR_CLOSED: AtomicBool = AtomicBool::new(false);
/// The first failure of stdout other than a closed pipe.
static STDOUT_FAILURE: Mutex<Option<String>> = Mutex::new(None);

/// Writes `args` and a newline to stdout (see the module docs).
pub fn stdout_line(args: std::fmt::Arguments<'_>) {
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    let result = out
        .write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush());
    if let Err(e) = result {
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != ErrorKind::BrokenPipe {
            let mut failure = STDOUT_FAILURE.lock().unwrap_or_else(|p| p.into_inner());
            failure.get_or_insert_with(|| format!("stdout: cannot write: {e}"));
        }
    }
}

/// Writes `args` and a newline to stderr; a failure is ignored.
pub fn stderr_line(args: std::fmt::Arguments<'_>) {
    if STDERR_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut err = std::io::stderr().lock();
    if err
        .write_fmt(args)
        .and_then(|()| err.write_all(b"\n"))
        .is_err()
    {
        STDERR_CLOSED.store(true, Ordering::Relaxed);
    }
}

/// The first failure of stdout other than a closed pipe, if any.
pub fn stdout_failure() -> Option<String> {
    STDOUT_FAILURE
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone()
}

/// `println!` that never panics ([`stdout_line`]).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::console::stdout_line(format_args!($($arg)*)) };
}

/// `eprintln!` that never panics ([`stderr_line`]).
#[macro_export]
macro_rules! err {
    ($($arg:tt)*) => { $crate::console::stderr_line(format_args!($($arg)*)) };
}
