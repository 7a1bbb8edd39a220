//! What reading a session file gives back: the session with what had to be left out, or why
//! nothing of it could be read; and the manifest and summary records read into it.

use super::layout::READS;
use super::manifest;
use control_core::session::metrics::SegmentMetrics;
use control_core::session::{Session, SessionHeader};
use std::collections::BTreeMap;

/// What is wrong with a file that is not a readable session.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// No bytes at all.
    #[error("the file is empty")]
    Empty,
    /// Not an MCAP file.
    #[error("not a Tonus session (not an MCAP file: {0})")]
    NotMcap(String),
    /// An MCAP file without a Tonus manifest.
    #[error("an MCAP file, but not a Tonus session (no tonus.manifest before: {0})")]
    NotTonus(String),
    /// A Tonus-looking file that ends, or is damaged, before its manifest is whole.
    #[error("the file is cut off or damaged before its manifest ended ({0}): nothing of the session can be read")]
    CutBeforeManifest(String),
    /// Another format version.
    #[error("session format version {found}; this Tonus reads versions 2 and 3")]
    WrongVersion {
        /// The version in the file.
        found: String,
    },
    /// The manifest does not parse.
    #[error("the manifest is damaged: {0}")]
    BadManifest(String),
    /// A session whose samples are in chunks this Tonus does not decompress.
    #[error("no sample can be read: {0}")]
    Unsupported(String),
}

/// A session read back, with what had to be left out.
#[derive(Debug)]
pub struct Recovered {
    /// What could be read.
    pub session: Session,
    /// Set when the file was cut short or damaged: how much was kept and why it stopped.
    pub warning: Option<String>,
    /// Samples the recorder dropped, from the summary (absent in a file not closed).
    pub dropped_samples: Option<u64>,
    /// Loop events the control loop dropped, from the summary (absent in a file not closed,
    /// and in files from before the count was kept).
    pub dropped_events: Option<u64>,
    /// The metrics summary written at the close (absent in a file not closed).
    pub metrics: Option<Vec<SegmentMetrics>>,
    /// Time ranges lost to damage inside the file, s (from the last sample before the damage
    /// to the first after it; to the session's end when nothing came after).
    pub gaps: Vec<(f64, f64)>,
}

/// The `samples`-independent parts of the `tonus.summary` record.
pub(super) fn summary_of(m: &BTreeMap<String, String>) -> (Option<u64>, Option<Vec<SegmentMetrics>>) {
    (m.get("dropped_samples").and_then(|v| v.parse().ok()), m.get("metrics_ron").and_then(|v| ron::from_str(v).ok()))
}

/// The loop events the control loop dropped, from the `tonus.summary` record.
pub(super) fn dropped_events_of(m: &BTreeMap<String, String>) -> Option<u64> {
    m.get("dropped_events").and_then(|v| v.parse().ok())
}

/// The session header of a manifest record (format 2 or 3); its `format_version` says which.
pub(super) fn manifest(m: &BTreeMap<String, String>) -> Result<SessionHeader, RecordingError> {
    let found = m.get("format_version").cloned().unwrap_or_default();
    let Some(version) = found.parse::<u32>().ok().filter(|v| READS.contains(v)) else {
        return Err(RecordingError::WrongVersion { found });
    };
    let text = m.get("manifest_ron").ok_or_else(|| RecordingError::BadManifest("no manifest_ron".into()))?;
    let mut h = manifest::from_ron(text).map_err(RecordingError::BadManifest)?;
    h.format_version = version;
    Ok(h)
}
