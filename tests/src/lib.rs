//! Helpers for the workspace integration tests: find and run the `tonus` binary.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

/// Path of the `tonus` binary built by this `cargo test` run (or `$TONUS_BIN`).
///
/// # Panics
/// When the binary is missing: run the tests with `cargo test --workspace`.
#[must_use]
pub fn tonus_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("TONUS_BIN") {
        return p.into();
    }
    // target/<profile>/deps/<test-binary> → target/<profile>/tonus
    let exe = std::env::current_exe().expect("current exe");
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let bin = dir.join(format!("tonus{}", std::env::consts::EXE_SUFFIX));
    assert!(bin.exists(), "{} is missing: run `cargo test --workspace`", bin.display());
    bin
}

/// Runs `tonus` with `args`, with stdin closed.
///
/// # Panics
/// When the process cannot be started.
#[must_use]
pub fn tonus(args: &[&str]) -> Output {
    Command::new(tonus_bin()).args(args).stdin(std::process::Stdio::null()).output().expect("run tonus")
}

/// Standard output as text.
#[must_use]
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Standard error as text.
#[must_use]
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Parses standard output as one JSON value.
///
/// # Panics
/// When it is not JSON.
#[must_use]
pub fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("not JSON ({e}): {}", stdout(o)))
}

/// A fresh temporary folder for one test.
///
/// # Panics
/// When it cannot be created.
#[must_use]
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tonus-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// `tonus emulate` in its own process, its JSON event lines read on a thread.
pub struct Emulator {
    /// The process.
    pub child: Child,
    lines: Receiver<serde_json::Value>,
    /// The address it listens on.
    pub addr: String,
}

impl Emulator {
    /// Starts `tonus emulate --listen 127.0.0.1:0` with `args` and waits for its `listening` line.
    ///
    /// # Panics
    /// When it does not start.
    #[must_use]
    pub fn start(args: &[&str]) -> Self {
        let mut child = Command::new(tonus_bin())
            .args(["emulate", "--listen", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .expect("spawn emulator");
        let out = child.stdout.take().expect("stdout");
        // A bounded channel would do; the test reads every line, and there are few.
        let (tx, lines) = std::sync::mpsc::sync_channel(1024);
        std::thread::Builder::new()
            .name("emulator-stdout".into())
            .spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) {
                        let _ = tx.send(v);
                    }
                }
            })
            .expect("reader");
        let first = lines.recv_timeout(Duration::from_secs(20)).expect("listening line");
        assert_eq!(first["event"], "listening");
        let addr = first["addr"].as_str().expect("addr").to_owned();
        Self { child, lines, addr }
    }

    /// The next line with `event` within `within`, skipping others.
    #[must_use]
    pub fn wait_for(&self, event: &str, within: Duration) -> Option<serde_json::Value> {
        let until = Instant::now() + within;
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(v) if v["event"] == event => return Some(v),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
        None
    }

    /// Sends `sig` (e.g. `-STOP`) with `kill`.
    ///
    /// # Panics
    /// When `kill` fails.
    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill").args([sig, &self.child.id().to_string()]).status().expect("kill");
        assert!(ok.success());
    }

    /// SIGTERM, then its `stats` line; it must exit 0. (A test that fails before this leaves
    /// the process to `Drop`, which kills it.)
    ///
    /// # Panics
    /// When it does not.
    #[must_use]
    pub fn stop(mut self) -> serde_json::Value {
        self.signal("-TERM");
        let stats = self.wait_for("stats", Duration::from_secs(20)).expect("stats line");
        let status = self.child.wait().expect("wait");
        assert!(status.success(), "{status:?}");
        stats
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        // Already exited after `stop`; otherwise a failed test must not leave it running.
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
