//! The data folder (`--data`) as the console sees it: its patients, the chosen one and the
//! chosen one's progress — the same numbers as `tonus progress` (one model, in
//! [`crate::disk::registry::progress`]). The folder is read on the console's thread only when
//! the therapist asks (open, search, add, choose): never per frame and never on the control
//! thread.

use crate::disk::registry::progress::{ProgressJson, progress_of};
use crate::disk::registry::{DataFolder, Patient};
use std::path::{Path, PathBuf};

/// The data folder as the console sees it.
pub struct FolderView {
    pub(super) dir: PathBuf,
    /// The folder's patients, by pseudonym (as last read).
    pub(super) patients: Vec<Patient>,
    /// The chosen patient's pseudonym.
    pub(super) chosen: Option<String>,
    /// Why the last read, add or choice failed.
    pub(super) error: Option<String>,
    /// The chosen patient's progress (read when the view opens, again after each session).
    pub(super) progress: Option<ProgressJson>,
    /// The progress view is shown (its progress is read again after each session).
    pub(super) progress_open: bool,
}

impl FolderView {
    /// The folder `dir`, with `pseudonym` chosen when it is one of its patients.
    #[must_use]
    pub fn open(dir: &Path, pseudonym: &str) -> Self {
        let mut v = Self {
            dir: dir.to_owned(),
            patients: Vec::new(),
            chosen: None,
            error: None,
            progress: None,
            progress_open: false,
        };
        v.reload();
        if v.patients.iter().any(|p| p.pseudonym == pseudonym) {
            v.chosen = Some(pseudonym.to_owned());
        }
        v
    }

    /// Reads the patients again.
    pub fn reload(&mut self) {
        match DataFolder::open(&self.dir).and_then(|f| f.registry().patients()) {
            Ok(p) => {
                self.patients = p;
                self.error = None;
            }
            Err(e) => self.error = Some(format!("cannot read the data folder {}: {e:#}", self.dir.display())),
        }
    }

    /// The folder.
    #[must_use]
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The folder's patients, as last read.
    #[must_use]
    pub fn patients(&self) -> &[Patient] {
        &self.patients
    }

    /// The chosen patient's pseudonym.
    #[must_use]
    pub fn chosen(&self) -> Option<&str> {
        self.chosen.as_deref()
    }

    /// The patients whose pseudonym or notes hold `search`, in order: compared by their
    /// look-alike keys (`registry::pseudonym::key`: any case, any normal form, `P‐014` with
    /// U+2010 or Cyrillic `Р` as `P-014`), so a search finds every row that looks like it.
    #[must_use]
    pub fn matching(&self, search: &str) -> Vec<&Patient> {
        use crate::disk::registry::pseudonym::key;
        let q = key(search);
        self.patients
            .iter()
            .filter(|p| q.is_empty() || key(&p.pseudonym).contains(&q) || key(&p.notes).contains(&q))
            .collect()
    }

    /// The last error.
    #[must_use]
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The chosen patient's progress, as last read.
    #[must_use]
    pub const fn progress(&self) -> Option<&ProgressJson> {
        self.progress.as_ref()
    }

    /// Whether the progress view is open.
    #[must_use]
    pub const fn progress_open(&self) -> bool {
        self.progress_open
    }

    /// Reads the chosen patient's progress again.
    pub(super) fn refresh_progress(&mut self) {
        let Some(p) = self.chosen.clone() else { return };
        match DataFolder::open(&self.dir).and_then(|f| progress_of(&f, &p)) {
            Ok(pr) => self.progress = Some(pr),
            Err(e) => self.error = Some(format!("cannot read the progress of \"{p}\": {e:#}")),
        }
    }
}
