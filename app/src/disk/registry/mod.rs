//! The registry of patients and their sessions (issue 14): a data folder whose files are the
//! source of truth, and an index over them for quick questions ("this patient's sessions in
//! time order, with their metrics").
//!
//! A data folder `DIR` holds
//! - `DIR/patients/*.ron`: one small RON file per patient (pseudonym, affected side, notes,
//!   when added), created whole or not at all and never two for one pseudonym (an exclusive
//!   hard link: two consoles adding the same pseudonym at once get one patient and one refusal);
//! - `DIR/plans/*.ron`: therapy plans for every patient, and `DIR/plans/PATIENT/*.ron` (the
//!   folder named as the patient's file) a patient's own (`tonus plan add`, created whole and
//!   never over another);
//! - `DIR/sessions/`: the session files (`simulate`, `run` and `rerun` given `--data` record
//!   there; `registry import` copies files there);
//! - `DIR/registry.sqlite`: the index ([`Registry`], kept by [`sqlite::SqliteRegistry`]), which
//!   [`DataFolder::rebuild`] recreates from the two folders above: deleting or damaging it loses
//!   nothing.
//!
//! The index sits behind the one narrow trait [`Registry`] so that a clinic's server database
//! can be put behind it later without touching the commands or the console. Nothing here runs
//! on the control thread: commands register a session after its recording is closed.

pub mod index;
pub mod progress;
pub mod sqlite;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use index::SessionEntry;

/// Which arm is affected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AffectedSide {
    /// The left arm.
    Left,
    /// The right arm.
    Right,
}

impl AffectedSide {
    /// `left` or `right`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Right => "right",
        }
    }

    /// From `left` or `right`.
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "left" => Some(Self::Left),
            "right" => Some(Self::Right),
            _ => None,
        }
    }
}

/// A patient: a pseudonym only, never a name.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Patient {
    /// The pseudonym (unique in a data folder; Tonus cannot tell one that is a real name).
    pub pseudonym: String,
    /// The affected side, when known.
    #[serde(default)]
    pub affected_side: Option<AffectedSide>,
    /// Free notes.
    #[serde(default)]
    pub notes: String,
    /// When the patient was added (seconds since 1970; 0 when made from a session file).
    #[serde(default)]
    pub created_unix_secs: u64,
}

/// The index's one interface. Implementations keep it consistent under several processes at
/// once (two consoles on one data folder).
pub trait Registry: Send {
    /// Adds `p` (or refreshes it, when the pseudonym is known: the patient files are the truth).
    ///
    /// # Errors
    /// When the index cannot be written.
    fn put_patient(&mut self, p: &Patient) -> Result<()>;
    /// Every patient, by pseudonym.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn patients(&self) -> Result<Vec<Patient>>;
    /// The patient with `pseudonym`, if known.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn patient(&self, pseudonym: &str) -> Result<Option<Patient>>;
    /// Registers (or re-registers) a session; its patient must be known.
    ///
    /// # Errors
    /// An unknown patient, or an index that cannot be written.
    fn put_session(&mut self, s: &SessionEntry) -> Result<()>;
    /// The session registered with this content hash, if any (its file).
    ///
    /// # Errors
    /// When the index cannot be read.
    fn session_with_hash(&self, content_hash: &str) -> Result<Option<String>>;
    /// A patient's sessions in time order (start, then file).
    ///
    /// # Errors
    /// When the index cannot be read.
    fn sessions_of(&self, pseudonym: &str) -> Result<Vec<SessionEntry>>;
    /// Registers (or re-registers) a plan file; its patient, when it has one, must be known.
    ///
    /// # Errors
    /// An unknown patient, or an index that cannot be written.
    fn put_plan(&mut self, p: &PlanEntry) -> Result<()>;
    /// The plans for every patient, and `pseudonym`'s own when given, by file.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn plans(&self, pseudonym: Option<&str>) -> Result<Vec<PlanEntry>>;
    /// Replaces the whole index with `patients`, `sessions` and `plans`, at once for every
    /// reader.
    ///
    /// # Errors
    /// When the index cannot be written (it is then left as it was).
    fn replace_all(&mut self, patients: &[Patient], sessions: &[SessionEntry], plans: &[PlanEntry]) -> Result<()>;
}

