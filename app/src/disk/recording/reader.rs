//! Reading a session: through the file's index when its checksums say it is as written, by the
//! recovery scan (`linear`) otherwise.

use super::codec::decode_block;
use super::linear::read_linear;
use super::{EVENTS_TOPIC, MANIFEST, RecordingError, Recovered, SAMPLES_TOPIC, SUMMARY, manifest, summary_of};
use control_core::session::{Event, Session};
use std::fs::File;
use std::path::Path;

/// Reads a session: through its index (the summary section) when the file is whole; a
/// truncated or partly damaged file is scanned instead: every chunk that is whole is kept,
/// before and after the damage, and the time ranges lost are in [`Recovered::gaps`].
///
/// # Errors
/// [`RecordingError`] for an empty, foreign, wrong-version or manifest-less file.
pub fn read(bytes: &[u8]) -> Result<Recovered, RecordingError> {
    if bytes.is_empty() {
        return Err(RecordingError::Empty);
    }
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordingError::NotMcap(format!(
            "it does not start with the MCAP magic bytes (it starts {:02x?})",
            &bytes[..bytes.len().min(8)]
        )));
    }
    let sums = checksums(bytes);
    // The index is trusted only when both checksums say the file is as written; anything else
    // goes through the guarded linear scan.
    if sums.data == Some(true)
        && sums.summary == Some(true)
        && let Some(r) = read_indexed(bytes)?
    {
        return Ok(r);
    }
    let mut r = read_linear(bytes)?;
    if r.warning.is_none() {
        let n = r.session.samples.len();
        r.warning = if sums.data == Some(false) {
            Some(format!(
                "the file's checksum does not match what was recorded: something outside the sample blocks \
                 (the manifest with the configs, most likely) changed after the session; all {n} samples kept, \
                 check the configs before trusting them"
            ))
        } else if sums.summary == Some(false) {
            Some(format!("all {n} samples kept; the index at the end of the file is damaged"))
        } else {
            None
        };
    }
    Ok(r)
}

/// Whether the file at `path` starts like an MCAP file (and so may be a session): a file's kind
/// is told from its content, not its name. Unreadable files are not.
#[must_use]
pub fn looks_like_mcap(path: &Path) -> bool {
    use std::io::Read as _;
    let mut head = [0_u8; 8];
    File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == mcap::MAGIC
}

/// What a closed file's own checksums say: `Some(true)` intact, `Some(false)` changed after it
/// was written, `None` not known (a cut file has no footer to find them by).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Checksums {
    /// The MCAP data section: every record from the file's start to the data end record.
    pub(super) data: Option<bool>,
    /// The summary section (the indexes) and the footer's offsets.
    pub(super) summary: Option<bool>,
}

pub(super) fn checksums(bytes: &[u8]) -> Checksums {
    // The footer record: opcode, length (20), summary start, summary offset start, summary CRC;
    // then the closing magic. The data end record (opcode, length 4, CRC) sits just before the
    // summary section.
    const FOOTER: usize = 1 + 8 + 20;
    const DATA_END: usize = 1 + 8 + 4;
    let unknown = Checksums { data: None, summary: None };
    let u64_at = |at: usize| bytes.get(at..at + 8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes);
    let u32_at = |at: usize| bytes.get(at..at + 4).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes);
    if !bytes.ends_with(mcap::MAGIC) || bytes.len() < mcap::MAGIC.len() + FOOTER {
        return unknown;
    }
    let footer = bytes.len() - mcap::MAGIC.len() - FOOTER;
    if bytes[footer] != mcap::records::op::FOOTER || u64_at(footer + 1) != Some(20) {
        return unknown;
    }
    let (Some(summary_start), Some(summary_crc)) = (u64_at(footer + 9), u32_at(footer + 25)) else {
        return unknown;
    };
    let summary_start = usize::try_from(summary_start).unwrap_or(usize::MAX);
    let data_end_end = if summary_start == 0 { footer } else { summary_start };
    let summary = (summary_start != 0 && summary_start <= footer && summary_crc != 0)
        .then(|| crc32fast::hash(&bytes[summary_start..footer + 25]) == summary_crc);
    let data = data_end_end.checked_sub(DATA_END).and_then(|at| {
        let crc = u32_at(at + 9)?;
        (bytes[at] == mcap::records::op::DATA_END && u64_at(at + 1) == Some(4) && crc != 0)
            .then(|| crc32fast::hash(&bytes[..at]) == crc)
    });
    Checksums { data, summary }
}

/// The index path: the manifest and summary from the metadata index, the samples and events
/// chunk by chunk from the chunk index. `None` when the file has no usable index or any part
/// of it fails (the linear scan then says what is wrong and keeps what it can).
pub(super) fn read_indexed(bytes: &[u8]) -> Result<Option<Recovered>, RecordingError> {
    let Ok(Some(summary)) = mcap::read::Summary::read(bytes) else { return Ok(None) };
    let mut header = None;
    let (mut dropped, mut metrics) = (None, None);
    for idx in &summary.metadata_indexes {
        let Ok(m) = mcap::read::metadata(bytes, idx) else { return Ok(None) };
        match m.name.as_str() {
            MANIFEST => header = Some(manifest(&m.metadata)?),
            SUMMARY => (dropped, metrics) = summary_of(&m.metadata),
            _ => {}
        }
    }
    let Some(header) = header else { return Ok(None) };
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    let (mut samples, mut events) = (Vec::with_capacity(bytes.len() / 24), Vec::new());
    for c in &chunks {
        let Ok(messages) = summary.stream_chunk(bytes, c) else { return Ok(None) };
        for m in messages {
            let Ok(m) = m else { return Ok(None) };
            match m.channel.topic.as_str() {
                SAMPLES_TOPIC => match decode_block(&m.data) {
                    Ok(mut block) => samples.append(&mut block),
                    Err(_) => return Ok(None),
                },
                EVENTS_TOPIC => match serde_json::from_slice::<Event>(&m.data) {
                    Ok(e) => events.push(e),
                    Err(_) => return Ok(None),
                },
                _ => {}
            }
        }
    }
    Ok(Some(Recovered {
        session: Session { header, samples, events },
        warning: None,
        dropped_samples: dropped,
        metrics,
        gaps: Vec::new(),
    }))
}
