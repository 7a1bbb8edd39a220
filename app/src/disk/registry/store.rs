//! The index's one interface, [`Registry`]: a clinic's server database could be put behind
//! it later without touching the commands or the console.

use super::index::SessionEntry;
use super::records::{Patient, PlanEntry};
use anyhow::Result;

/// The index's one interface. Implementations keep it consistent under several processes at
/// once (two consoles on one data folder).
pub trait Registry: Send {
    /// Why the index may not be written, if it may not: a damaged page (`PRAGMA quick_check`).
    /// A write to a damaged index would go ahead on what it misreads.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn damage(&self) -> Result<Option<String>> {
        Ok(None)
    }
    /// Adds `p` (or refreshes it, when the pseudonym is known: the patient files are the truth).
    ///
    /// # Errors
    /// When the index cannot be written.
    fn put_patient(&mut self, p: &Patient) -> Result<()>;
    /// Every patient, by pseudonym.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn patients(&self) -> Result<Vec<Patient>>;
    /// The patient with `pseudonym`, if known.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn patient(&self, pseudonym: &str) -> Result<Option<Patient>>;
    /// Registers (or re-registers) a session; its patient must be known.
    ///
    /// # Errors
    /// An unknown patient, or an index that cannot be written.
    fn put_session(&mut self, s: &SessionEntry) -> Result<()>;
    /// The session registered with this content hash, if any (its file).
    ///
    /// # Errors
    /// When the index cannot be read.
    fn session_with_hash(&self, content_hash: &str) -> Result<Option<String>>;
    /// A patient's sessions in time order (start, then file).
    ///
    /// # Errors
    /// When the index cannot be read.
    fn sessions_of(&self, pseudonym: &str) -> Result<Vec<SessionEntry>>;
    /// Registers (or re-registers) a plan file; its patient, when it has one, must be known.
    ///
    /// # Errors
    /// An unknown patient, or an index that cannot be written.
    fn put_plan(&mut self, p: &PlanEntry) -> Result<()>;
    /// The plans for every patient, and `pseudonym`'s own when given, by file.
    ///
    /// # Errors
    /// When the index cannot be read.
    fn plans(&self, pseudonym: Option<&str>) -> Result<Vec<PlanEntry>>;
    /// Replaces the whole index with `patients`, `sessions` and `plans`, at once for every
    /// reader.
    ///
    /// # Errors
    /// When the index cannot be written (it is then left as it was).
    fn replace_all(&mut self, patients: &[Patient], sessions: &[SessionEntry], plans: &[PlanEntry]) -> Result<()>;
}