/// A therapy plan kept in the data folder.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlanEntry {
    /// The file, relative to the data folder: `plans/NAME.ron` (for every patient) or
    /// `plans/PATIENT/NAME.ron` (one patient's).
    pub file: String,
    /// The plan's name.
    pub name: String,
    /// The patient it is kept for (null: every patient).
    pub pseudonym: Option<String>,
    /// Its blocks.
    pub blocks: usize,
    /// Its length, s.
    pub duration_secs: f64,
}

impl PlanEntry {
    fn of(file: String, plan: &control_core::config::Plan, pseudonym: Option<&str>) -> Self {
        Self {
            file,
            name: plan.name.clone(),
            pseudonym: pseudonym.map(str::to_owned),
            blocks: plan.blocks.len(),
            duration_secs: plan.duration_secs(),
        }
    }
}

/// The index file's name in a data folder.
pub const INDEX_FILE: &str = "registry.sqlite";

/// A data folder and its index.
pub struct DataFolder {
    dir: PathBuf,
    registry: Box<dyn Registry>,
}

/// What [`DataFolder::rebuild`] and [`DataFolder::import`] did.
#[derive(Debug, Default, Serialize)]
pub struct Indexed {
    /// Patients in the index after it.
    pub patients: usize,
    /// Sessions registered (or copied in and registered).
    pub sessions: usize,
    /// Files left out, each with why.
    pub skipped: Vec<Skipped>,
}

/// A file left out of the index.
#[derive(Debug, Serialize)]
pub struct Skipped {
    /// The file.
    pub file: String,
    /// Why.
    pub reason: String,
}

impl DataFolder {
    /// Opens (creating when needed) the data folder `dir` and its index. A damaged index is
    /// refused with the way out (`tonus registry rebuild`).
    ///
    /// # Errors
    /// When the folder cannot be made or the index cannot be opened.
    pub fn open(dir: &Path) -> Result<Self> {
        Self::create_folders(dir)?;
        let registry = sqlite::SqliteRegistry::open(&dir.join(INDEX_FILE))?;
        Ok(Self { dir: dir.to_owned(), registry: Box::new(registry) })
    }

    fn create_folders(dir: &Path) -> Result<()> {
        for d in [dir.to_owned(), dir.join("sessions"), dir.join("patients"), dir.join("plans")] {
            std::fs::create_dir_all(&d).with_context(|| format!("cannot create the data folder {}", d.display()))?;
        }
        Ok(())
    }

    /// The folder.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where sessions are recorded.
    #[must_use]
    pub fn sessions_dir(&self) -> PathBuf {
        self.dir.join("sessions")
    }

    /// The index.
    #[must_use]
    pub fn registry(&self) -> &dyn Registry {
        self.registry.as_ref()
    }

    /// Registers `entry` as it is (benchmarks and tests; commands use [`Self::register`]).
    ///
    /// # Errors
    /// As [`Registry::put_session`].
    pub fn put_session(&mut self, entry: &SessionEntry) -> Result<()> {
        self.registry.put_session(entry)
    }

    /// Adds a patient: its file first (the truth), then the index.
    ///
    /// # Errors
    /// A pseudonym already in the folder, or files that cannot be written.
    pub fn add_patient(&mut self, p: &Patient) -> Result<()> {
        write_patient_file(&self.dir.join("patients"), p)?;
        self.registry.put_patient(p)
    }

    /// The patient with `pseudonym`, or an error naming it and the patients there are.
    ///
    /// # Errors
    /// An unknown pseudonym.
    pub fn known_patient(&self, pseudonym: &str) -> Result<Patient> {
        if let Some(p) = self.registry.patient(pseudonym)? {
            return Ok(p);
        }
        let known: Vec<String> = self
            .registry
            .patients()?
            .into_iter()
            .map(|p| format!("\"{}\"", crate::text::printable(&p.pseudonym)))
            .collect();
        let list = if known.is_empty() { "none yet".to_owned() } else { known.join(", ") };
        bail!(
            "unknown patient \"{}\" in the data folder {} (patients: {list}); add it with `tonus patient add`",
            crate::text::printable(pseudonym),
            self.dir.display()
        )
    }

    /// A new session file for `pseudonym` in the sessions folder, claimed (created empty) so
    /// that no other process records into the same name.
    ///
    /// # Errors
    /// When the folder cannot be written.
    pub fn claim_session_path(&self, pseudonym: &str) -> Result<PathBuf> {
        claim_session_path(&self.sessions_dir(), pseudonym)
    }

