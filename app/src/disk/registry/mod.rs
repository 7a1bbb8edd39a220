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
mod folder;
mod import;
pub mod index;
mod patients;
mod plans;
pub mod progress;
pub mod pseudonym;
mod rebuild;
mod records;
pub mod sqlite;
mod store;
mod whole;

pub use folder::{DataFolder, default_data_dir};
pub use index::SessionEntry;
pub use records::{AffectedSide, DuplicatePatient, INDEX_FILE, Indexed, Patient, PlanEntry, Skipped};
pub use store::Registry;
pub use whole::{claim_session_path, stray_temporaries};
