//! The index made anew from the folder's files (`tonus registry rebuild`, and an index found
//! missing): a damaged one kept aside, files that cannot be read refused before anything is
//! written.

use super::folder::{DataFolder, FolderLock, writable};
use super::index;
use super::index::SessionEntry;
use super::patients::{one_alike, patient_files, patient_of_a_session};
use super::pseudonym;
use super::records::{INDEX_FILE, Indexed, LeftOut, Skipped, bare_patient};
use super::sqlite;
use super::whole::remove_stray_temporaries;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

impl DataFolder {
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
            crate::disk::regular::open_regular(p).is_err_and(|e| e.kind() == std::io::ErrorKind::PermissionDenied)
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
    pub(super) fn rebuild_locked(&mut self) -> Result<Indexed> {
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
