//! Helpers for the workspace integration tests: find and run the `tonus` binary.

use std::path::PathBuf;
use std::process::{Command, Output};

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
