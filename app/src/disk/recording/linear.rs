//! The recovery scan: a file read record by record from its start, every guard on — for a cut
//! file, or one whose checksums or index cannot be trusted. MCAP chunks stand alone, so past a
//! damaged record the scan looks for the next chunk that is whole (its header plausible, its
//! CRC holding) and goes on from there: every intact chunk is kept, before and after the
//! damage, and the time ranges lost are reported as gaps.

use super::bytes::{u32_at, u64_at};
use super::chunk::{Budget, Compression, MAX_CHUNK_BYTES, Whole, check_claim, most_from};
use super::codec::decode_block;
use super::layout::{EVENTS_TOPIC, MANIFEST, MANIFEST_COPY, SAMPLE_BLOCKS_TOPIC, SAMPLE_TOPIC, SUMMARY};
use super::recovered::{RecordingError, Recovered, dropped_events_of, manifest, summary_of};
use control_core::session::metrics::SegmentMetrics;
use control_core::session::{Event, Sample, Session, SessionHeader};
use std::collections::BTreeMap;

/// A file shorter than this that breaks off before a manifest was read is taken as cut inside
/// the manifest (which is the first record and takes a few kB), not as a foreign file.
const MANIFEST_CUT_BYTES: usize = 64 * 1024;

/// The work the scan may do, in bytes touched (fed to the MCAP reader, walked over, searched),
/// per byte of file: a whole file costs about 1, a damaged one a little more per damaged part.
/// Past it the scan stops and says so, so no file can make it do more (chunks nested in chunks,
/// each tried in turn, would otherwise cost the square of the file's size). Decompression is
/// bounded apart: at most [`super::chunk::MAX_RATIO`] bytes out per byte fed.
const WORK_PER_BYTE: u64 = 8;
/// The damaged parts a warning names one by one; the rest are counted.
const SHOWN_GAPS: usize = 10;

/// Work any file may cost, whatever its size.
const WORK_FLOOR: u64 = 64 << 20;

/// Why the MCAP reader is not given a record: a damaged chunk header, or a chunk compressed
/// with what this reader does not decode.
struct Refused {
    why: String,
    /// The compression is one this Tonus does not read (not damage: a file of another writer).
    unsupported: bool,
}

/// How much of `bytes`, from the record boundary `from`, the MCAP reader may be given: up to
/// the first record that runs past `limit` (the end of the file, or where another file is
/// joined on: a cut; the reader then ends cleanly before it), or the first chunk whose header
/// is not believed (an absurd size or ratio — the reader would allocate and decompress what it
/// claims — or an unknown compression), with the reason for the latter; and the record headers
/// walked over.
fn sane_prefix(bytes: &[u8], from: usize, limit: usize) -> (usize, Option<Refused>, u64) {
    let u64_at = |at: usize| u64_at(bytes, at);
    let mut at = from;
    let mut walked = 0;
    while at < limit {
        walked += 1;
        if bytes[at..].starts_with(mcap::MAGIC) {
            // The closing magic after the footer (anything after it is not this recording's).
            return ((at + mcap::MAGIC.len()).min(bytes.len()), None, walked);
        }
        let Some(len) = u64_at(at + 1) else { return (at, None, walked) };
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)).filter(|&e| e <= limit) else {
            return (at, None, walked);
        };
        if bytes[at] == mcap::records::op::CHUNK
            && let Err(refused) = chunk_header_believed(&bytes[body..end])
        {
            let why = format!("the chunk at byte {at} {}", refused.why);
            return (at, Some(Refused { why, ..refused }), walked);
        }
        at = end;
    }
    (limit, None, walked)
}

/// Whether a chunk record's body (`record`) holds a header whose claims may be believed.
fn chunk_header_believed(record: &[u8]) -> Result<(), Refused> {
    let damaged = |why: String| Refused { why, unsupported: false };
    // start, end time | uncompressed size | CRC | compression (u32 length, name) | compressed size
    let (Some(size), Some(name_len)) = (u64_at(record, 16), u32_at(record, 28)) else {
        return Err(damaged("is shorter than a chunk header".into()));
    };
    let name_end = usize::try_from(name_len).ok().and_then(|l| l.checked_add(32)).filter(|&e| e <= record.len());
    let Some(name_end) = name_end else { return Err(damaged(format!("names a compression of {name_len} bytes"))) };
    let compression =
        Compression::of(&record[32..name_end]).map_err(|e| Refused { why: format!("is {e}"), unsupported: true })?;
    let compressed = u64_at(record, name_end).ok_or_else(|| damaged("is shorter than a chunk header".into()))?;
    // What the record holds, whatever the header says it does.
    let held = (record.len() - name_end).saturating_sub(8) as u64;
    check_claim(compression, size, compressed.min(held)).map_err(damaged)
}

