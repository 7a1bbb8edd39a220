//! Reading and writing Tonus files at the binary's edge: configs, sessions.
//!
//! Every error names the file and what is wrong with it.

use crate::disk::regular::{being_written, open_regular};
use anyhow::{Context, Result};
use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::session::{Event, Sample, Session, SessionHeader};
use std::path::Path;

/// Reads a text file, naming it in the error.
///
/// # Errors
/// When the file cannot be read or is not UTF-8.
pub fn read_text(path: &Path) -> Result<String> {
    read_text_up_to(path, MAX_TEXT_BYTES)
}

/// The most a text input may hold (a config, a key, a patient file: a few kB; a perturbation
/// recording's CSV of minutes at 1 kHz: a few MB), bytes.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// The text of the file `path`, of at most `max` bytes: a device, a fifo or a folder is refused
/// without waiting on it (`/dev/zero` would otherwise be read until memory runs out), and so is
/// a longer file, before it is read.
///
/// # Errors
/// When the file cannot be read, is not a regular file, is longer than `max` or is not UTF-8.
pub fn read_text_up_to(path: &Path, max: u64) -> Result<String> {
    use std::io::Read as _;
    let file = open_regular(path).with_context(|| format!("cannot read {}", path.display()))?;
    let len = file.metadata().with_context(|| format!("cannot read {}", path.display()))?.len();
    if len > max {
        anyhow::bail!(
            "cannot read {}: {len} bytes, more than the {max} bytes an input of this kind may hold",
            path.display()
        );
    }
    let mut text = String::with_capacity(usize::try_from(len).unwrap_or(0));
    // Never more than the cap, should the file grow meanwhile.
    file.take(max + 1).read_to_string(&mut text).with_context(|| format!("cannot read {}", path.display()))?;
    if text.len() as u64 > max {
        anyhow::bail!("cannot read {}: it grew past {max} bytes while it was read", path.display());
    }
    // A byte-order mark (some Windows editors write one) is not part of the document.
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_owned(),
        None => text,
    })
}

/// The text of the file `path` given with `option` (`--robot`): an error names both.
///
/// # Errors
/// When the file cannot be read.
pub fn option_text(option: &str, path: &Path) -> Result<String> {
    read_text(path).with_context(|| format!("{option} {}", path.display()))
}

/// The document in the file `path` given with `option`, read with `parse`; an error names the
/// option and the file.
fn option_file<T, E>(option: &str, path: &Path, parse: impl FnOnce(&str) -> Result<T, E>) -> Result<T>
where
    E: std::error::Error + Send + Sync + 'static,
{
    parse(&option_text(option, path)?).with_context(|| format!("{option} {}", path.display()))
}

/// The robot config from `path`, or the shipped simulator config.
///
/// # Errors
/// When the file cannot be read or is not a valid robot config.
pub fn robot_config(path: Option<&Path>) -> Result<RobotConfig> {
    match path {
        None => Ok(RobotConfig::simulator_default()),
        Some(p) => option_file("--robot", p, RobotConfig::from_ron),
    }
}

/// The robot config from `path` (or the shipped simulator's) with the device link's pairing
/// key from `pairing_key_file` when one is given (it replaces the config's).
///
/// # Errors
/// When a file cannot be read, the config is not valid, or the key file holds no key.
pub fn robot_config_with_key(path: Option<&Path>, pairing_key_file: Option<&Path>) -> Result<RobotConfig> {
    let mut robot = robot_config(path)?;
    if let Some(file) = pairing_key_file {
        robot.pairing_key = Some(pairing_key(file)?);
    }
    Ok(robot)
}

/// The pairing key in `path`: 64 hexadecimal digits.
///
/// # Errors
/// When the file cannot be read or holds no key.
pub fn pairing_key(path: &Path) -> Result<control_core::config::PairingKey> {
    option_file("--pairing-key-file", path, control_core::config::PairingKey::from_hex)
}

/// The protocol from `path`, or the shipped seed-000 tracking protocol.
///
/// # Errors
/// When the file cannot be read or is not a valid protocol.
pub fn protocol(path: Option<&Path>) -> Result<Protocol> {
    match path {
        None => Ok(Protocol::seed000()),
        Some(p) => option_file("--protocol", p, Protocol::from_ron),
    }
}

/// A therapy plan from `path` (`--plan`).
///
/// # Errors
/// When the file cannot be read or is not a valid plan.
pub fn plan(path: &Path) -> Result<control_core::config::Plan> {
    plan_as("--plan", path)
}

