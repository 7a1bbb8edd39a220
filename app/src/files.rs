//! Reading and writing Tonus files at the binary's edge: configs, sessions.
//!
//! Every error names the file and what is wrong with it.

use anyhow::{Context, Result};
use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::session::{Event, Sample, Session, SessionHeader, SessionWriter, read_session, write_session};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Reads a text file, naming it in the error.
///
/// # Errors
/// When the file cannot be read or is not UTF-8.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// The robot config from `path`, or the shipped simulator config.
///
/// # Errors
/// When the file cannot be read or is not a valid robot config.
pub fn robot_config(path: Option<&Path>) -> Result<RobotConfig> {
    match path {
        None => Ok(RobotConfig::simulator_default()),
        Some(p) => RobotConfig::from_ron(&read_text(p)?).with_context(|| format!("in {}", p.display())),
    }
}

/// The protocol from `path`, or the shipped seed-000 tracking protocol.
///
/// # Errors
/// When the file cannot be read or is not a valid protocol.
pub fn protocol(path: Option<&Path>) -> Result<Protocol> {
    match path {
        None => Ok(Protocol::seed000()),
        Some(p) => Protocol::from_ron(&read_text(p)?).with_context(|| format!("in {}", p.display())),
    }
}

/// A virtual patient: a shipped one by name, or a RON file when `name` is a path to one.
///
/// # Errors
/// When the name is unknown and no such file exists, or the file is invalid.
pub fn patient(name: &str) -> Result<PatientConfig> {
    let path = Path::new(name);
    if !matches!(name, "none" | "healthy" | "impaired") && path.is_file() {
        return PatientConfig::from_ron(&read_text(path)?).with_context(|| format!("in {}", path.display()));
    }
    Ok(PatientConfig::builtin(name)?)
}

/// Writes `session` to `path` (the path is taken as given, no extension is added).
///
/// # Errors
/// When the file cannot be created or written.
pub fn save_session(path: &Path, session: &Session) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = BufWriter::new(file);
    write_session(&mut w, session).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// A session being written to a file, sample by sample.
pub struct SessionFile {
    path: std::path::PathBuf,
    writer: SessionWriter<BufWriter<File>>,
}

impl SessionFile {
    /// Creates the file (and its folder) and writes the header.
    ///
    /// # Errors
    /// When the file cannot be created or written.
    pub fn create(path: &Path, header: &SessionHeader) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
        }
        let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let writer = SessionWriter::begin(BufWriter::with_capacity(1 << 20, file), header)
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self { path: path.to_owned(), writer })
    }

    /// Appends a sample.
    ///
    /// # Errors
    /// When writing fails.
    pub fn push(&mut self, sample: &Sample) -> Result<()> {
        self.writer.push(sample).with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// Samples written so far.
    #[must_use]
    pub const fn samples(&self) -> u64 {
        self.writer.samples()
    }

    /// Writes the events and the end marker.
    ///
    /// # Errors
    /// When writing fails.
    pub fn finish(self, events: &[Event]) -> Result<()> {
        self.writer.finish(events).with_context(|| format!("cannot write {}", self.path.display()))?;
        Ok(())
    }
}

/// Reads a session file, telling its kind from its content.
///
/// # Errors
/// When the file cannot be read or is not a readable Tonus session.
pub fn load_session(path: &Path) -> Result<Session> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    read_session(&bytes).with_context(|| format!("{} is not a readable Tonus session", path.display()))
}
