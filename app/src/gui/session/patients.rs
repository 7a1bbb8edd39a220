//! The session's actions on the data folder: choose a patient, add one, read the patients
//! again, open the progress view (and read it again after each registered session).

use super::Session;
use crate::disk::registry::{DataFolder, Patient};
use crate::gui::action::NewPatient;
use crate::gui::notice::Refusal;
use crate::gui::notice::refuse;

impl Session {
    /// Chooses the patient `pseudonym` of the data folder for the next sessions: true when
    /// chosen (a pseudonym the folder does not hold is said in the folder's error).
    ///
    /// # Errors
    /// While a session runs.
    pub fn choose_patient(&mut self, pseudonym: &str) -> Result<bool, Refusal> {
        if self.is_running() {
            return refuse("Stop the session before changing the patient.");
        }
        let Some(f) = self.folder.as_mut() else { return Ok(false) };
        if !f.patients.iter().any(|p| p.pseudonym == pseudonym) {
            f.error = Some(format!("no patient \"{}\" in the data folder", crate::text::printable(pseudonym)));
            return Ok(false);
        }
        f.chosen = Some(pseudonym.to_owned());
        f.error = None;
        f.progress = None;
        pseudonym.clone_into(&mut self.cfg.pseudonym);
        if f.progress_open {
            f.refresh_progress();
        }
        self.reload_plans();
        self.inform(format!("Patient {pseudonym}"));
        Ok(true)
    }

    /// Adds the patient `new` (pseudonym trimmed; side, notes) to the data folder: its
    /// pseudonym when added. A refused one (empty, too long, control characters, already in the
    /// folder) is said in the folder's error.
    pub fn add_patient(&mut self, new: &NewPatient) -> Option<String> {
        let f = self.folder.as_mut()?;
        let pseudonym = new.pseudonym.trim().to_owned();
        if let Some(why) = crate::text::refusal(&pseudonym, crate::text::MAX_PSEUDONYM_CHARS) {
            f.error = Some(format!("The pseudonym {why}."));
            return None;
        }
        if new.notes.split('\n').any(|line| crate::text::control_char(line).is_some()) {
            f.error = Some("The notes hold control characters other than line breaks.".into());
            return None;
        }
        let p = Patient {
            pseudonym: pseudonym.clone(),
            affected_side: new.side,
            notes: new.notes.trim().to_owned(),
            created_unix_secs: crate::disk::dates::unix_now().unwrap_or(0),
        };
        match DataFolder::open(&f.dir).and_then(|mut d| d.add_patient(&p)) {
            Ok(()) => {
                f.reload();
                Some(pseudonym)
            }
            Err(e) => {
                f.error = Some(format!("{e:#}"));
                None
            }
        }
    }

    /// Reads the data folder's patients again.
    pub fn reload_patients(&mut self) {
        if let Some(f) = self.folder.as_mut() {
            f.reload();
        }
    }

    /// Opens or closes the progress view of the chosen patient (read when it opens).
    pub fn set_progress_open(&mut self, open: bool) {
        if let Some(f) = self.folder.as_mut() {
            f.progress_open = open;
            if open {
                f.refresh_progress();
            }
        }
    }

    /// After a registration: an open progress view reads the new session too.
    pub(super) fn progress_changed(&mut self) {
        if let Some(f) = self.folder.as_mut().filter(|f| f.progress_open) {
            f.refresh_progress();
        }
    }
}
