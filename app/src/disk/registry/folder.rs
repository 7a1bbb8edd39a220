//! A data folder opened: its index (made from the files when missing), its lock against the
//! other writers, and the questions of every command (the patient known, where to record).

use super::index::{self, SessionEntry};
use super::pseudonym;
use super::records::{INDEX_FILE, Patient};
use super::sqlite;
use super::store::Registry;
use super::whole::claim_session_path;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// A data folder and its index.
pub struct DataFolder {
    pub(super) dir: PathBuf,
    pub(super) registry: Box<dyn Registry>,
    /// The folder cannot be written: it is read (from its index, or from its files when the
    /// index is missing or damaged), and every write is refused by name.
    pub(super) read_only: bool,
}

/// The data folder locked against the other writers of the index: held by whoever writes the
/// folder's files and index together (adding a patient or a plan, registering, importing,
/// rebuilding), so that a rebuild never drops what another process adds while it runs and
/// two imports never copy one file twice. An advisory `flock` on the folder itself: no lock
/// file to plant a link at, and the kernel lets go when the process ends, however it ends.
pub(super) struct FolderLock {
    _held: std::fs::File,
}

impl FolderLock {
    pub(super) fn exclusive(dir: &Path) -> Result<Self> {
        let f = std::fs::File::open(dir).with_context(|| format!("cannot open the data folder {}", dir.display()))?;
        f.lock().with_context(|| format!("cannot lock the data folder {}", dir.display()))?;
        Ok(Self { _held: f })
    }
}

/// Whether files can be made in `dir` (an unnamed temporary file is made and dropped).
pub(super) fn writable(dir: &Path) -> bool {
    match tempfile::tempfile_in(dir) {
        Ok(_) => true,
        Err(e) => !matches!(e.kind(), std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem),
    }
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
    pub(super) fn writes(&self, what: &str) -> Result<()> {
        if self.read_only {
            bail!("the data folder {} is read only: cannot {what}", self.dir.display());
        }
        // A damaged index was refused when the folder was opened (`open` runs `quick_check`;
        // `rebuild` an integrity check): every writable folder came through one of them.
        Ok(())
    }

    pub(super) fn create_folders(dir: &Path) -> Result<()> {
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

    /// `path` relative to the folder, as the index names files.
    pub(super) fn relative(&self, path: &Path) -> String {
        path.strip_prefix(&self.dir).unwrap_or(path).to_string_lossy().into_owned()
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
