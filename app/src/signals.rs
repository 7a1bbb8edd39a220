//! SIGINT, SIGTERM and SIGHUP end every command within a second, the same way.
//!
//! A thread (`tonus-signals`) waits for them. A command that stops by itself — `run`,
//! `simulate`, `identify`, `emulate` and the console, which save what they did or say that
//! nothing was written — has called [`cooperate`] and polls the flag it returns; the signal
//! thread then only sets it (and wakes the console's window), and ends the process itself
//! should the command not have stopped after [`BACKSTOP`]. Any other command is ended at once.
//! Ending the process removes the whole-file outputs still being written ([`register_partial`]),
//! so an interrupted command leaves nothing half-written. A second signal ends the process at
//! once.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, Once, OnceLock};
use std::time::Duration;

/// How long a cooperating command has to stop before the process is ended for it.
pub const BACKSTOP: Duration = Duration::from_secs(1);

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// The first signal that came (0: none).
static SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);
static COOPERATIVE: AtomicBool = AtomicBool::new(false);
static PARTIALS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
type Waker = Box<dyn Fn() + Send + Sync>;
static WAKER: OnceLock<Waker> = OnceLock::new();

/// Starts the signal thread (once per process).
///
/// # Errors
/// When the signals cannot be caught.
pub fn install() -> anyhow::Result<()> {
    use anyhow::Context;
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
            .context("cannot install the signal handler")
            .and_then(|mut signals| {
                std::thread::Builder::new()
                    .name("tonus-signals".into())
                    .spawn(move || {
                        for sig in signals.forever() {
                            on_signal(sig);
                        }
                    })
                    .map(drop)
                    .context("cannot start the signal thread")
            });
    });
    result
}

fn on_signal(sig: i32) {
    let _ = SIGNAL.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
    if INTERRUPTED.swap(true, Ordering::SeqCst) || !COOPERATIVE.load(Ordering::SeqCst) {
        end_now(sig);
    }
    if let Some(wake) = WAKER.get() {
        wake();
    }
    let _ = std::thread::Builder::new().name("tonus-backstop".into()).spawn(move || {
        std::thread::sleep(BACKSTOP);
        end_now(sig);
    });
}

/// Removes the partial outputs and ends the process with `128 + sig`.
fn end_now(sig: i32) -> ! {
    let partials = PARTIALS.lock().map(|p| p.clone()).unwrap_or_default();
    for p in &partials {
        let _ = std::fs::remove_file(p);
    }
    let name = match sig {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        _ => "SIGHUP",
    };
    let cleaned = if partials.is_empty() { "" } else { "; the outputs being written were removed" };
    crate::errln!("tonus: interrupted ({name}){cleaned}");
    std::process::exit(128 + sig)
}

/// The calling command stops by itself: the returned flag is set on a signal, and the command
/// must notice it within a second.
pub fn cooperate() -> &'static AtomicBool {
    COOPERATIVE.store(true, Ordering::SeqCst);
    &INTERRUPTED
}

/// The first signal that came, if one did.
#[must_use]
pub fn signal_received() -> Option<i32> {
    Some(SIGNAL.load(Ordering::SeqCst)).filter(|&s| s != 0)
}

/// Whether a signal came.
#[must_use]
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// `wake` is called on a signal (the console's window asks for a repaint with it, so an idle
/// window notices).
pub fn on_interrupt(wake: impl Fn() + Send + Sync + 'static) {
    let _ = WAKER.set(Box::new(wake));
}

/// `path` is being written and is to be removed if the process is ended.
pub fn register_partial(path: &Path) {
    if let Ok(mut p) = PARTIALS.lock() {
        p.push(path.to_owned());
    }
}

/// `path` is whole now (or gone): it stays.
pub fn unregister_partial(path: &Path) {
    if let Ok(mut p) = PARTIALS.lock() {
        p.retain(|q| q != path);
    }
}
