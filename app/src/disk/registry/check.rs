//! `tonus registry check`: the index's soundness (`PRAGMA integrity_check`), and the index
//! against the files, which are the truth: every patient file, session file and plan file
//! registered, every registered one there, and with the content it was registered with; and
//! the patients whose pseudonyms look alike (two files an older Tonus let in).

use super::{DataFolder, INDEX_FILE, Patient, pseudonym, sqlite::SqliteRegistry};
use anyhow::{Result, bail};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// `registry check --json`.
#[derive(Debug, Serialize)]
pub struct CheckJson {
    /// The index file.
    pub index: String,
    /// Its schema version.
    pub schema_version: i64,
    /// `PRAGMA integrity_check`'s answer (`ok` when sound).
    pub integrity: String,
    /// Patient files in the folder.
    pub patients: usize,
    /// Session files in the folder (readable or not).
    pub sessions: usize,
    /// Plan files in the folder.
    pub plans: usize,
    /// Where the index and the files disagree (empty: they agree).
    pub drift: Vec<Drift>,
    /// Groups of patients whose pseudonyms look alike (the same NFKC case-folded key).
    pub look_alikes: Vec<Vec<String>>,
    /// Files the index rightly leaves out (unreadable sessions, a recording going on), with why.
    pub notes: Vec<super::Skipped>,
    /// Sound, no drift, no look-alikes.
    pub ok: bool,
}

/// A disagreement of the index with the files.
#[derive(Debug, Serialize, PartialEq, Eq)]
pub struct Drift {
    /// The file (relative to the data folder) or patient.
    pub file: String,
    /// What is wrong.
    pub problem: String,
}

/// Checks the data folder `dir`: its index (which must be there) and the index against the
/// files. Nothing is written.
///
/// # Errors
/// No index, or one that cannot be opened or read.
pub fn check(dir: &Path) -> Result<CheckJson> {
    let index = dir.join(INDEX_FILE);
    if !std::fs::symlink_metadata(&index).is_ok_and(|m| m.is_file()) {
        bail!("no index in {} (`tonus registry rebuild --data {}` makes one)", dir.display(), dir.display());
    }
    let reg = if super::folder::writable(dir) {
        SqliteRegistry::open(&index)?
    } else {
        SqliteRegistry::open_read_only(&index)?
    };
    let schema_version = reg.version()?;
    let integrity = reg.integrity()?;
    let mut out = CheckJson {
        index: index.display().to_string(),
        schema_version,
        integrity,
        patients: 0,
        sessions: 0,
        plans: 0,
        drift: Vec::new(),
        look_alikes: Vec::new(),
        notes: Vec::new(),
        ok: false,
    };
    if out.integrity != "ok" {
        return Ok(out);
    }
    let indexed_sessions = reg.session_files()?;
    let indexed_plans = reg.all_plans()?;
    let complete = reg.complete()?;
    let folder = DataFolder { dir: dir.to_owned(), registry: Box::new(reg), read_only: true };
    if !complete {
        out.drift.push(Drift { file: INDEX_FILE.into(), problem: "the index was never made from the files".into() });
    }

    // Patients.
    let files = check_patients(&folder, &mut out)?;

    // What a killed writer left (removed by the next import or rebuild).
    for p in super::stray_temporaries(dir) {
        out.notes.push(super::Skipped {
            file: folder.relative(&p).replace(std::path::MAIN_SEPARATOR, "/"),
            reason: "a temporary file a killed writer left (the next `registry import` or `rebuild` removes it)".into(),
        });
    }

    check_sessions(&folder, &indexed_sessions, &mut out)?;
    check_plans(&folder, &files, &indexed_plans, &mut out);
    out.ok = out.drift.is_empty() && out.look_alikes.is_empty();
    Ok(out)
}