    /// Where each block of `plan` starts for `pseudonym`: the levels the patient's last session
    /// of the plan left them at (among the newest fifty), and that session's file; nothing
    /// (the plan's own levels) when none of them ran it.
    #[must_use]
    pub fn plan_levels(
        &self,
        pseudonym: &str,
        plan: &control_core::config::Plan,
    ) -> (Vec<Option<f64>>, Option<String>) {
        let Ok(sessions) = self.registry.sessions_of(pseudonym) else { return (Vec::new(), None) };
        for entry in sessions.iter().rev().take(50) {
            let Ok(bytes) = std::fs::read(self.dir.join(&entry.file)) else { continue };
            let Ok(recovered) = crate::disk::recording::read(&bytes) else { continue };
            if let Some(levels) = control_core::session::plan::levels_from(plan, &recovered.session.events) {
                return (levels, Some(entry.file.clone()));
            }
        }
        (Vec::new(), None)
    }

    /// The plans kept in the folder for every patient (`DIR/plans/*.ron`, labelled by file
    /// name), then `pseudonym`'s own (`PSEUDONYM: file`), each read from its file and checked
    /// (or why it cannot be used).
    #[must_use]
    pub fn plans(&self, pseudonym: Option<&str>) -> Vec<(String, Result<control_core::config::Plan, String>)> {
        let mut plans = plans_in(&self.dir.join("plans"), "");
        if let Some(p) = pseudonym {
            plans.extend(plans_in(&self.patient_plans_dir(p), &format!("{}: ", crate::text::printable(p))));
        }
        plans
    }

    /// `path` relative to the folder, as the index names files.
    fn relative(&self, path: &Path) -> String {
        path.strip_prefix(&self.dir).unwrap_or(path).to_string_lossy().into_owned()
    }

    /// The folder of `pseudonym`'s own plans.
    fn patient_plans_dir(&self, pseudonym: &str) -> PathBuf {
        let file = patient_file_name(pseudonym, 1);
        self.dir.join("plans").join(file.trim_end_matches(".ron"))
    }

    /// Keeps the plan in the file `from` in the folder: for every patient, or for `pseudonym`
    /// (who must be known) only. It is checked first, and never replaces a plan file of the
    /// same name.
    ///
    /// # Errors
    /// A plan that cannot be read or is invalid, an unknown patient, a plan file of that name
    /// there already, or a folder that cannot be written.
    pub fn add_plan(&mut self, from: &Path, pseudonym: Option<&str>) -> Result<PlanEntry> {
        let (text, plan) = crate::disk::files::plan_text_as("plan", from)?;
        if let Some(p) = pseudonym {
            self.known_patient(p)?;
        }
        let dir = match pseudonym {
            Some(p) => self.patient_plans_dir(p),
            None => self.dir.join("plans"),
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let stem = from.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let safe: String = stem
            .chars()
            .take(60)
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
            .collect();
        let name = format!("{}.ron", if safe.is_empty() { "plan".to_owned() } else { safe });
        let path = dir.join(&name);
        with_temp_file(&dir, &name, &text, |tmp| match std::fs::hard_link(tmp, &path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => bail!(
                "a plan file {} is in the data folder already: rename the plan's file to keep both",
                path.display()
            ),
            Err(e) => Err(e).with_context(|| format!("cannot write {}", path.display())),
        })?;
        let entry = PlanEntry::of(self.relative(&path), &plan, pseudonym);
        self.registry.put_plan(&entry)?;
        Ok(entry)
    }

    /// The plan files of the folder as index entries (for a rebuild): every patient's, then
    /// each known patient's own; files that are not valid plans, and folders of no known
    /// patient, are left out with why.
    fn plan_files(&self, patients: &[Patient], skipped: &mut Vec<Skipped>) -> Vec<PlanEntry> {
        let mut out = Vec::new();
        let mut take = |dir: &Path, pseudonym: Option<&str>, skipped: &mut Vec<Skipped>| {
            for (path, plan) in plan_paths(dir) {
                let rel = self.relative(&path);
                match plan {
                    Ok(plan) => out.push(PlanEntry::of(rel, &plan, pseudonym)),
                    Err(reason) => skipped.push(Skipped { file: rel, reason }),
                }
            }
        };
        take(&self.dir.join("plans"), None, skipped);
        let own: Vec<(PathBuf, &str)> =
            patients.iter().map(|p| (self.patient_plans_dir(&p.pseudonym), p.pseudonym.as_str())).collect();
        let Ok(entries) = std::fs::read_dir(self.dir.join("plans")) else { return out };
        let mut dirs: Vec<PathBuf> = entries.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.is_dir()).collect();
        dirs.sort();
        for d in dirs {
            match own.iter().find(|(dir, _)| *dir == d) {
                Some((_, p)) => take(&d, Some(p), skipped),
                None => skipped.push(Skipped {
                    file: self.relative(&d),
                    reason: "a plan folder of no patient in the data folder".into(),
                }),
            }
        }
        out
    }

