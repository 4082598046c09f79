//! SIGINT, SIGTERM and SIGHUP for long-running commands: a signal asks the
//! command to stop at its next check, and the command still writes its
//! log, its files and its summary (a repeated signal does not skip them).
//!
//! A command calls [`stop_flag`] once before its work starts and polls the
//! flag (an [`ObserverAction`](sbcd_solver::ObserverAction) of a solve, or
//! [`StopFlag::stop_requested`] between steps of its own). The handler is
//! installed once per process; every call returns a clone of the same flag.

use std::sync::OnceLock;

use sbcd_mcap::StopFlag;

static FLAG: OnceLock<StopFlag> = OnceLock::new();

/// The process's stop flag, with the signal handler installed on first use.
pub fn stop_flag() -> StopFlag {
    FLAG.get_or_init(|| {
        let flag = StopFlag::new();
        let handler_flag = flag.clone();
        // Without a handler (another one installed first) signals keep
        // their default action: the command is killed, as before.
        let _ = ctrlc::set_handler(move || handler_flag.request_stop());
        flag
    })
    .clone()
}