/// A therapy plan from `path`, an error naming it as `what` (`--plan`, `plan`).
///
/// # Errors
/// When the file cannot be read or is not a valid plan.
pub fn plan_as(what: &str, path: &Path) -> Result<control_core::config::Plan> {
    plan_text_as(what, path).map(|(_, plan)| plan)
}

/// A therapy plan from `path` and the text it was read from (what a copy keeps is what was
/// checked), an error naming it as `what`.
///
/// # Errors
/// When the file cannot be read or is not a valid plan.
pub fn plan_text_as(what: &str, path: &Path) -> Result<(String, control_core::config::Plan)> {
    // A plan is a page of text: a device, a fifo or a huge file is refused before it is read
    // (a plan folder's `/dev/zero` link would otherwise hang the console at its start).
    const MAX_PLAN_BYTES: u64 = 1 << 20;
    if let Ok(m) = std::fs::metadata(path) {
        if !m.is_file() {
            anyhow::bail!("{what} {}: not a regular file", path.display());
        }
        if m.len() > MAX_PLAN_BYTES {
            anyhow::bail!("{what} {}: {} bytes, more than a plan's 1 MiB", path.display(), m.len());
        }
    }
    let text = option_text(what, path)?;
    let plan = control_core::config::Plan::from_ron(&text).with_context(|| format!("{what} {}", path.display()))?;
    Ok((text, plan))
}

/// A virtual patient: a shipped one by name, or a RON file when `name` is a path to one.
///
/// # Errors
/// When the name is unknown and no such file exists, or the file is invalid.
pub fn patient(name: &str) -> Result<PatientConfig> {
    let path = Path::new(name);
    let builtin = matches!(name, "none" | "healthy" | "impaired");
    // A name with a folder or a `.ron` ending is a file: a missing one is "cannot read".
    let looks_like_file =
        name.contains(std::path::MAIN_SEPARATOR) || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ron"));
    if !builtin && (path.is_file() || looks_like_file) {
        return option_file("--patient", path, PatientConfig::from_ron);
    }
    PatientConfig::builtin(name).with_context(|| format!("--patient {name}: not a virtual patient nor a patient file"))
}

/// A session being recorded to a file, sample by sample (see `recording` for the format).
pub struct SessionFile {
    path: std::path::PathBuf,
    recorder: crate::disk::recording::Recorder<crate::disk::recording::SyncingFile>,
}

impl SessionFile {
    /// Creates the file (and its folder) and writes the manifest.
    ///
    /// # Errors
    /// As [`crate::disk::recording::create`].
    pub fn create(path: &Path, header: &SessionHeader) -> Result<Self> {
        Ok(Self { path: path.to_owned(), recorder: crate::disk::recording::create(path, header)? })
    }

    /// Appends a sample (on disk within 100 ms).
    ///
    /// # Errors
    /// When writing fails: the OS's reason, and what of the session is kept.
    pub fn push(&mut self, sample: &Sample) -> Result<()> {
        self.recorder.push(sample).map_err(|e| write_failed(&self.path, &e))
    }

    /// Records an event at once.
    ///
    /// # Errors
    /// When writing fails: the OS's reason, and what of the session is kept.
    pub fn event(&mut self, event: &Event) -> Result<()> {
        self.recorder.event(event).map_err(|e| write_failed(&self.path, &e))
    }

    /// Samples written so far.
    #[must_use]
    pub const fn samples(&self) -> u64 {
        self.recorder.samples()
    }

    /// Samples in chunks on disk: after a failed write, those the file keeps.
    #[must_use]
    pub const fn samples_kept(&self) -> u64 {
        self.recorder.samples_kept()
    }

    /// The file.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the last samples, `events`, the dropped-sample count and closes the file.
    ///
    /// # Errors
    /// When writing fails: the OS's reason, and what of the session is kept.
    pub fn finish(self, events: &[Event], dropped_samples: u64) -> Result<()> {
        self.finish_counted(events, dropped_samples, 0)
    }

    /// [`SessionFile::finish`] with the count of loop events the control loop dropped.
    ///
    /// # Errors
    /// When writing fails: the OS's reason, and what of the session is kept.
    pub fn finish_counted(self, events: &[Event], dropped_samples: u64, dropped_events: u64) -> Result<()> {
        let path = self.path;
        self.recorder.finish_counted(events, dropped_samples, dropped_events).map_err(|e| write_failed(&path, &e))
    }
}

