//! The patient files of a data folder (`DIR/patients/*.ron`): one per pseudonym, created
//! whole or not at all, read back with the ones left out named.

use super::folder::{DataFolder, FolderLock};
use super::pseudonym;
use super::records::{DuplicatePatient, LeftOut, Patient, bare_patient};
use super::whole::with_temp_file;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

impl DataFolder {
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
}

/// The one patient of `patients` whose pseudonym looks like `pseudonym` (the same key), if
/// exactly one does.
pub(super) fn one_alike(patients: &[Patient], pseudonym: &str) -> Option<String> {
    let mut alike = patients.iter().filter(|p| pseudonym::alike(&p.pseudonym, pseudonym));
    match (alike.next(), alike.next()) {
        (Some(p), None) => Some(p.pseudonym.clone()),
        _ => None,
    }
}

/// The patient (pseudonym only) of a session whose pseudonym has no patient file in the data
/// folder `dir` yet: its file written, or the one another process wrote meanwhile kept.
pub(super) fn patient_of_a_session(dir: &Path, pseudonym: &str) -> Result<Patient> {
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

/// A patient file's name: the letters, digits and `-` (others `_`) of the pseudonym's
/// [`pseudonym::key`], and a hash of the whole key, so that `P 1` and `P_1` get files of their
/// own and look-alikes (`P-1`, `p-1`) one name: of two processes adding them at once, one gets
/// the patient and the other a refusal.
fn patient_file_name_by_key(pseudonym: &str, n: u32) -> String {
    patient_file_name(&pseudonym::key(pseudonym), n)
}

/// The file name of `text` (a pseudonym, as older Tonus named patient files and still names a
/// patient's plan folder; or a key): its letters, digits and `-` (others `_`), and its hash.
pub(super) fn patient_file_name(pseudonym: &str, n: u32) -> String {
    let safe: String =
        pseudonym.chars().take(40).map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    let hash = crc32fast::hash(pseudonym.as_bytes());
    if n == 1 { format!("{safe}.{hash:08x}.ron") } else { format!("{safe}.{hash:08x}-{n}.ron") }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk::registry::AffectedSide;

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
