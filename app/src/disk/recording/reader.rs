//! Reading a session: through the file's index when its checksums say it is as written, by the
//! recovery scan (`linear`) otherwise.

use super::bytes::{u32_at, u64_at};
use super::chunk::{Budget, Compression, check_claim, decompress};
use super::codec::decode_block;
use super::layout::{EVENTS_TOPIC, MANIFEST, SAMPLE_BLOCKS_TOPIC, SAMPLE_TOPIC, SUMMARY};
use super::linear::read_linear;
use super::recovered::{RecordingError, Recovered, dropped_events_of, manifest, summary_of};
use control_core::session::metrics::SegmentMetrics;
use control_core::session::{Event, Sample, Session, SessionHeader};
use std::collections::BTreeMap;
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
        // The bytes in hexadecimal, not Rust's debug text of a slice.
        let start: Vec<String> = bytes[..bytes.len().min(8)].iter().map(|b| format!("{b:02x}")).collect();
        return Err(RecordingError::NotMcap(format!(
            "it does not start with the MCAP magic bytes (it starts {})",
            start.join(" ")
        )));
    }
    let sums = checksums(bytes);
    // The index is trusted only when both checksums say the file is as written; anything else
    // goes through the guarded linear scan.
    if sums.data == Some(true)
        && sums.summary == Some(true)
        && let Some(r) = read_indexed(bytes)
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

/// What a channel holds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Topic {
    Sample,
    Blocks,
    Event,
    Other,
}

/// What a run of chunks holds: samples, events, and the first and last sample numbers.
struct Chunks {
    samples: Vec<Sample>,
    events: Vec<Event>,
    first_seq: Option<u32>,
    last_seq: Option<u32>,
}

/// The samples and events of `chunks` (whole chunk records of a file whose checksums hold),
/// `None` at the first thing malformed or irregular — a message that does not decode, a sample
/// not numbered on from the last or not later than it: the scan then keeps what it can and says
/// what it skipped. The chunks are decompressed with one zstd context (a context made per
/// chunk cost a sixth of the time) and their records walked here.
fn read_chunks(
    bytes: &[u8],
    chunks: &[mcap::records::ChunkIndex],
    kinds: &BTreeMap<u16, Topic>,
    capacity: usize,
    budget: &Budget,
) -> Option<Chunks> {
    let mut dctx = super::chunk::zstd_context().ok()?;
    let (mut samples, mut events) = (Vec::<Sample>::with_capacity(capacity), Vec::new());
    let (mut first_seq, mut last_seq) = (None, None::<u32>);
    let mut buf = Vec::new();
    for c in chunks {
        let records = chunk_records(bytes, c, &mut dctx, &mut buf, budget)?;
        let mut at = 0;
        while at < records.len() {
            let op = records[at];
            let len = usize::try_from(u64_at(records, at + 1)?).ok()?;
            let body = records.get(at + 9..(at + 9).checked_add(len)?)?;
            at += 9 + len;
            if op != mcap::records::op::MESSAGE || body.len() < 22 {
                continue;
            }
            let channel = u16::from_le_bytes([body[0], body[1]]);
            let sequence = u32::from_le_bytes([body[2], body[3], body[4], body[5]]);
            let (log_time, data) = (u64_at(body, 6)?, &body[22..]);
            match kinds.get(&channel) {
                Some(Topic::Sample) => {
                    let s = super::message::decode(data, log_time).ok()?;
                    let in_order = last_seq.is_none_or(|l| sequence == l.wrapping_add(1))
                        && sequence != 0
                        && samples.last().is_none_or(|l| s.t_secs > l.t_secs);
                    if !in_order {
                        return None;
                    }
                    first_seq.get_or_insert(sequence);
                    last_seq = Some(sequence);
                    samples.push(s);
                }
                Some(Topic::Blocks) => samples.append(&mut decode_block(data).ok()?),
                Some(Topic::Event) => events.push(serde_json::from_slice::<Event>(data).ok()?),
                Some(Topic::Other) => {}
                None => return None,
            }
        }
    }
    Some(Chunks { samples, events, first_seq, last_seq })
}

/// The records of the chunk `c` of `bytes`, decompressed into `buf`.
fn chunk_records<'b>(
    bytes: &[u8],
    c: &mcap::records::ChunkIndex,
    dctx: &mut zstd::bulk::Decompressor,
    buf: &'b mut Vec<u8>,
    budget: &Budget,
) -> Option<&'b [u8]> {
    // opcode | record length | start, end time | uncompressed size, CRC | compression | records
    let start = usize::try_from(c.chunk_start_offset).ok()?;
    let record = bytes.get(start..start.checked_add(usize::try_from(c.chunk_length).ok()?)?)?;
    if record.first() != Some(&mcap::records::op::CHUNK) {
        return None;
    }
    let size = u64_at(record, 9 + 16)?;
    let name_len = usize::try_from(u32_at(record, 37)?).ok()?;
    let name = record.get(41..41_usize.checked_add(name_len)?)?;
    let at = 41 + name_len;
    let len = usize::try_from(u64_at(record, at)?).ok()?;
    let compressed = record.get(at + 8..(at + 8).checked_add(len)?)?;
    // An unknown compression, or a claim not believed: the scan says which.
    let compression = Compression::of(name).ok()?;
    check_claim(compression, size, len as u64).ok()?;
    // The file's chunks together: the scan then says why it stopped.
    budget.take(size).ok()?;
    decompress(compression, compressed, usize::try_from(size).ok()?, dctx, buf).ok()?;
    Some(buf.as_slice())
}