/// Writes `session` to `out` whole: recorded into a partial file beside it (see
/// [`crate::disk::output::partial_beside`]) and renamed over `out` only when it is closed, so
/// a failed or interrupted write leaves nothing half-written.
///
/// # Errors
/// When the file cannot be written (the partial file is removed).
pub fn write_session_whole(out: &Path, session: &Session, place: crate::disk::output::Place) -> Result<()> {
    let partial = crate::disk::output::partial_beside(out, place)?;
    let written = (|| {
        let mut file = SessionFile::create(&partial, &session.header)?;
        for sample in &session.samples {
            file.push(sample)?;
        }
        file.finish(&session.events, 0)
    })();
    if let Err(e) = written {
        crate::disk::output::discard_partial(&partial);
        return Err(e);
    }
    crate::disk::output::put_in_place(&partial, out)
}

/// A failed write of the session file at `path`: the OS's reason (the innermost error), and
/// that what was recorded before stays readable there (every block is its own chunk).
fn write_failed(path: &Path, e: &anyhow::Error) -> anyhow::Error {
    anyhow::anyhow!(
        "cannot write {p}: {reason}; what was recorded before is kept in {p}, readable (`tonus report {p}`)",
        p = path.display(),
        reason = e.root_cause(),
    )
}

/// Reads a session file; a truncated or damaged one is recovered up to its last good part, with
/// a warning on stderr saying how much was kept.
///
/// # Errors
/// When the file cannot be read or is not a readable Tonus session (the error names the file).
pub fn load_session(path: &Path) -> Result<Session> {
    Ok(load_recovered(path)?.session)
}

/// [`load_session`] with what the reading had to leave out (the warning is printed too).
///
/// # Errors
/// As [`load_session`].
pub fn load_recovered(path: &Path) -> Result<crate::disk::recording::Recovered> {
    // Read as far as its structure reaches (a sparse file of gigabytes of nothing is not read
    // whole), and never from a device or a fifo.
    let loaded =
        crate::disk::recording::source::load(path).with_context(|| format!("cannot read {}", path.display()))?;
    let unread = loaded.unread_note();
    let mut r = crate::disk::recording::read(&loaded.bytes).with_context(|| match &unread {
        Some(note) => format!("{} ({note})", path.display()),
        None => format!("{}", path.display()),
    })?;
    if let Some(note) = unread {
        r.warning = Some(r.warning.map_or_else(|| note.clone(), |w| format!("{w}; {note}")));
    }
    // A recording still locked by its writer is not one that ended early: it goes on.
    if r.warning.as_deref().is_some_and(|w| w.starts_with("the recording was not closed")) && being_written(path) {
        let n = r.session.samples.len();
        r.warning = Some(format!("is being recorded by another process: read as far as it is now ({n} samples)"));
    }
    if let Some(w) = &r.warning {
        crate::errln!("tonus: warning: {}: {w}", path.display());
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_of_text_refuse_devices_fifos_and_huge_files_without_waiting() {
        let dir = tempfile::tempdir().expect("temp dir");
        let fifo = dir.path().join("key.fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
        assert!(made.success());
        // Returns at once (no writer ever comes): the open does not wait on the fifo.
        for p in [Path::new("/dev/zero"), fifo.as_path(), dir.path()] {
            let e = format!("{:#}", read_text(p).expect_err("refused"));
            assert!(e.contains("not a regular file") || e.contains("Is a directory"), "{}: {e}", p.display());
        }
        let big = dir.path().join("big.ron");
        let f = std::fs::File::create(&big).expect("big");
        f.set_len(MAX_TEXT_BYTES + 1).expect("sparse");
        let e = format!("{:#}", read_text(&big).expect_err("refused"));
        assert!(e.contains("more than the 67108864 bytes an input"), "{e}");
        assert!(being_written(&fifo).eq(&false));
    }

    #[test]
    fn a_byte_order_mark_is_not_part_of_the_document() {
        let p = std::env::temp_dir().join(format!("tonus-bom-{}.ron", std::process::id()));
        let shipped = control_core::config::SIMULATOR_ROBOT_RON;
        std::fs::write(&p, format!("\u{feff}{shipped}")).expect("write");
        assert_eq!(read_text(&p).expect("read"), shipped);
        assert_eq!(robot_config(Some(&p)).expect("a robot config with a BOM reads"), RobotConfig::simulator_default());
        let _ = std::fs::remove_file(&p);
    }
}