/// The session files of `folder` against the index's (`indexed_sessions`: each registered file
/// with its content hash): each one there and unchanged, each registered one still there and
/// readable; into `out`.
///
/// # Errors
/// When the sessions folder cannot be read.
fn check_sessions(
    folder: &DataFolder,
    indexed_sessions: &[(String, String, String)],
    out: &mut CheckJson,
) -> Result<()> {
    let (paths, walk_notes) = super::index::session_files(&folder.sessions_dir())?;
    out.notes.extend(walk_notes);
    out.sessions = paths.len();
    let mut on_disk: Vec<String> = Vec::new();
    for path in &paths {
        let rel = folder.relative(path).replace(std::path::MAIN_SEPARATOR, "/");
        on_disk.push(rel.clone());
        match indexed_sessions.iter().find(|(f, _, _)| *f == rel) {
            // Hashed in pieces: a registered file grown to gigabytes is not read into memory.
            Some((_, hash, _)) => match super::index::file_hash(path) {
                Some(h) if h == *hash => {}
                Some(_) if crate::disk::regular::being_written(path) => {}
                Some(_) => {
                    out.drift.push(Drift { file: rel, problem: "its content changed since it was registered".into() });
                }
                None => out.drift.push(Drift {
                    file: rel,
                    problem: "is registered but cannot be read (or is no longer a regular file)".into(),
                }),
            },
            None => match super::index::entry_of(&folder.dir, path) {
                Ok(_) => {
                    out.drift
                        .push(Drift { file: rel, problem: "a readable session file that is not in the index".into() });
                }
                Err(e) => out.notes.push(super::Skipped { file: rel, reason: format!("{e:#}") }),
            },
        }
    }
    for (file, _, _) in indexed_sessions {
        if !on_disk.contains(file) {
            // There but not readable (another user's file, say) is not gone.
            let path = folder.dir.join(file);
            let problem = match (std::fs::symlink_metadata(&path), crate::disk::regular::open_regular(&path)) {
                (Err(_), _) => "is registered but its file is gone".to_owned(),
                (Ok(_), Err(e)) => format!("is registered but cannot be read: {e}"),
                (Ok(_), Ok(_)) => "is registered but is no longer a session file".to_owned(),
            };
            out.drift.push(Drift { file: file.clone(), problem });
        }
    }
    Ok(())
}

/// The plan files of `folder` (every patient's, and each of the `patients`' own) against the
/// index's (`indexed_plans`); into `out`.
fn check_plans(folder: &DataFolder, patients: &[Patient], indexed_plans: &[String], out: &mut CheckJson) {
    let (plans, plan_notes) = folder.all_plan_files(patients);
    out.notes.extend(plan_notes);
    out.plans = plans.len();
    for p in &plans {
        if !indexed_plans.contains(&p.file) {
            out.drift.push(Drift { file: p.file.clone(), problem: "a plan file that is not in the index".into() });
        }
    }
    for f in indexed_plans {
        if !plans.iter().any(|p| p.file == *f) {
            out.drift.push(Drift {
                file: f.clone(),
                problem: "is in the index but its plan file is gone or invalid".into(),
            });
        }
    }
}

/// The patient files against the index (into `out`): files left out, drift, look-alikes. The
/// patients of the files, for the plans.
fn check_patients(folder: &DataFolder, out: &mut CheckJson) -> Result<Vec<Patient>> {
    let (files, problems) = super::patients::patient_files(&folder.dir.join("patients"))?;
    let indexed = folder.registry.patients()?;
    out.patients = files.len();
    // A patient file that does not read, or repeats another's patient, is a finding: the
    // index can only hold one of them, and a rebuild would leave it out.
    for (p, why) in &problems {
        let file = folder.relative(p).replace(std::path::MAIN_SEPARATOR, "/");
        out.drift.push(Drift { file, problem: format!("a patient file the index leaves out: {why}") });
    }
    compare_patients(&files, &indexed, !problems.is_empty(), &mut out.drift);
    // Grouped by either key (see `pseudonym::alike`), each group once.
    let mut groups: Vec<Vec<String>> = Vec::new();
    for key in [pseudonym::key, pseudonym::capital_key] {
        let mut by_key: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for p in &files {
            by_key.entry(key(&p.pseudonym)).or_default().push(p.pseudonym.clone());
        }
        for g in by_key.into_values().filter(|v| v.len() > 1) {
            if !groups.contains(&g) {
                groups.push(g);
            }
        }
    }
    out.look_alikes = groups;
    Ok(files)
}

/// The patient files against the index's patients.
fn compare_patients(files: &[Patient], indexed: &[Patient], some_unread: bool, drift: &mut Vec<Drift>) {
    for p in files {
        match indexed.iter().find(|q| q.pseudonym == p.pseudonym) {
            None => drift.push(Drift {
                file: format!("patient \"{}\"", crate::text::printable(&p.pseudonym)),
                problem: "has a patient file but is not in the index".into(),
            }),
            Some(q) if q != p => drift.push(Drift {
                file: format!("patient \"{}\"", crate::text::printable(&p.pseudonym)),
                problem: "the index holds other details than the patient file".into(),
            }),
            Some(_) => {}
        }
    }
    for q in indexed {
        if !files.iter().any(|p| p.pseudonym == q.pseudonym) {
            let problem = if some_unread {
                "is in the index but has no patient file that reads (see the patient files above)"
            } else {
                "is in the index but has no patient file"
            };
            drift.push(Drift {
                file: format!("patient \"{}\"", crate::text::printable(&q.pseudonym)),
                problem: problem.into(),
            });
        }
    }
}
