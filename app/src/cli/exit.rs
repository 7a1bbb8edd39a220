//! How a command ends: its exit codes, and the interrupt flag a long command polls.

use crate::signals;
use std::process::ExitCode;

/// Exit code for bad input (arguments, files).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when a safety trip ended the session (the session is still saved).
pub const EXIT_TRIPPED: u8 = 3;
/// Exit code when the recording failed (a full disk): the session was stopped at once, and
/// what was recorded before is kept.
pub const EXIT_RECORDING_FAILED: u8 = 4;

/// How a session command ends: 4 when its recording failed, else 3 when a trip ended the
/// session, else 0.
pub(super) fn session_exit(recording_failed: bool, tripped: bool) -> ExitCode {
    if recording_failed {
        ExitCode::from(EXIT_RECORDING_FAILED)
    } else if tripped {
        ExitCode::from(EXIT_TRIPPED)
    } else {
        ExitCode::SUCCESS
    }
}

/// The flag that SIGINT, SIGTERM and SIGHUP set: the calling command polls it and ends
/// cleanly (see [`signals`]).
pub(super) fn interrupt_flag() -> &'static std::sync::atomic::AtomicBool {
    signals::cooperate()
}