/// Where the next chunk at or after `from` seems to start: a chunk opcode, a record length that
/// ends within the file, and a compression this reader decodes (`zstd`, ours, or `lz4`) where
/// a chunk header names it. The reader's CRC check then tells a real chunk from bytes that only
/// look like one.
fn next_chunk(bytes: &[u8], from: usize) -> Option<usize> {
    let u64_at = |at: usize| u64_at(bytes, at);
    let u32_at = |at: usize| u32_at(bytes, at);
    (from..bytes.len().saturating_sub(45)).find(|&p| {
        bytes[p] == mcap::records::op::CHUNK
            && match u32_at(p + 37) {
                Some(4) => &bytes[p + 41..p + 45] == b"zstd",
                Some(3) => &bytes[p + 41..p + 44] == b"lz4",
                _ => false,
            }
            && u64_at(p + 1)
                .and_then(|l| usize::try_from(l).ok())
                .and_then(|l| (p + 9).checked_add(l))
                .is_some_and(|e| e <= bytes.len())
    })
}

/// Where another MCAP file begins in `whole` at or after `from` (its magic and header opcode).
fn joined_at(whole: &[u8], from: usize) -> Option<usize> {
    let from = from.max(mcap::MAGIC.len());
    whole
        .get(from..)?
        .windows(mcap::MAGIC.len() + 1)
        .position(|w| w.starts_with(mcap::MAGIC) && w[mcap::MAGIC.len()] == mcap::records::op::HEADER)
        .map(|p| from + p)
}

/// The records of `buf`, chunks flattened, read with every guard the mcap reader has: no end
/// magic needed (a cut file), each chunk's CRC checked before its records are parsed (a bit
/// flip that still decompresses yields no garbage records), and no record or chunk longer than
/// [`MAX_CHUNK_BYTES`] (a damaged length must not make it allocate exabytes and abort).
struct GuardedRecords<'a, 'w> {
    buf: &'a [u8],
    reader: mcap::sans_io::LinearReader,
    /// Bytes handed to the reader so far: after a record, where it ends.
    fed: usize,
    /// The scan's work, which the bytes handed to the reader add to.
    work: &'w mut u64,
}

/// The longest record (or chunk content) believed in `len` bytes of file: what they could hold
/// at the ratio limit, and never over the chunk limit.
fn record_limit(len: usize) -> u64 {
    most_from(len as u64).min(MAX_CHUNK_BYTES)
}

impl<'a, 'w> GuardedRecords<'a, 'w> {
    /// From the start of a file (`at_file_start`, its magic first) or from a record boundary;
    /// the bytes fed are added to `work`.
    fn new(buf: &'a [u8], at_file_start: bool, work: &'w mut u64, budget: &Budget) -> Self {
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_skip_start_magic(!at_file_start)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            // No record, and no chunk's content, is believed longer than what is left of
            // the file could hold at the ratio limit: a claim past it had the reader set aside
            // room for it (a 173-byte file claiming 64 MiB held 64 MiB).
            .with_record_length_limit(usize::try_from(record_limit(buf.len())).unwrap_or(usize::MAX));
        let mut reader = mcap::sans_io::LinearReader::new_with_options(options);
        // In place of the crate's own decoders (lz4: the C library; zstd: a window the frame
        // header sizes). The only failure is an empty name, which neither has.
        for whole in [Whole::lz4(budget.clone()), Whole::zstd(budget.clone())] {
            let added = reader.add_decompressor(whole);
            debug_assert!(added.is_ok());
        }
        Self { buf, reader, fed: 0, work }
    }
}