    /// Registers the closed session file `path` (inside the data folder) for its patient, who
    /// must be known. Returns the entry.
    ///
    /// # Errors
    /// A file that cannot be read, or an unknown patient.
    pub fn register(&mut self, path: &Path) -> Result<SessionEntry> {
        let entry = index::entry_of(&self.dir, path)?;
        self.known_patient(&entry.pseudonym)?;
        self.registry.put_session(&entry)?;
        Ok(entry)
    }

    /// Recreates the index from the patient files and every session file under
    /// `DIR/sessions` (a patient without a file, met in a session, gets one).
    ///
    /// # Errors
    /// When the folders cannot be read or the index cannot be written.
    pub fn rebuild(dir: &Path) -> Result<Indexed> {
        Self::create_folders(dir)?;
        let index = dir.join(INDEX_FILE);
        let registry = match sqlite::SqliteRegistry::open(&index) {
            Ok(r) => r,
            Err(e) => {
                // A damaged index is kept aside (never deleted) and a new one made.
                let aside = sqlite::move_aside(&index)?;
                crate::errln!(
                    "tonus: note: the index could not be opened ({e:#}); kept as {} and made anew",
                    aside.display()
                );
                sqlite::SqliteRegistry::open(&index)?
            }
        };
        let mut folder = Self { dir: dir.to_owned(), registry: Box::new(registry) };
        let mut patients = read_patient_files(&dir.join("patients"))?;
        let mut done = Indexed::default();
        let mut sessions: Vec<SessionEntry> = Vec::new();
        for path in index::session_files(&folder.sessions_dir())? {
            match index::entry_of(dir, &path) {
                Ok(e) => sessions.push(e),
                Err(e) => done.skipped.push(Skipped { file: path.display().to_string(), reason: format!("{e:#}") }),
            }
        }
        for s in &sessions {
            if !patients.iter().any(|p| p.pseudonym == s.pseudonym) {
                patients.push(patient_of_a_session(dir, &s.pseudonym)?);
            }
        }
        let plans = folder.plan_files(&patients, &mut done.skipped);
        folder.registry.replace_all(&patients, &sessions, &plans)?;
        done.patients = patients.len();
        done.sessions = sessions.len();
        Ok(done)
    }

    /// Copies the session files in `from` (not its subfolders) into the sessions folder and
    /// registers them; a file whose content is registered already is left out, and a patient
    /// not yet in the folder is added (pseudonym only).
    ///
    /// # Errors
    /// When `from` cannot be read or the data folder cannot be written.
    pub fn import(&mut self, from: &Path) -> Result<Indexed> {
        let mut done = Indexed::default();
        let entries = std::fs::read_dir(from).with_context(|| format!("cannot read the folder {}", from.display()))?;
        let mut files: Vec<PathBuf> = Vec::new();
        for e in entries {
            let p = e.with_context(|| format!("cannot read the folder {}", from.display()))?.path();
            if p.is_file() {
                files.push(p);
            }
        }
        files.sort();
        for path in files {
            if !crate::disk::recording::looks_like_mcap(&path) {
                done.skipped.push(Skipped { file: path.display().to_string(), reason: "not a session file".into() });
                continue;
            }
            match self.import_one(&path) {
                Ok(None) => done.sessions += 1,
                Ok(Some(why)) => done.skipped.push(Skipped { file: path.display().to_string(), reason: why }),
                Err(e) => done.skipped.push(Skipped { file: path.display().to_string(), reason: format!("{e:#}") }),
            }
        }
        done.patients = self.registry.patients()?.len();
        Ok(done)
    }

