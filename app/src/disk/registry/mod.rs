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

pub mod check;
pub mod index;
pub mod progress;
pub mod pseudonym;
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
    /// Why the index may not be written, if it may not: a damaged page (`PRAGMA quick_check`).
    /// A write to a damaged index would go ahead on what it misreads.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn damage(&self) -> Result<Option<String>> {
        Ok(None)
    }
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
    /// The folder cannot be written: it is read (from its index, or from its files when the
    /// index is missing or damaged), and every write is refused by name.
    read_only: bool,
}

/// The data folder locked against the other writers of the index: held by whoever writes the
/// folder's files and index together (adding a patient or a plan, registering, importing,
/// rebuilding), so that a rebuild never drops what another process adds while it runs and
/// two imports never copy one file twice. An advisory `flock` on the folder itself: no lock
/// file to plant a link at, and the kernel lets go when the process ends, however it ends.
struct FolderLock {
    _held: std::fs::File,
}

impl FolderLock {
    fn exclusive(dir: &Path) -> Result<Self> {
        let f = std::fs::File::open(dir).with_context(|| format!("cannot open the data folder {}", dir.display()))?;
        f.lock().with_context(|| format!("cannot lock the data folder {}", dir.display()))?;
        Ok(Self { _held: f })
    }
}

/// Whether files can be made in `dir` (an unnamed temporary file is made and dropped).
fn writable(dir: &Path) -> bool {
    match tempfile::tempfile_in(dir) {
        Ok(_) => true,
        Err(e) => !matches!(e.kind(), std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem),
    }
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
        if dir.is_dir() && !writable(dir) {
            return Self::open_read_only(dir);
        }
        Self::create_folders(dir)?;
        let index = dir.join(INDEX_FILE);
        let mut registry = sqlite::SqliteRegistry::open(&index)?;
        // A damaged page shows at the first query: named, with the way out.
        let damaged = || {
            format!(
                "the index {} is damaged (`tonus registry rebuild --data {}` makes it anew from the files)",
                index.display(),
                dir.display()
            )
        };
        if let Some(why) = registry.damage().with_context(damaged)? {
            return Err(anyhow::anyhow!("{why}")).with_context(damaged);
        }
        if !registry.complete().with_context(damaged)? {
            // A new index (the old one deleted, or never made) holds nothing of the files yet:
            // made from them now, under the folder's lock (another process opening it
            // meanwhile waits, then finds it complete).
            drop(registry);
            let lock = FolderLock::exclusive(dir)?;
            registry = sqlite::SqliteRegistry::open(&index)?;
            if !registry.complete()? {
                let mut folder = Self { dir: dir.to_owned(), registry: Box::new(registry), read_only: false };
                if folder.has_files() {
                    crate::errln!(
                        "tonus: note: the index {} was missing; made anew from the folder's files",
                        index.display()
                    );
                }
                let done = folder.rebuild_locked()?;
                for s in &done.skipped {
                    crate::errln!("tonus: note: left out of the index {}: {}", s.file, s.reason);
                }
                drop(lock);
                return Ok(folder);
            }
            drop(lock);
        }
        Ok(Self { dir: dir.to_owned(), registry: Box::new(registry), read_only: false })
    }

    /// A data folder that cannot be written: its index opened read-only when it is there and
    /// complete, else an index made in memory from its files (nothing written).
    fn open_read_only(dir: &Path) -> Result<Self> {
        let index = dir.join(INDEX_FILE);
        // Commits still in the write-ahead log are not read by a read-only open (nothing may
        // be written to replay them): the files are read instead.
        let wal = std::fs::metadata(dir.join(format!("{INDEX_FILE}-wal"))).is_ok_and(|m| m.len() > 0);
        let usable = if index.is_file() && !wal {
            match sqlite::SqliteRegistry::open_read_only(&index) {
                Ok(r) if r.complete().unwrap_or(false) => Some(r),
                Ok(_) => None,
                Err(e) => {
                    crate::errln!("tonus: note: {e:#}; the folder's files are read instead");
                    None
                }
            }
        } else {
            None
        };
        if let Some(r) = usable {
            return Ok(Self { dir: dir.to_owned(), registry: Box::new(r), read_only: true });
        }
        let mut folder =
            Self { dir: dir.to_owned(), registry: Box::new(sqlite::SqliteRegistry::in_memory()?), read_only: true };
        folder.rebuild_locked()?;
        Ok(folder)
    }

    /// Whether the folder holds patient or session files.
    fn has_files(&self) -> bool {
        let any = |d: PathBuf| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some());
        any(self.dir.join("patients")) || any(self.sessions_dir())
    }

    /// Whether the folder cannot be written (it is read only).
    #[must_use]
    pub const fn read_only(&self) -> bool {
        self.read_only
    }

    /// Refuses `what` in a read-only folder, naming it.
    fn writes(&self, what: &str) -> Result<()> {
        if self.read_only {
            bail!("the data folder {} is read only: cannot {what}", self.dir.display());
        }
        // A damaged index was refused when the folder was opened (`open` runs `quick_check`;
        // `rebuild` an integrity check): every writable folder came through one of them.
        Ok(())
    }

    fn create_folders(dir: &Path) -> Result<()> {
        if std::fs::metadata(dir).is_ok_and(|m| !m.is_dir()) {
            bail!("the data folder {} is not a folder", dir.display());
        }
        for d in [dir.to_owned(), dir.join("sessions"), dir.join("patients"), dir.join("plans")] {
            std::fs::create_dir_all(&d).with_context(|| format!("cannot create the data folder {}", d.display()))?;
            // Its subfolders are its own: a link there would have sessions and patients
            // written elsewhere (and the walks, which follow no link, refuse the folder).
            if d != dir && std::fs::symlink_metadata(&d).is_ok_and(|m| !m.is_dir()) {
                bail!(
                    "{} is not a folder of the data folder (a symbolic link?): Tonus writes there only into a folder of its own",
                    d.display()
                );
            }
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
        self.writes(&format!("add the patient \"{}\"", crate::text::printable(&p.pseudonym)))?;
        if let Some(why) = pseudonym::refusal(&p.pseudonym) {
            bail!("the pseudonym \"{}\" {why}", crate::text::printable(&p.pseudonym));
        }
        // Within what a patient file may hold when it is read back (64 KiB).
        let n = p.notes.chars().count();
        if n > crate::text::MAX_NOTE_CHARS {
            bail!("the notes must be at most {} characters, got {n}", crate::text::MAX_NOTE_CHARS);
        }
        let p = Patient { pseudonym: pseudonym::normalized(&p.pseudonym), ..p.clone() };
        let _lock = FolderLock::exclusive(&self.dir)?;
        write_patient_file(&self.dir.join("patients"), &p)?;
        self.registry.put_patient(&p)
    }

    /// The patient with `pseudonym`, or an error naming it and the patients there are.
    ///
    /// # Errors
    /// An unknown pseudonym.
    pub fn known_patient(&self, pseudonym: &str) -> Result<Patient> {
        if let Some(p) = self.registry.patient(pseudonym)? {
            return Ok(p);
        }
        let all = self.registry.patients()?;
        // A look-alike (another case, another normal form) is the same patient.
        let mut alike = all.iter().filter(|p| pseudonym::alike(&p.pseudonym, pseudonym));
        if let (Some(p), None) = (alike.next(), alike.next()) {
            return Ok(p.clone());
        }
        let known: Vec<String> =
            all.into_iter().map(|p| format!("\"{}\"", crate::text::printable(&p.pseudonym))).collect();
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
        self.writes("record a session")?;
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
            let Ok(bytes) = index::read_session_file(&self.dir.join(&entry.file)) else { continue };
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
        self.writes("keep a plan")?;
        let (text, plan) = crate::disk::files::plan_text_as("plan", from)?;
        let known = match pseudonym {
            Some(p) => Some(self.known_patient(p)?.pseudonym),
            None => None,
        };
        let pseudonym = known.as_deref();
        let _lock = FolderLock::exclusive(&self.dir)?;
        let dir = match pseudonym {
            Some(p) => self.patient_plans_dir(p),
            None => self.dir.join("plans"),
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        // A patient's plan folder is the folder's own: a link there would have the plan kept
        // elsewhere (and the readers, which follow no link, would not find it).
        if std::fs::symlink_metadata(&dir).is_ok_and(|m| !m.is_dir()) {
            bail!(
                "{} is not a folder of the data folder (a symbolic link?): the plan is not kept there",
                dir.display()
            );
        }
        let stem = from.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let safe: String = stem
            .chars()
            .take(60)
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
            .collect();
        let name = format!("{}.ron", if safe.is_empty() { "plan".to_owned() } else { safe });
        let path = dir.join(&name);
        with_temp_file(&dir, &text, |tmp| match std::fs::hard_link(tmp, &path) {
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
    /// The plans of the folder as its files hold them (the files win over the index): for
    /// every patient, and `pseudonym`'s own when given; files that are not valid plans are
    /// left out.
    ///
    /// # Errors
    /// When the patients cannot be read.
    pub fn plan_entries(&self, pseudonym: Option<&str>) -> Result<Vec<PlanEntry>> {
        let patients: Vec<Patient> = match pseudonym {
            Some(p) => vec![self.known_patient(p)?],
            None => Vec::new(),
        };
        let mut skipped = Vec::new();
        Ok(self.plan_files(&patients, &mut skipped))
    }

    /// The plan files of the folder, with what was left out (for `registry check`).
    fn all_plan_files(&self, patients: &[Patient]) -> (Vec<PlanEntry>, Vec<Skipped>) {
        let mut skipped = Vec::new();
        let plans = self.plan_files(patients, &mut skipped);
        (plans, skipped)
    }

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
        // Folders only, never a symbolic link to one.
        let mut dirs: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
            .map(|e| e.path())
            .collect();
        dirs.sort();
        for d in dirs {
            match own.iter().find(|(dir, _)| *dir == d) {
                Some((_, p)) => take(&d, Some(p), skipped),
                // Asked for one patient's plans: the others' folders are not left out, only
                // not asked for.
                None if patients.len() == 1 => {}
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
        self.writes("register a session")?;
        let mut entry = index::entry_of(&self.dir, path)?;
        let _lock = FolderLock::exclusive(&self.dir)?;
        entry.pseudonym = self.known_patient(&entry.pseudonym)?.pseudonym;
        self.registry.put_session(&entry)?;
        Ok(entry)
    }

    /// Recreates the index from the patient files and every session file under
    /// `DIR/sessions` (a patient without a file, met in a session, gets one). The folder is
    /// locked meanwhile: what other processes add waits for the rebuild, and is kept. A damaged
    /// index — one that cannot be opened, or whose pages fail `PRAGMA integrity_check` — is kept
    /// aside (`registry.sqlite.damaged-N`, never deleted) and a new one made.
    ///
    /// # Errors
    /// When the folders cannot be read or the index cannot be written.
    pub fn rebuild(dir: &Path) -> Result<Indexed> {
        if dir.is_dir() && !writable(dir) {
            bail!("the data folder {} is read only: cannot rebuild its index", dir.display());
        }
        Self::create_folders(dir)?;
        let _lock = FolderLock::exclusive(dir)?;
        remove_stray_temporaries(dir);
        let index = dir.join(INDEX_FILE);
        let registry = Self::sound_index(&index)?;
        let mut folder = Self { dir: dir.to_owned(), registry: Box::new(registry), read_only: false };
        folder.rebuild_locked()
    }

    /// The index at `index`, opened and found sound, or (when it is not) moved aside and made
    /// anew.
    fn sound_index(index: &Path) -> Result<sqlite::SqliteRegistry> {
        let why = match sqlite::SqliteRegistry::open(index) {
            Ok(r) => match r.integrity() {
                Ok(answer) if answer == "ok" => return Ok(r),
                Ok(answer) => format!("PRAGMA integrity_check: {answer}"),
                Err(e) => format!("{e:#}"),
            },
            // An index that cannot be opened (a link, no permission, locked) is not damaged:
            // it stays where it is, and the error says why.
            Err(e) if not_damage(&e) => return Err(e),
            Err(e) => format!("{e:#}"),
        };
        // A damaged index is kept aside (never deleted) and a new one made.
        let aside = sqlite::move_aside(index)?;
        crate::errln!("tonus: note: the index is damaged ({why}); kept as {} and made anew", aside.display());
        sqlite::SqliteRegistry::open(index)
    }

    /// Refuses a rebuild, before it writes anything, when files of the folder are there but
    /// cannot be read (another user's, say): it would leave them out of the index, and make a
    /// bare patient file for a patient whose own file it could not read. Told by the error the
    /// file gives when opened, not by any text.
    fn refuse_unreadable(&self, walk_skipped: &[Skipped], patient_problems: &[LeftOut]) -> Result<()> {
        let denied = |p: &Path| {
            crate::disk::files::open_regular(p).is_err_and(|e| e.kind() == std::io::ErrorKind::PermissionDenied)
        };
        let unreadable: Vec<PathBuf> = walk_skipped
            .iter()
            .map(|s| PathBuf::from(&s.file))
            .chain(patient_problems.iter().map(|(p, _)| p.clone()))
            .filter(|p| denied(p))
            .collect();
        if let Some(first) = unreadable.first() {
            bail!(
                "cannot rebuild the index of {}: {} file(s) in it cannot be read ({}, …), and a rebuild would leave them \
                 out; run it as a user who can read every file of the folder",
                self.dir.display(),
                unreadable.len(),
                crate::text::shown(first)
            );
        }
        Ok(())
    }

    /// [`Self::rebuild`] with the folder locked (or read only: then no patient file is
    /// written, the patients met in sessions are only in the index made in memory).
    fn rebuild_locked(&mut self) -> Result<Indexed> {
        let dir = self.dir.clone();
        let (mut patients, patient_problems) = patient_files(&dir.join("patients"))?;
        let mut done = Indexed::default();
        let mut sessions: Vec<SessionEntry> = Vec::new();
        let (files, walk_skipped) = index::session_files(&self.sessions_dir())?;
        if !self.read_only {
            self.refuse_unreadable(&walk_skipped, &patient_problems)?;
        }
        for (p, why) in &patient_problems {
            crate::errln!("tonus: warning: {}: {why}", p.display());
        }
        done.skipped.extend(walk_skipped);
        for path in files {
            let skip = |reason: String| Skipped { file: path.display().to_string(), reason };
            let mut e = match index::entry_of(&dir, &path) {
                Ok(e) => e,
                Err(e) => {
                    done.skipped.push(skip(format!("{e:#}")));
                    continue;
                }
            };
            // The patient by pseudonym, else by a look-alike (one only), else a new one.
            if let Some(p) = patients.iter().find(|p| p.pseudonym == e.pseudonym) {
                e.pseudonym.clone_from(&p.pseudonym);
            } else if let Some(p) = one_alike(&patients, &e.pseudonym) {
                e.pseudonym = p;
            } else if let Some(why) = pseudonym::refusal(&e.pseudonym) {
                done.skipped.push(skip(format!(
                    "its pseudonym \"{}\" {why}; add the patient with `tonus patient add` to register it",
                    crate::text::printable(&e.pseudonym)
                )));
                continue;
            } else {
                let p =
                    if self.read_only { bare_patient(&e.pseudonym) } else { patient_of_a_session(&dir, &e.pseudonym)? };
                e.pseudonym.clone_from(&p.pseudonym);
                if !patients.iter().any(|q| q.pseudonym == p.pseudonym) {
                    patients.push(p);
                }
            }
            sessions.push(e);
        }
        patients.sort_by(|a, b| a.pseudonym.cmp(&b.pseudonym));
        let plans = self.plan_files(&patients, &mut done.skipped);
        self.registry.replace_all(&patients, &sessions, &plans)?;
        done.patients = patients.len();
        done.sessions = sessions.len();
        Ok(done)
    }

    /// Copies the session files in `from` (not its subfolders) into the sessions folder and
    /// registers them; a file whose content is registered already is left out, and a patient
    /// not yet in the folder is added (pseudonym only).
    ///
    /// The folder is locked for the whole import (two imports of one file register it once).
    /// Each file is read and checked before anything is copied: a file still being recorded
    /// (its writer's lock held), one that is not a readable session, or one whose pseudonym
    /// `tonus patient add` would refuse is left out with why. A copy is written under a hidden
    /// temporary name and linked into place only whole; an error or a signal leaves no copy
    /// that is not registered.
    ///
    /// # Errors
    /// When `from` cannot be read or the data folder cannot be written.
    pub fn import(&mut self, from: &Path) -> Result<Indexed> {
        self.writes("import sessions")?;
        let mut done = Indexed::default();
        let entries = std::fs::read_dir(from).with_context(|| format!("cannot read the folder {}", from.display()))?;
        let mut files: Vec<PathBuf> = Vec::new();
        for e in entries {
            let e = e.with_context(|| format!("cannot read the folder {}", from.display()))?;
            let p = e.path();
            let link = e.file_type().is_ok_and(|t| t.is_symlink());
            // A link to a file is read (its content is copied); a link to a folder never
            // followed; devices, fifos and sockets never read.
            if p.is_file() {
                files.push(p);
            } else if link && p.is_dir() {
                done.skipped.push(Skipped {
                    file: p.display().to_string(),
                    reason: "a symbolic link to a folder: not followed".into(),
                });
            } else if !p.is_dir() {
                done.skipped.push(Skipped { file: p.display().to_string(), reason: "not a regular file".into() });
            }
        }
        files.sort();
        let stop = crate::signals::cooperate();
        let _lock = FolderLock::exclusive(&self.dir)?;
        remove_stray_temporaries(&self.dir);
        for path in &files {
            if stop.load(std::sync::atomic::Ordering::SeqCst) {
                bail!(
                    "interrupted: {} of {} file(s) imported and registered, the rest not copied",
                    done.sessions,
                    files.len()
                );
            }
            if !crate::disk::recording::looks_like_mcap(path) {
                done.skipped.push(Skipped { file: path.display().to_string(), reason: "not a session file".into() });
                continue;
            }
            match self.import_one(path) {
                Ok(None) => done.sessions += 1,
                Ok(Some(why)) => done.skipped.push(Skipped { file: path.display().to_string(), reason: why }),
                Err(e) => done.skipped.push(Skipped { file: path.display().to_string(), reason: format!("{e:#}") }),
            }
        }
        done.patients = self.registry.patients()?.len();
        Ok(done)
    }

    /// One file of [`Self::import`] (the folder locked): `Ok(Some(why))` when it is left out.
    /// The file is read once: hashed to find it among the registered ones, read as a session,
    /// and those very bytes copied.
    fn import_one(&mut self, path: &Path) -> Result<Option<String>> {
        if crate::disk::files::being_written(path) {
            return Ok(Some("is being recorded by another process; import it when the recording ends".into()));
        }
        let bytes = index::read_session_file(path)?;
        if let Some(file) = self.registry.session_with_hash(&index::content_hash(&bytes))? {
            return Ok(Some(format!("already registered as {file}")));
        }
        let modified = std::fs::metadata(path).and_then(|m| m.modified()).ok();
        let mtime = modified.and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_secs());
        // Read before anything is copied: a file that is not a session leaves nothing behind.
        let mut entry = index::entry_of_bytes(String::new(), &bytes, mtime)?;
        let patients = self.registry.patients()?;
        let patient = if let Some(p) = patients.iter().find(|p| p.pseudonym == entry.pseudonym) {
            Some(p.pseudonym.clone())
        } else {
            one_alike(&patients, &entry.pseudonym)
        };
        if patient.is_none()
            && let Some(why) = pseudonym::refusal(&entry.pseudonym)
        {
            return Ok(Some(format!(
                "its pseudonym \"{}\" {why} (as `tonus patient add` refuses it)",
                crate::text::printable(&entry.pseudonym)
            )));
        }
        let name = path.file_name().map_or_else(|| "imported.session".into(), |n| n.to_string_lossy().into_owned());
        // The copy's name holds no control character (an escape sequence in a file name from
        // a USB stick), as `plan add` names its copies.
        let name: String =
            name.chars().map(|c| if crate::text::control_char(&c.to_string()).is_some() { '_' } else { c }).collect();
        let sessions = self.sessions_dir();
        let copy = write_new_file(&sessions, &name, &bytes, modified)?;
        // From here on the copy is removed unless it is registered.
        crate::signals::register_partial(&copy);
        let registered = (|| -> Result<()> {
            entry.file = self.relative(&copy).replace(std::path::MAIN_SEPARATOR, "/");
            entry.pseudonym = if let Some(p) = patient {
                p
            } else {
                let p = patient_of_a_session(&self.dir, &entry.pseudonym)?;
                self.registry.put_patient(&p)?;
                p.pseudonym
            };
            self.registry.put_session(&entry)
        })();
        crate::signals::unregister_partial(&copy);
        if let Err(e) = registered {
            let _ = std::fs::remove_file(&copy);
            return Err(e.context(format!("{} was not imported (no copy is left)", path.display())));
        }
        Ok(None)
    }
}

/// The one patient of `patients` whose pseudonym looks like `pseudonym` (the same key), if
/// exactly one does.
fn one_alike(patients: &[Patient], pseudonym: &str) -> Option<String> {
    let mut alike = patients.iter().filter(|p| pseudonym::alike(&p.pseudonym, pseudonym));
    match (alike.next(), alike.next()) {
        (Some(p), None) => Some(p.pseudonym.clone()),
        _ => None,
    }
}

/// Whether the error opening an index says it could not be opened rather than that it is
/// damaged: `SQLite`'s "cannot open" (a link where the index should be), permissions, a read-only
/// file system, a lock.
fn not_damage(e: &anyhow::Error) -> bool {
    use rusqlite::ErrorCode::{CannotOpen, DatabaseBusy, DatabaseLocked, PermissionDenied, ReadOnly};
    e.chain().filter_map(|c| c.downcast_ref::<rusqlite::Error>()).any(|r| {
        matches!(r.sqlite_error_code(), Some(CannotOpen | PermissionDenied | ReadOnly | DatabaseBusy | DatabaseLocked))
    })
}

/// The temporary files (`.new-*.tmp`) a writer of the data folder `dir` left in its
/// `sessions/`, `patients/` and `plans/` when it was killed (SIGKILL, a power cut: the other
/// signals remove them): the writers make them only while they hold the folder's lock.
#[must_use]
pub fn stray_temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for sub in ["sessions", "patients", "plans"] {
        let Ok(entries) = std::fs::read_dir(dir.join(sub)) else { continue };
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(".new-") && name.ends_with(".tmp") && e.file_type().is_ok_and(|t| t.is_file()) {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

/// Removes the [`stray_temporaries`] of `dir`. Only with the folder's lock held: then no
/// writer is making one.
fn remove_stray_temporaries(dir: &Path) {
    for p in stray_temporaries(dir) {
        if std::fs::remove_file(&p).is_ok() {
            crate::errln!("tonus: removed {}, left by a writer that was killed", p.display());
        }
    }
}

/// `bytes` as a new file `name` in `dir` (or `name-2`… when taken), created whole: written and
/// synced under an unpredictable hidden temporary name made exclusively (never through a link
/// planted there), then hard-linked into place, which never replaces a file. Its modification
/// time is set to `modified` when given. The temporary file is removed on every path, a
/// signal's too.
fn write_new_file(dir: &Path, name: &str, bytes: &[u8], modified: Option<std::time::SystemTime>) -> Result<PathBuf> {
    use std::io::Write;
    let mut tmp = tempfile::Builder::new()
        .prefix(".new-")
        .suffix(".tmp")
        .permissions(crate::disk::output::as_created())
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    crate::signals::register_partial(tmp.path());
    let written = (|| -> Result<PathBuf> {
        tmp.write_all(bytes)
            .and_then(|()| tmp.as_file().sync_all())
            .with_context(|| format!("cannot write {}", tmp.path().display()))?;
        if let Some(t) = modified {
            let _ = tmp.as_file().set_modified(t);
        }
        first_free(dir, name, |path| std::fs::hard_link(tmp.path(), path))
    })();
    crate::signals::unregister_partial(tmp.path());
    written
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
    first_free(dir, name, |path| std::fs::OpenOptions::new().write(true).create_new(true).open(path).map(drop))
}

/// The first of `name`, `name-2`, `name-3`… (before the extension) in `dir` that `make` can
/// create there (it fails with `AlreadyExists` for a name taken); its path.
///
/// # Errors
/// When `make` fails otherwise, or no name up to 9 999 is free.
fn first_free(dir: &Path, name: &str, make: impl Fn(&Path) -> std::io::Result<()>) -> Result<PathBuf> {
    let (stem, ext) = name.rsplit_once('.').map_or((name, ""), |(s, e)| (s, e));
    for n in 1..10_000u32 {
        let file = match (n, ext) {
            (1, _) => name.to_owned(),
            (_, "") => format!("{stem}-{n}"),
            _ => format!("{stem}-{n}.{ext}"),
        };
        let path = dir.join(file);
        match make(&path) {
            Ok(()) => return Ok(path),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
        }
    }
    bail!("no free file name for {} in {}", crate::text::printable(name), dir.display())
}

/// The patient (pseudonym only) of a session whose pseudonym has no patient file in the data
/// folder `dir` yet: its file written, or the one another process wrote meanwhile kept.
fn patient_of_a_session(dir: &Path, pseudonym: &str) -> Result<Patient> {
    let p = bare_patient(pseudonym);
    match write_patient_file(&dir.join("patients"), &p) {
        Ok(()) => Ok(p),
        // Another process added it (or a look-alike) meanwhile: that patient, as its file
        // holds it.
        Err(e) => match e.downcast_ref::<DuplicatePatient>() {
            Some(DuplicatePatient(known)) => Ok(read_patient_files_quietly(&dir.join("patients"))?
                .into_iter()
                .find(|q| q.pseudonym == *known)
                .unwrap_or_else(|| bare_patient(known))),
            None => Err(e),
        },
    }
}

/// A patient known by a pseudonym only.
fn bare_patient(pseudonym: &str) -> Patient {
    Patient { pseudonym: pseudonym.to_owned(), affected_side: None, notes: String::new(), created_unix_secs: 0 }
}

/// The refusal of a pseudonym that is in the folder already.
#[derive(Debug, thiserror::Error)]
#[error("a patient \"{0}\" is in the data folder already")]
pub struct DuplicatePatient(pub String);

/// A patient file's name: the letters, digits and `-` (others `_`) of the pseudonym's
/// [`pseudonym::key`], and a hash of the whole key, so that `P 1` and `P_1` get files of their
/// own and look-alikes (`P-1`, `p-1`) one name: of two processes adding them at once, one gets
/// the patient and the other a refusal.
fn patient_file_name_by_key(pseudonym: &str, n: u32) -> String {
    patient_file_name(&pseudonym::key(pseudonym), n)
}

/// The file name of `text` (a pseudonym, as older Tonus named patient files and still names a
/// patient's plan folder; or a key): its letters, digits and `-` (others `_`), and its hash.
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
    // Files named by an older Tonus (by the pseudonym, not its key) are found by reading them.
    if let Ok(existing) = read_patient_files_quietly(dir)
        && let Some(q) = existing.iter().find(|q| pseudonym::alike(&q.pseudonym, &p.pseudonym))
    {
        return Err(DuplicatePatient(q.pseudonym.clone()).into());
    }
    with_temp_file(dir, &format!("{text}\n"), |tmp| {
        for n in 1..1000u32 {
            let path = dir.join(patient_file_name_by_key(&p.pseudonym, n));
            match std::fs::hard_link(tmp, &path) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    // The same pseudonym or a look-alike, or a name that collides on a
                    // case-blind disk.
                    if let Ok(q) = read_patient_file(&path)
                        && pseudonym::alike(&q.pseudonym, &p.pseudonym)
                    {
                        return Err(DuplicatePatient(q.pseudonym).into());
                    }
                }
                Err(e) => return Err(e).with_context(|| format!("cannot write {}", path.display())),
            }
        }
        bail!("no free file name for the patient {}", crate::text::printable(&p.pseudonym))
    })
}

/// Writes `text` whole into a temporary file in `dir`, hands it to `place` (which links it
/// into place: created whole, or not at all), then removes it. The temporary file has an
/// unpredictable name and is created exclusively (`O_EXCL`, `tempfile`'s safe creation): a
/// link planted at any name never gets written through. A signal removes it too.
fn with_temp_file<T>(dir: &Path, text: &str, place: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    use std::io::Write;
    let mut tmp = tempfile::Builder::new()
        .prefix(".new-")
        .suffix(".tmp")
        .permissions(crate::disk::output::as_created())
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    crate::signals::register_partial(tmp.path());
    let result = tmp
        .write_all(text.as_bytes())
        .and_then(|()| tmp.as_file().sync_all())
        .with_context(|| format!("cannot write {}", tmp.path().display()))
        .and_then(|()| place(tmp.path()));
    crate::signals::unregister_partial(tmp.path());
    result
}

fn read_patient_file(path: &Path) -> Result<Patient> {
    // A patient file is a few lines (notes of at most 2000 characters): one planted with
    // megabytes of notes is refused before it is read, not copied into the index.
    const MAX_PATIENT_FILE_BYTES: u64 = 64 << 10;
    let text = crate::disk::files::read_text_up_to(path, MAX_PATIENT_FILE_BYTES)?;
    ron::from_str(&text).with_context(|| format!("{} is not a patient file", path.display()))
}

/// The patients of the patient files in `dir`, those left out unsaid (a check before adding
/// one; see [`patient_files`] for what is left out and why).
fn read_patient_files_quietly(dir: &Path) -> Result<Vec<Patient>> {
    patient_files(dir).map(|(patients, _)| patients)
}

/// A file left out, and why.
pub(super) type LeftOut = (PathBuf, String);

/// The patients of the patient files in `dir`, by pseudonym, and the files left out with why:
/// one that cannot be read or is not a patient file, or one that repeats a patient of another
/// (the file named for the pseudonym wins, else the first by name: a file planted beside it
/// does not replace the patient's own).
pub(super) fn patient_files(dir: &Path) -> Result<(Vec<Patient>, Vec<LeftOut>)> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read the folder {}", dir.display()))?;
    let mut paths: Vec<PathBuf> = Vec::new();
    for e in entries {
        let p = e.with_context(|| format!("cannot read the folder {}", dir.display()))?.path();
        // Regular files only: a link planted in the patients folder is not read.
        if p.extension().is_some_and(|x| x == "ron") && std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_file()) {
            paths.push(p);
        }
    }
    paths.sort();
    let mut read: Vec<(PathBuf, Patient)> = Vec::new();
    let mut problems: Vec<LeftOut> = Vec::new();
    for p in paths {
        match read_patient_file(&p) {
            Ok(patient) => read.push((p, patient)),
            Err(e) => problems.push((p, format!("skipped: {e:#}"))),
        }
    }
    // The patient's own file first: named by its key (or, by an older Tonus, its pseudonym).
    let own = |p: &Path, patient: &Patient| {
        let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let stem = |full: String| full.trim_end_matches(".ron").to_owned();
        name.starts_with(&stem(patient_file_name_by_key(&patient.pseudonym, 1)))
            || name.starts_with(&stem(patient_file_name(&patient.pseudonym, 1)))
    };
    read.sort_by_key(|(p, patient)| !own(p, patient));
    let mut out: Vec<Patient> = Vec::new();
    for (p, patient) in read {
        if out.iter().any(|q| q.pseudonym == patient.pseudonym) {
            problems.push((p, format!("repeats the patient {}; left out", crate::text::printable(&patient.pseudonym))));
        } else {
            out.push(patient);
        }
    }
    out.sort_by(|a, b| a.pseudonym.cmp(&b.pseudonym));
    problems.sort();
    Ok((out, problems))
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
        let all = read_patient_files_quietly(&dir).expect("read");
        assert_eq!(all, vec![p("P 1"), p("P_1")]);
        // No temporary file is left behind.
        assert_eq!(std::fs::read_dir(&dir).expect("dir").count(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
