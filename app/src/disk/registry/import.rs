//! `tonus registry import`: session files copied into a data folder and registered, each read
//! and checked before anything is copied.

use super::folder::{DataFolder, FolderLock};
use super::index;
use super::patients::{one_alike, patient_of_a_session};
use super::pseudonym;
use super::records::{Indexed, Skipped};
use super::whole::{remove_stray_temporaries, write_new_file};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

impl DataFolder {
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
        if crate::disk::regular::being_written(path) {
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