    /// One file of [`Self::import`]: `Ok(Some(why))` when it is left out. The file is hashed
    /// to find it among the registered ones, and read as a session once, as its copy.
    fn import_one(&mut self, path: &Path) -> Result<Option<String>> {
        let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        if let Some(file) = self.registry.session_with_hash(&index::content_hash(&bytes))? {
            return Ok(Some(format!("already registered as {file}")));
        }
        let name = path.file_name().map_or_else(|| "imported.session".into(), |n| n.to_string_lossy().into_owned());
        let copy = claim_in(&self.sessions_dir(), &name)?;
        std::fs::write(&copy, &bytes)
            .with_context(|| format!("cannot copy {} to {}", path.display(), copy.display()))?;
        let entry = index::entry_of(&self.dir, &copy)?;
        if self.registry.patient(&entry.pseudonym)?.is_none() {
            let p = patient_of_a_session(&self.dir, &entry.pseudonym)?;
            self.registry.put_patient(&p)?;
        }
        self.registry.put_session(&entry)?;
        Ok(None)
    }
}

/// A new session file for `pseudonym` in `dir` (`YYYY-MM-DD_HHMMSS_PSEUDONYM.session`, then
/// `…-2.session` and on when taken), claimed — created empty, exclusively — so that no other
/// process records into the same name.
///
/// # Errors
/// When the folder cannot be written.
pub fn claim_session_path(dir: &Path, pseudonym: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create the folder {}", dir.display()))?;
    let first = crate::disk::dates::session_path(dir, pseudonym);
    let name = first.file_name().map_or_else(|| "session.session".into(), |n| n.to_string_lossy().into_owned());
    claim_in(dir, &name)
}

/// `name` in `dir`, or `name-2`, `name-3`… before its extension when taken, claimed (created
/// empty, exclusively: of two processes claiming one name, one gets the next).
///
/// # Errors
/// When the folder cannot be written.
fn claim_in(dir: &Path, name: &str) -> Result<PathBuf> {
    let (stem, ext) = name.rsplit_once('.').map_or((name, ""), |(s, e)| (s, e));
    for n in 1..10_000u32 {
        let file = match (n, ext) {
            (1, _) => name.to_owned(),
            (_, "") => format!("{stem}-{n}"),
            _ => format!("{stem}-{n}.{ext}"),
        };
        let path = dir.join(file);
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(_) => return Ok(path),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
        }
    }
    bail!("no free file name for {} in {}", crate::text::printable(name), dir.display())
}

/// The patient (pseudonym only) of a session whose pseudonym has no patient file in the data
/// folder `dir` yet: its file written, or the one another process wrote meanwhile kept.
fn patient_of_a_session(dir: &Path, pseudonym: &str) -> Result<Patient> {
    let p =
        Patient { pseudonym: pseudonym.to_owned(), affected_side: None, notes: String::new(), created_unix_secs: 0 };
    match write_patient_file(&dir.join("patients"), &p) {
        // Another process added it meanwhile: the same patient.
        Err(e) if e.downcast_ref::<DuplicatePatient>().is_none() => Err(e),
        _ => Ok(p),
    }
}

/// The refusal of a pseudonym that is in the folder already.
#[derive(Debug, thiserror::Error)]
#[error("a patient \"{0}\" is in the data folder already")]
pub struct DuplicatePatient(pub String);

/// A patient file's name: the pseudonym's letters, digits and `-` (others `_`), and a hash of
/// the whole pseudonym, so that `P 1` and `P_1` get files of their own.
fn patient_file_name(pseudonym: &str, n: u32) -> String {
    let safe: String =
        pseudonym.chars().take(40).map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    let hash = crc32fast::hash(pseudonym.as_bytes());
    if n == 1 { format!("{safe}.{hash:08x}.ron") } else { format!("{safe}.{hash:08x}-{n}.ron") }
}

/// The `*.ron` files of `dir` (not its subfolders), by name, each read as a plan (or why not).
fn plan_paths(dir: &Path) -> Vec<(PathBuf, Result<control_core::config::Plan, String>)> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron") && !p.is_dir())
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let plan = crate::disk::files::plan_as("plan", &p).map_err(|e| format!("{e:#}"));
            (p, plan)
        })
        .collect()
}

