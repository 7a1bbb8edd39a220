//! The therapy plans a data folder keeps: `DIR/plans/*.ron` for every patient and
//! `DIR/plans/PATIENT/*.ron` a patient's own.

use super::folder::{DataFolder, FolderLock};
use super::index;
use super::patients::patient_file_name;
use super::records::{Patient, PlanEntry, Skipped};
use super::whole::with_temp_file;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

impl DataFolder {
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
    pub(super) fn all_plan_files(&self, patients: &[Patient]) -> (Vec<PlanEntry>, Vec<Skipped>) {
        let mut skipped = Vec::new();
        let plans = self.plan_files(patients, &mut skipped);
        (plans, skipped)
    }

    pub(super) fn plan_files(&self, patients: &[Patient], skipped: &mut Vec<Skipped>) -> Vec<PlanEntry> {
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