impl<'a> Iterator for GuardedRecords<'a, '_> {
    type Item = Result<mcap::records::Record<'a>, String>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.buf.len());
                    self.reader.insert(len).copy_from_slice(&self.buf[..len]);
                    self.reader.notify_read(len);
                    self.buf = &self.buf[len..];
                    self.fed += len;
                    *self.work += len as u64;
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                    return Some(super::guard::parse_record(opcode, data).map(mcap::records::Record::into_owned));
                }
                Err(e) => return Some(Err(e.to_string())),
            }
        }
        None
    }
}

/// The linear scan, record by record; past a damaged record, on from the next whole chunk.
/// When the manifest itself is damaged, the scan starts again after its copy.
pub(super) fn read_linear(whole: &[u8]) -> Result<Recovered, RecordingError> {
    // Where another file is joined on, looked for once (the scan never goes past it).
    let join = joined_at(whole, 0);
    let work = whole.len() as u64;
    let budget = Budget::for_file(whole.len());
    match scan_from(whole, Scan { join, work, budget: budget.clone(), ..Scan::default() }, 0) {
        Err(
            e @ (RecordingError::BadManifest(_) | RecordingError::NotTonus(_) | RecordingError::CutBeforeManifest(_)),
        ) => {
            let Some((header, end)) = manifest_copy(whole) else { return Err(e) };
            let scan = Scan {
                header: Some(header),
                manifest_damaged: Some(e.to_string()),
                join,
                work,
                budget,
                ..Scan::default()
            };
            scan_from(whole, scan, end)
        }
        read => read,
    }
}

/// The manifest's copy in the first bytes of `whole`, and where its record ends: found by its
/// name, the metadata record around it checked for opcode and lengths.
fn manifest_copy(whole: &[u8]) -> Option<(SessionHeader, usize)> {
    let head = &whole[..whole.len().min(MANIFEST_CUT_BYTES * 4)];
    let name = MANIFEST_COPY.as_bytes();
    let at = head.windows(name.len()).position(|w| w == name)?;
    // opcode (1) | record length (u64) | name length (u32) | name …
    let start = at.checked_sub(1 + 8 + 4)?;
    let u64_at = |p: usize| u64_at(whole, p);
    let u32_at = |p: usize| u32_at(whole, p);
    if whole[start] != mcap::records::op::METADATA || u32_at(start + 9) != u32::try_from(name.len()).ok() {
        return None;
    }
    let len = usize::try_from(u64_at(start + 1)?).ok()?;
    let end = (start + 9).checked_add(len).filter(|&e| e <= whole.len())?;
    match super::guard::parse_record(mcap::records::op::METADATA, &whole[start + 9..end]).ok()? {
        mcap::records::Record::Metadata(m) => manifest(&m.metadata).ok().map(|h| (h, end)),
        _ => None,
    }
}

/// The scan from `from` (0: the file's start) with what `scan` holds already.
fn scan_from(whole: &[u8], mut scan: Scan, mut from: usize) -> Result<Recovered, RecordingError> {
    // 85 bytes a tick on disk in format 3 (33 in format 2, which then grows once or twice):
    // room for most samples up front, never much more than the file could hold.
    scan.samples.reserve(whole.len() / 96);
    let budget = (whole.len() as u64).saturating_mul(WORK_PER_BYTE).saturating_add(WORK_FLOOR);
    let stop = loop {
        let Some(damage) = read_segment(whole, from, &mut scan)? else { break None };
        match damage.next_chunk {
            Some(at) if scan.work > budget => {
                break Some(format!(
                    "{}; the scan stopped at byte {at}: going on would cost more than {WORK_PER_BYTE} times the \
                     file's size (damage everywhere, or a file made to exhaust the reader)",
                    damage.why
                ));
            }
            Some(at) => {
                scan.gap_from_here(damage.why);
                from = at;
            }
            None => break Some(damage.why),
        }
    };
    scan.finish(stop, whole.len())
}

/// Where a segment of the scan met damage: why, and where the next whole-looking chunk after
/// it starts (none: nothing after it can be read).
struct Damage {
    why: String,
    next_chunk: Option<usize>,
}

