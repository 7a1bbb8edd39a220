//! Helpers for the workspace integration tests: find and run the `tonus` binary, and the
//! Python of the tests' own virtual environment (the independent readers of Tonus's files).

pub mod layers;
pub mod source;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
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

/// The Python readers the tests use, pinned (`tests/python-requirements.txt`).
const PYTHON_REQUIREMENTS: &str = include_str!("../python-requirements.txt");

/// The `python` of the tests' own virtual environment, `target/python-env`: made on first use
/// (`python3 -m venv`, then `pip install` of the pinned readers — `mcap`,
/// `mcap-protobuf-support`, `c3d`), reused afterwards, made again when the pins change. A
/// fresh machine needs only `python3` with `venv` (and the package index).
///
/// # Panics
/// When the environment cannot be made: the message says which step failed and why.
#[must_use]
pub fn python() -> PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON.get_or_init(make_python_env).clone()
}

fn target_dir() -> PathBuf {
    // target/<profile>/deps/<test-binary> → target
    let exe = std::env::current_exe().expect("current exe");
    exe.ancestors().nth(3).expect("the target folder").to_path_buf()
}

fn make_python_env() -> PathBuf {
    let target = target_dir();
    let env = target.join("python-env");
    let python = if cfg!(windows) { env.join("Scripts").join("python.exe") } else { env.join("bin").join("python") };
    let stamp = env.join("tonus-requirements.txt");
    // Test binaries run one after the other, but a developer may run two: one makes it.
    let lock = std::fs::File::create(target.join("python-env.lock")).expect("the python-env lock file");
    lock.lock().expect("lock python-env");
    if python.exists() && std::fs::read_to_string(&stamp).is_ok_and(|s| s == PYTHON_REQUIREMENTS) {
        return python;
    }
    let _ = std::fs::remove_dir_all(&env);
    run_step(
        Command::new("python3").args(["-m", "venv"]).arg(&env),
        "python3 -m venv (a fresh machine needs python3 with venv: apt-get install python3-venv)",
    );
    let requirements = Path::new(env!("CARGO_MANIFEST_DIR")).join("python-requirements.txt");
    run_step(
        Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(&requirements),
        "pip install -r tests/python-requirements.txt (the package index must be reachable)",
    );
    std::fs::write(&stamp, PYTHON_REQUIREMENTS).expect("write the python-env stamp");
    python
}

fn run_step(command: &mut Command, what: &str) {
    match command.stdin(Stdio::null()).output() {
        Ok(o) if o.status.success() => {}
        Ok(o) => panic!(
            "making the tests' Python environment failed at {what}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!("making the tests' Python environment failed at {what}: {e}"),
    }
}

/// Runs the tests' Python (see [`python`]) on `script` with `args`; its standard output.
///
/// # Panics
/// When the script fails: its standard error is in the message.
#[must_use]
pub fn run_python(script: &str, args: &[&Path]) -> String {
    let o = Command::new(python()).arg("-c").arg(script).args(args).output().expect("run python");
    assert!(o.status.success(), "the Python reader failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Runs `tonus` with `args`, with stdin closed.
///
/// # Panics
/// When the process cannot be started.
#[must_use]
pub fn tonus(args: &[&str]) -> Output {
    Command::new(tonus_bin()).args(args).stdin(std::process::Stdio::null()).output().expect("run tonus")
}

/// `tonus simulate --patient healthy --fast` with `args` (stage, duration, where to record):
/// the short simulated session most tests start from. Its output, for the test to check.
#[must_use]
pub fn simulate_healthy(args: &[&str]) -> Output {
    let mut all = vec!["simulate", "--patient", "healthy", "--fast"];
    all.extend_from_slice(args);
    tonus(&all)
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
    /// Its `listening` line.
    pub listening: serde_json::Value,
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
        Self { child, lines, addr, listening: first }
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