/// The plans of `dir`, labelled `prefix` and the file's name.
fn plans_in(dir: &Path, prefix: &str) -> Vec<(String, Result<control_core::config::Plan, String>)> {
    plan_paths(dir)
        .into_iter()
        .map(|(p, plan)| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            (format!("{prefix}{name}"), plan)
        })
        .collect()
}

/// Writes `p`'s file in `dir`, whole (a temporary file linked into place) and only when no file
/// holds its pseudonym yet.
fn write_patient_file(dir: &Path, p: &Patient) -> Result<()> {
    let text = ron::ser::to_string_pretty(p, ron::ser::PrettyConfig::default()).context("cannot write a patient")?;
    with_temp_file(dir, &p.pseudonym, &format!("{text}\n"), |tmp| {
        for n in 1..1000u32 {
            let path = dir.join(patient_file_name(&p.pseudonym, n));
            match std::fs::hard_link(tmp, &path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    // The same pseudonym, or a name that collides on a case-blind disk.
                    if read_patient_file(&path).is_ok_and(|q| q.pseudonym == p.pseudonym) {
                        return Err(DuplicatePatient(p.pseudonym.clone()).into());
                    }
                }
                Err(e) => return Err(e).with_context(|| format!("cannot write {}", path.display())),
            }
        }
        bail!("no free file name for the patient {}", crate::text::printable(&p.pseudonym))
    })
}

/// Writes `text` whole into a temporary file in `dir` (named by the process and `key`), hands
/// it to `place` (which links it into place: created whole, or not at all), then removes it.
fn with_temp_file<T>(dir: &Path, key: &str, text: &str, place: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let tmp = dir.join(format!(".new-{}-{}.tmp", std::process::id(), crc32fast::hash(key.as_bytes())));
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    let result = place(&tmp);
    let _ = std::fs::remove_file(&tmp);
    result
}

fn read_patient_file(path: &Path) -> Result<Patient> {
    let text = crate::disk::files::read_text(path)?;
    ron::from_str(&text).with_context(|| format!("{} is not a patient file", path.display()))
}

/// Every patient file in `dir` (a damaged one is named on stderr and left out).
fn read_patient_files(dir: &Path) -> Result<Vec<Patient>> {
    let mut out: Vec<Patient> = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read the folder {}", dir.display()))?;
    let mut paths: Vec<PathBuf> = Vec::new();
    for e in entries {
        let p = e.with_context(|| format!("cannot read the folder {}", dir.display()))?.path();
        if p.extension().is_some_and(|x| x == "ron") && p.is_file() {
            paths.push(p);
        }
    }
    paths.sort();
    for p in paths {
        match read_patient_file(&p) {
            Ok(patient) if out.iter().any(|q| q.pseudonym == patient.pseudonym) => {
                crate::errln!("tonus: warning: {} repeats the patient {}; left out", p.display(), patient.pseudonym);
            }
            Ok(patient) => out.push(patient),
            Err(e) => crate::errln!("tonus: warning: skipped {e:#}"),
        }
    }
    out.sort_by(|a, b| a.pseudonym.cmp(&b.pseudonym));
    Ok(out)
}

/// The data folder when `--data` is not given: the platform's data folder for Tonus
/// (`~/.local/share/tonus` on Linux).
///
/// # Errors
/// When the platform has no home folder.
pub fn default_data_dir() -> Result<PathBuf> {
    directories::ProjectDirs::from("", "", "tonus")
        .map(|d| d.data_dir().to_owned())
        .context("no data folder on this system (no home folder); give --data DIR")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patient_files_are_one_per_pseudonym() {
        let dir = std::env::temp_dir().join(format!("tonus-patients-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let p = |s: &str| Patient {
            pseudonym: s.into(),
            affected_side: Some(AffectedSide::Left),
            notes: "n".into(),
            created_unix_secs: 5,
        };
        write_patient_file(&dir, &p("P 1")).expect("first");
        write_patient_file(&dir, &p("P_1")).expect("a pseudonym with the same safe name");
        let e = write_patient_file(&dir, &p("P 1")).expect_err("a duplicate");
        assert!(e.downcast_ref::<DuplicatePatient>().is_some(), "{e:#}");
        let all = read_patient_files(&dir).expect("read");
        assert_eq!(all, vec![p("P 1"), p("P_1")]);
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(&dir).expect("dir").count(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