impl Damage {
    /// Damage for `why`, the next chunk looked for from `resume_from` in `whole` (the search
    /// added to `scan`'s work).
    fn at(why: String, whole: &[u8], resume_from: usize, scan: &mut Scan) -> Self {
        // Past the damage, the scan never goes on into another MCAP file (two files joined):
        // its chunks are another recording's.
        // A chunk of this file also ends before the other begins: a chunk header cut off by
        // the join would otherwise claim the other file's bytes, and the scan, once past the
        // join, would go on through the other file's chunks.
        let joined = scan.joined_at(whole, resume_from.saturating_sub(1));
        let next = next_chunk(&whole[..joined.unwrap_or(whole.len())], resume_from);
        scan.work += next.unwrap_or(whole.len()).saturating_sub(resume_from) as u64;
        let why = match joined {
            Some(j) if next.is_none() => {
                format!("{why}; another MCAP file begins at byte {j} (files joined?), not read")
            }
            _ => why,
        };
        Self { why, next_chunk: next }
    }
}

/// Scans `whole` from `from` (0: the file's start, else a chunk's) until the end or the first
/// damage.
fn read_segment(whole: &[u8], from: usize, scan: &mut Scan) -> Result<Option<Damage>, RecordingError> {
    let start = if from == 0 { mcap::MAGIC.len() } else { from };
    // No record runs into another MCAP file joined on (a record cut by the join would
    // otherwise claim the other file's bytes, and the walk land in it).
    let limit = scan.joined_at(whole, start).unwrap_or(whole.len());
    let (sane, damaged, walked) = sane_prefix(whole, start, limit);
    // A record header is 9 bytes.
    scan.work += walked * 9;
    if let Some(Refused { why, unsupported }) = &damaged {
        scan.refused += 1;
        scan.first_refused.get_or_insert_with(|| why.clone());
        if *unsupported {
            scan.unsupported.get_or_insert_with(|| why.clone());
        }
    }
    let damaged = damaged.map(|r| r.why);
    let bytes = &whole[..sane];
    let mut work = 0;
    let mut records = GuardedRecords::new(&bytes[from..], from == 0, &mut work, &scan.budget);
    // The end of the last record read whole: the failing record starts there.
    let mut last_good = from;
    while let Some(r) = records.next() {
        let record = match r {
            Ok(r) => r,
            // Short of the first kilobytes the manifest (the first record, a few kB of RON) may
            // simply have been cut: say so rather than call the file foreign.
            Err(e) if scan.header.is_none() && whole.len() < MANIFEST_CUT_BYTES => {
                return Err(RecordingError::CutBeforeManifest(e));
            }
            Err(e) if scan.header.is_none() => return Err(RecordingError::NotTonus(e)),
            Err(e) => {
                drop(records);
                scan.work += work;
                return Ok(Some(Damage::at(e, whole, last_good + 1, scan)));
            }
        };
        if let Some(why) = scan.take(record, bytes)? {
            let resume = from + records.fed;
            drop(records);
            scan.work += work;
            return Ok(Some(Damage::at(why, whole, resume, scan)));
        }
        last_good = from + records.fed;
    }
    drop(records);
    scan.work += work;
    // A damaged chunk header ended the segment early; so did a record running past the end —
    // a cut, or, when a whole chunk follows, a damaged record length.
    if let Some(why) = damaged {
        return Ok(Some(Damage::at(why, whole, sane + 1, scan)));
    }
    if sane < whole.len() && scan.closed {
        scan.trailing = Some((sane, scan.joined_at(whole, sane) == Some(sane)));
    }
    if sane < whole.len() && !scan.closed {
        let why = format!("the record at byte {sane} claims a length past the end of the file (a damaged header)");
        // Another file joined on after it: the walk stopped at the join.
        if let Some(j) = scan.joined_at(whole, sane) {
            let why = format!(
                "the recording is cut at byte {sane}; another MCAP file begins at byte {j} (files joined?), not read"
            );
            return Ok(Some(Damage { why, next_chunk: None }));
        }
        let damage = Damage::at(why, whole, sane + 1, scan);
        // No whole chunk after it: the file was cut there, not damaged.
        return Ok(damage.next_chunk.is_some().then_some(damage));
    }
    Ok(None)
}

