//! What a data folder keeps, as the index holds it: patients, plans, and what was done and
//! left out; and the index file's name.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    pub(super) fn of(file: String, plan: &control_core::config::Plan, pseudonym: Option<&str>) -> Self {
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

/// A file left out, and why.
pub(super) type LeftOut = (PathBuf, String);

/// A patient known by a pseudonym only.
pub(super) fn bare_patient(pseudonym: &str) -> Patient {
    Patient { pseudonym: pseudonym.to_owned(), affected_side: None, notes: String::new(), created_unix_secs: 0 }
}

/// The refusal of a pseudonym that is in the folder already.
#[derive(Debug, thiserror::Error)]
#[error("a patient \"{0}\" is in the data folder already")]
pub struct DuplicatePatient(pub String);