/// Whether the file at `path` starts like an MCAP file (and so may be a session): a file's kind
/// is told from its content, not its name. Unreadable files are not.
#[must_use]
pub fn looks_like_mcap(path: &Path) -> bool {
    use std::io::Read as _;
    let mut head = [0_u8; 8];
    crate::disk::regular::open_regular(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == mcap::MAGIC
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
    let u64_at = |at: usize| u64_at(bytes, at);
    let u32_at = |at: usize| u32_at(bytes, at);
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
pub(super) fn read_indexed(bytes: &[u8]) -> Option<Recovered> {
    // The crate's summary reader parses the records unguarded: their lengths are checked first.
    if !super::guard::summary_fits(bytes) {
        return None;
    }
    let summary = mcap::read::Summary::read(bytes).ok()??;
    let Described { header, dropped, metrics, dropped_events } = manifest_and_summary(bytes, &summary)?;
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    // Each chunk once, none inside another: an index naming one chunk many times would have it
    // decompressed as often.
    if chunks.windows(2).any(|w| w[0].chunk_start_offset.saturating_add(w[0].chunk_length) > w[1].chunk_start_offset) {
        return None;
    }
    let kinds = channel_kinds(&summary);
    // Format 3 counts its samples in the statistics (a sample a message): room for each half.
    let counted = summary.stats.as_ref().and_then(|st| {
        let id = summary.channels.values().find(|c| c.topic == SAMPLE_TOPIC)?.id;
        st.channel_message_counts.get(&id).copied()
    });
    // Messages outside chunks (a file Tonus did not write): the scan reads those.
    if chunks.is_empty() && summary.stats.as_ref().is_some_and(|st| st.message_count > 0) {
        return None;
    }
    // Believed only up to what the chunks can hold as Tonus writes them (a chunk has at most
    // CHUNK_SAMPLES ticks): a count made up in a crafted file reserves nothing absurd.
    let capacity = counted
        .and_then(|n| usize::try_from(n).ok())
        .unwrap_or(bytes.len() / 96)
        .min(chunks.len().saturating_mul(super::CHUNK_SAMPLES));
    // Two halves of the chunks on two threads (a 30-minute session: 18 000 chunks to
    // decompress and 1.8 million messages to decode), joined in order.
    let (first, second) = chunks.split_at(chunks.len() / 2);
    let budget = Budget::for_file(bytes.len());
    let halves = std::thread::scope(|scope| {
        let later = scope.spawn(|| read_chunks(bytes, second, &kinds, capacity / 2 + 1, &budget));
        let earlier = read_chunks(bytes, first, &kinds, capacity / 2 + 1, &budget);
        (earlier, later.join().ok().flatten())
    });
    let (Some(earlier), Some(later)) = halves else { return None };
    // The two halves must join as the ticks do: numbered on (format 3) and in time order.
    if let (Some(a), Some(b)) = (earlier.last_seq, later.first_seq)
        && b != a.wrapping_add(1)
    {
        return None;
    }
    let (mut samples, mut events) = (earlier.samples, earlier.events);
    let (mut later_samples, mut later_events) = (later.samples, later.events);
    if let (Some(a), Some(b)) = (samples.last(), later_samples.first())
        && b.t_secs <= a.t_secs
    {
        return None;
    }
    samples.append(&mut later_samples);
    events.append(&mut later_events);
    Some(Recovered {
        session: Session { header, samples, events },
        warning: None,
        dropped_samples: dropped,
        dropped_events,
        metrics,
        gaps: Vec::new(),
    })
}

/// What a file's metadata index leads to: the manifest's session header, and the closing
/// summary's parts (absent in a file not closed).
struct Described {
    header: SessionHeader,
    dropped: Option<u64>,
    metrics: Option<Vec<SegmentMetrics>>,
    dropped_events: Option<u64>,
}

/// The manifest's session header and the closing summary's counts and metrics (dropped
/// samples, segment metrics, dropped events), read through the metadata index of `summary`;
/// `None` when a record the index names does not fit the file or the manifest does not read.
fn manifest_and_summary(bytes: &[u8], summary: &mcap::read::Summary) -> Option<Described> {
    let mut header = None;
    let (mut dropped, mut metrics, mut dropped_events) = (None, None, None);
    // The first index of each name read is read, no other: an index naming one record many
    // times (or thousands of records nobody reads) would have it parsed as often.
    let mut seen: Vec<&str> = Vec::new();
    for idx in &summary.metadata_indexes {
        if !matches!(idx.name.as_str(), MANIFEST | SUMMARY) || seen.contains(&idx.name.as_str()) {
            continue;
        }
        seen.push(idx.name.as_str());
        if !super::guard::record_fits(bytes, idx.offset, idx.length) {
            return None;
        }
        let m = mcap::read::metadata(bytes, idx).ok()?;
        match m.name.as_str() {
            // A manifest that does not read: the scan says why (or reads its copy).
            MANIFEST => header = Some(manifest(&m.metadata).ok()?),
            SUMMARY => {
                (dropped, metrics) = summary_of(&m.metadata);
                dropped_events = dropped_events_of(&m.metadata);
            }
            _ => {}
        }
    }
    Some(Described { header: header?, dropped, metrics, dropped_events })
}

/// What each channel of `summary` holds, by its id.
fn channel_kinds(summary: &mcap::read::Summary) -> BTreeMap<u16, Topic> {
    summary
        .channels
        .values()
        .map(|c| {
            let kind = match c.topic.as_str() {
                SAMPLE_TOPIC => Topic::Sample,
                SAMPLE_BLOCKS_TOPIC => Topic::Blocks,
                EVENTS_TOPIC => Topic::Event,
                _ => Topic::Other,
            };
            (c.id, kind)
        })
        .collect()
}