/// What the linear scan has read so far.
#[derive(Default)]
struct Scan {
    header: Option<SessionHeader>,
    samples: Vec<Sample>,
    events: Vec<Event>,
    /// Channel id → topic.
    topics: BTreeMap<u16, String>,
    dropped: Option<u64>,
    dropped_events: Option<u64>,
    metrics: Option<Vec<SegmentMetrics>>,
    /// The footer and the closing magic were read.
    closed: bool,
    /// The data end record was read.
    data_end: bool,
    /// Time ranges lost to damage, s: from the last sample before to the first after.
    gaps: Vec<(f64, f64)>,
    /// A gap begun at this sample time (0 before any), waiting for the next sample.
    open_gap: Option<f64>,
    /// What the first damage skipped was.
    first_damage: Option<String>,
    /// The manifest was damaged (why) and its copy read.
    manifest_damaged: Option<String>,
    /// Samples dropped for coming out of time order.
    out_of_order: usize,
    /// The sequence number of the last sample taken (format 3 numbers them from 1).
    last_seq: Option<u32>,
    /// Messages whose chunk was whole but that could not be decoded (an unknown stage or event
    /// kind, say, from a newer Tonus): skipped one by one, the first's reason kept.
    undecodable: usize,
    first_undecodable: Option<String>,
    /// Where bytes follow a closed recording, and whether another MCAP file begins there.
    trailing: Option<(usize, bool)>,
    /// Where the first MCAP file joined on begins (looked for once).
    join: Option<usize>,
    /// The work done so far, in bytes touched (see [`WORK_PER_BYTE`]).
    work: u64,
    /// The first chunk met whose compression this Tonus does not read: why.
    unsupported: Option<String>,
    /// Chunks not read for what their headers claim (a size or ratio not believed, an unknown
    /// compression), and the first's reason.
    refused: usize,
    first_refused: Option<String>,
    /// What the file may still decompress to ([`super::chunk::DECOMPRESSED_PER_BYTE`]).
    budget: Budget,
}

impl Scan {
    /// Where another MCAP file begins in `whole` at or after `from` (the one found first, when
    /// it is there; looked for again only past it).
    fn joined_at(&mut self, whole: &[u8], from: usize) -> Option<usize> {
        match self.join {
            Some(j) if j >= from.max(mcap::MAGIC.len()) => Some(j),
            Some(_) => {
                self.work += whole.len().saturating_sub(from) as u64;
                joined_at(whole, from)
            }
            None => None,
        }
    }

    /// The scan skips damage here: a gap begins after the last sample read.
    fn gap_from_here(&mut self, why: String) {
        self.first_damage.get_or_insert(why);
        if self.open_gap.is_none() {
            self.open_gap = Some(self.samples.last().map_or(0.0, |s| s.t_secs));
        }
    }

    /// Takes one record of `bytes` (the part of the file scanned); `Some(why)` when it is
    /// damaged and the scan stops there.
    fn take(&mut self, record: mcap::records::Record<'_>, bytes: &[u8]) -> Result<Option<String>, RecordingError> {
        match record {
            mcap::records::Record::Metadata(m) if m.name == MANIFEST => self.header = Some(manifest(&m.metadata)?),
            mcap::records::Record::Metadata(m) if m.name == SUMMARY => {
                (self.dropped, self.metrics) = summary_of(&m.metadata);
                self.dropped_events = dropped_events_of(&m.metadata);
            }
            mcap::records::Record::Channel(c) => {
                self.topics.insert(c.id, c.topic);
            }
            mcap::records::Record::Message { header: h, data } => return self.message(&h, &data),
            mcap::records::Record::DataEnd(_) => self.data_end = true,
            // Closed means the footer and the closing magic after it: a file missing its
            // last bytes is cut, even when nothing recorded is lost.
            mcap::records::Record::Footer(_) => self.closed = bytes.ends_with(mcap::MAGIC),
            _ => {}
        }
        Ok(None)
    }

    /// Takes one message; `Some(why)` when it is damaged.
    fn message(&mut self, h: &mcap::records::MessageHeader, data: &[u8]) -> Result<Option<String>, RecordingError> {
        let channel_id = h.channel_id;
        let Some(header) = &self.header else { return Err(RecordingError::NotTonus("a message".into())) };
        // The channels are declared in the first chunk; when it was lost, Tonus's own numbering
        // (the samples first, then the events) stands in for it.
        let samples = if header.format_version == 2 { SAMPLE_BLOCKS_TOPIC } else { SAMPLE_TOPIC };
        let topic = self.topics.get(&channel_id).map(String::as_str).or(match channel_id {
            1 => Some(samples),
            2 => Some(EVENTS_TOPIC),
            _ => None,
        });
        match topic {
            // The chunk's CRC held: a message that does not decode is one this Tonus does not
            // know, not damage — it alone is skipped.
            Some(SAMPLE_TOPIC) => match super::message::decode(data, h.log_time) {
                Ok(sample) => self.take_block(std::slice::from_ref(&sample), Some(h.sequence)),
                Err(e) => self.skip(format!("a sample at {:.3} s: {e}", super::message::secs(h.log_time))),
            },
            Some(SAMPLE_BLOCKS_TOPIC) => match decode_block(data) {
                Ok(block) => self.take_block(&block, None),
                Err(e) => self.skip(format!("a sample block: {e}")),
            },
            Some(EVENTS_TOPIC) => match serde_json::from_slice::<Event>(data) {
                Ok(e) => self.events.push(e),
                Err(e) => self.skip(format!("an event: {e}")),
            },
            _ => {}
        }
        Ok(None)
    }

    /// A message skipped because it does not decode.
    fn skip(&mut self, why: String) {
        self.undecodable += 1;
        self.first_undecodable.get_or_insert(why);
    }

    /// Takes samples in time order: a block that does not come after the last sample (a chunk
    /// repeated or moved) is dropped as damage; one that does not follow the last (format 3:
    /// its sequence number, the first of the block's, is not the next; format 2, numbering
    /// none: it comes later than the next tick) leaves a gap (a chunk missing).
    fn take_block(&mut self, block: &[Sample], first_seq: Option<u32>) {
        // Sequence numbers are optional in MCAP (0: none); Tonus numbers its samples from 1.
        let first_seq = first_seq.filter(|&s| s != 0);
        let Some(first) = block.first().map(|s| s.t_secs) else { return };
        let dt = self.header.as_ref().map_or(0.001, |h| h.dt_secs);
        let last = self.samples.last().map(|s| s.t_secs);
        let jumped = match (first_seq, self.last_seq) {
            (Some(seq), Some(last_seq)) => seq != last_seq.wrapping_add(1),
            (Some(seq), None) => seq != 1,
            (None, _) => first > last.map_or(0.0, |l| l + dt) + 0.5 * dt,
        };
        if let Some(last) = last {
            if first <= last {
                self.first_damage.get_or_insert_with(|| {
                    format!(
                        "a block at {first:.3} s came after {last:.3} s (a chunk repeated or out of place), dropped"
                    )
                });
                self.out_of_order += block.len();
                return;
            }
            if self.open_gap.is_none() && jumped {
                self.first_damage
                    .get_or_insert_with(|| format!("no samples from {last:.3} s to {first:.3} s (a chunk missing)"));
                self.open_gap = Some(last);
            }
        }
        if let Some(from) = self.open_gap.take() {
            // A gap only where ticks are missing: damage between two blocks that follow each
            // other (a damaged event, the channels' chunk) lost no samples.
            if jumped {
                self.gaps.push((from, first));
            }
        }
        self.samples.extend_from_slice(block);
        self.last_seq = first_seq.map(|s| s.wrapping_add(block.len() as u32 - 1));
    }

    /// The session read, with the warning that says how and why the scan stopped (`stop`) in a
    /// file of `file_len` bytes.
    #[allow(clippy::too_many_lines)] // one pass over what the scan found, in the order it is said
    fn finish(self, stop: Option<String>, file_len: usize) -> Result<Recovered, RecordingError> {
        let header = self.header.ok_or_else(|| {
            if file_len < MANIFEST_CUT_BYTES {
                RecordingError::CutBeforeManifest("the file ends".into())
            } else {
                RecordingError::NotTonus("the end of the file".into())
            }
        })?;
        let span = self.samples.last().map_or(0.0, |s| s.t_secs);
        let n = self.samples.len();
        // Chunks this Tonus cannot decompress are not "no samples": the file says nothing of
        // them, and must not read as an empty session.
        if n == 0
            && let Some(why) = self.unsupported
        {
            return Err(RecordingError::Unsupported(why));
        }
        // Nor are chunks refused for what decompressing them would cost: a file made to
        // exhaust the reader is an error, not an empty session.
        if n == 0
            && let Err(why) = self.budget.left()
        {
            return Err(RecordingError::Unsupported(why));
        }
        let mut gaps = self.gaps;
        if let Some(from) = self.open_gap {
            // Nothing recorded came after the last damage: lost to the end of the session.
            gaps.push((from, header.duration_secs.max(from)));
        }
        // The times of the samples, to the microsecond (no float noise from the sums of periods).
        let gaps: Vec<(f64, f64)> =
            gaps.iter().map(|&(a, b)| ((a * 1e6).round() / 1e6, (b * 1e6).round() / 1e6)).collect();
        let lost_some = !gaps.is_empty() || self.out_of_order > 0;
        let warning = match (stop, self.closed, self.data_end) {
            (Some(why), _, false) => {
                Some(format!("kept {n} samples ({span:.2} s); the rest is damaged or cut off: {why}"))
            }
            (Some(_), _, true) | (None, false, true) if !lost_some => Some(format!(
                "all {n} samples ({span:.2} s) kept; the index at the end of the file is damaged or cut off"
            )),
            (None, false, false) => {
                Some(format!("the recording was not closed (the program ended early); kept {n} samples ({span:.2} s)"))
            }
            (Some(_), _, true) | (None, false, true) | (None, true, _) => None,
        };
        let warning = if gaps.is_empty() {
            warning
        } else {
            // The first few by name, the rest counted: a file of many damaged parts does not
            // make a warning of megabytes.
            let mut parts = gaps.iter().take(SHOWN_GAPS).map(|(a, b)| format!("{a:.3}–{b:.3} s")).collect::<Vec<_>>();
            if gaps.len() > SHOWN_GAPS {
                let lost: f64 = gaps.iter().map(|(a, b)| b - a).sum();
                parts.push(format!("and {} more ({} in all, {lost:.3} s)", gaps.len() - SHOWN_GAPS, gaps.len()));
            }
            let parts = parts.join(", ");
            let what = if gaps.len() == 1 { "a damaged part" } else { "damaged parts" };
            let why = self.first_damage.unwrap_or_default();
            let skipped = format!("{what} skipped, the chunks after kept; lost: {parts} ({why})");
            Some(
                warning.map_or_else(
                    || format!("kept {n} samples ({span:.2} s); {skipped}"),
                    |w| format!("{w}; {skipped}"),
                ),
            )
        };
        let warning = if self.out_of_order > 0 {
            let dropped =
                format!("{} samples out of time order dropped (a chunk repeated or out of place)", self.out_of_order);
            Some(
                warning.map_or_else(
                    || format!("kept {n} samples ({span:.2} s); {dropped}"),
                    |w| format!("{w}; {dropped}"),
                ),
            )
        } else {
            warning
        };
        let warning = if self.undecodable > 0 {
            let note = format!(
                "{} message(s) could not be decoded and were skipped (the first: {})",
                self.undecodable,
                self.first_undecodable.unwrap_or_default()
            );
            Some(warning.map_or_else(|| format!("kept {n} samples ({span:.2} s); {note}"), |w| format!("{w}; {note}")))
        } else {
            warning
        };
        let warning = if self.refused > 0 {
            let note = format!(
                "{} chunk(s) not read for what their headers claim (the first: {})",
                self.refused,
                self.first_refused.unwrap_or_default()
            );
            Some(warning.map_or_else(|| format!("kept {n} samples ({span:.2} s); {note}"), |w| format!("{w}; {note}")))
        } else {
            warning
        };
        let warning = match self.trailing {
            Some((at, mcap_follows)) => {
                let what =
                    if mcap_follows { "another MCAP file (files joined?)" } else { "bytes that are not part of it" };
                let note = format!("the recording ends at byte {at}; {what} follows, not read");
                Some(warning.map_or_else(|| format!("all {n} samples kept; {note}"), |w| format!("{w}; {note}")))
            }
            None => warning,
        };
        let warning = match self.manifest_damaged {
            Some(why) => {
                let note = format!("the manifest was damaged ({why}); its copy was read");
                Some(warning.map_or_else(|| format!("{note}; all {n} samples kept"), |w| format!("{note}; {w}")))
            }
            None => warning,
        };
        let session = Session { header, samples: self.samples, events: self.events };
        Ok(Recovered {
            session,
            warning,
            dropped_samples: self.dropped,
            dropped_events: self.dropped_events,
            metrics: self.metrics,
            gaps,
        })
    }
}
