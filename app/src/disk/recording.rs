//! The Tonus session file, format version 2: an MCAP file (<https://mcap.dev>), so the `mcap`
//! tools, the Python reader and Foxglove open it too.
//!
//! Layout (everything little-endian):
//! - MCAP profile `tonus`, library `tonus <version>`.
//! - First record after the header: metadata `tonus.manifest` with the keys `format_version`
//!   (`"2"`), `software_version`, and `manifest_ron` (the session header in RON: pseudonym,
//!   device, robot config, protocol, virtual patient, seed, initial stage, duration, period).
//! - Channel `/tonus/samples`, schema `tonus.SampleBlock` (encoding `tonus-columns-v1`), one
//!   message per block of up to 100 ticks (100 ms at 1 kHz), `log_time` = the block's first
//!   sample time in ns. A block is `u32 n`, then column after column: `t_secs` as `n` f64, then
//!   `stage` (`n` u8: 0 passive, 1 active-assistive, 2 active, 3 resistive), `safety` (`n` u8:
//!   0 ok, 1 tripped), then 19 f32 columns: target x, y; command x, y; tip x, y; tip velocity
//!   x, y; joint θ1, θ2; force x, y; pressures 1+, 1−, 2+, 2−, 3+, 3−; α. SI units. Each numeric
//!   column is stored as the wrapping difference of consecutive raw bit patterns (u64 for time,
//!   u32 for the f32s), byte-shuffled (all first bytes, then all second bytes, …): smooth
//!   signals then compress well.
//! - Channel `/tonus/events`, JSON (`{"t_secs": …, "kind": {…}}`), one message per event.
//! - Chunks are zstd-compressed; every block ends its chunk, so a file cut anywhere keeps every
//!   whole chunk before the cut. Nothing is ever rewritten: the writer does not seek.
//! - At the end: metadata `tonus.summary` (`samples`, `dropped_samples`, and `metrics_ron`: the
//!   per-stage-segment metrics of SPEC §3.6 as a RON list of `SegmentMetrics` — stage, start,
//!   duration, mean distance, mean absolute errors and forces along and across, samples; tripped
//!   samples left out), then the MCAP summary
//!   section (chunk and metadata indexes, statistics) and footer.

use anyhow::{Context, Result};
use control_core::control::stage::Stage;
use control_core::session::metrics::{SegmentMetrics, SegmentTracker};
use control_core::session::{Event, SafetyState, Sample, Session, SessionHeader};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// The format version written and read.
pub const FORMAT_VERSION: u32 = 2;
/// Ticks per sample block (and chunk).
pub const BLOCK_SAMPLES: usize = 100;
/// A block is flushed at least this often (wall time), however few samples it holds.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);
/// The file is synced to disk at least this often.
pub const SYNC_EVERY: Duration = Duration::from_secs(1);

const SAMPLES_TOPIC: &str = "/tonus/samples";
const EVENTS_TOPIC: &str = "/tonus/events";
const SAMPLES_ENCODING: &str = "tonus-columns-v1";
const MANIFEST: &str = "tonus.manifest";
const SUMMARY: &str = "tonus.summary";
const F32_COLUMNS: usize = control_core::session::SAMPLE_VALUES;

/// A file that syncs itself to disk when flushed, at most once per [`SYNC_EVERY`].
pub struct SyncingFile {
    inner: BufWriter<File>,
    last_sync: Instant,
}

impl SyncingFile {
    fn new(file: File) -> Self {
        Self { inner: BufWriter::with_capacity(1 << 16, file), last_sync: Instant::now() }
    }
}

impl Write for SyncingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.last_sync.elapsed() >= SYNC_EVERY {
            self.inner.get_ref().sync_data()?;
            self.last_sync = Instant::now();
        }
        Ok(())
    }
}

impl Seek for SyncingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// Writes one session.
pub struct Recorder<W: Write + Seek> {
    mcap: mcap::Writer<W>,
    samples_channel: u16,
    events_channel: u16,
    block: Vec<Sample>,
    bytes: Vec<u8>,
    seq: u32,
    samples: u64,
    last_flush: Instant,
    /// The metrics summary, kept up to date as samples come.
    metrics: SegmentTracker,
}

#[allow(clippy::needless_pass_by_value)] // the shape `map_err` wants
fn mcap_err(e: mcap::McapError) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording into `w` with `header` as its manifest.
    ///
    /// # Errors
    /// When writing fails.
    pub fn new(w: W, header: &SessionHeader) -> Result<Self> {
        let opts = mcap::WriteOptions::new()
            .profile("tonus")
            .library(format!("tonus {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            // Compress on the recorder's own thread: no helper threads next to the control
            // thread on a small machine (and 100-tick chunks are too small to split anyway).
            .compression_threads(0)
            .compression_level(1)
            .chunk_size(None)
            .disable_seeking(true);
        let mut mcap = opts.create(w).map_err(mcap_err)?;
        let manifest_ron = ron::ser::to_string_pretty(header, ron::ser::PrettyConfig::default())
            .context("cannot write the manifest")?;
        let metadata = BTreeMap::from([
            ("format_version".to_owned(), FORMAT_VERSION.to_string()),
            ("software_version".to_owned(), env!("CARGO_PKG_VERSION").to_owned()),
            ("manifest_ron".to_owned(), manifest_ron),
        ]);
        mcap.write_metadata(&mcap::records::Metadata { name: MANIFEST.into(), metadata }).map_err(mcap_err)?;
        let schema = mcap
            .add_schema("tonus.SampleBlock", SAMPLES_ENCODING, b"see the module doc of app/src/recording.rs")
            .map_err(mcap_err)?;
        let samples_channel =
            mcap.add_channel(schema, SAMPLES_TOPIC, SAMPLES_ENCODING, &BTreeMap::new()).map_err(mcap_err)?;
        let events_channel = mcap.add_channel(0, EVENTS_TOPIC, "json", &BTreeMap::new()).map_err(mcap_err)?;
        mcap.flush().map_err(mcap_err)?;
        Ok(Self {
            mcap,
            samples_channel,
            events_channel,
            block: Vec::with_capacity(BLOCK_SAMPLES),
            bytes: Vec::with_capacity(BLOCK_SAMPLES * 200),
            seq: 0,
            samples: 0,
            last_flush: Instant::now(),
            metrics: SegmentTracker::new(header.protocol.trajectory.movement_dir(), header.dt_secs),
        })
    }

    /// Adds a sample; a full block (or one older than [`FLUSH_EVERY`]) goes to disk.
    ///
    /// # Errors
    /// When writing fails.
    pub fn push(&mut self, s: &Sample) -> Result<()> {
        self.block.push(*s);
        self.samples += 1;
        self.metrics.push(s);
        if self.block.len() >= BLOCK_SAMPLES || self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    /// Records an event now.
    ///
    /// # Errors
    /// When writing fails.
    pub fn event(&mut self, e: &Event) -> Result<()> {
        let data = serde_json::to_vec(e).context("cannot encode an event")?;
        let t = (e.t_secs.max(0.0) * 1e9) as u64;
        self.seq += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.events_channel,
            sequence: self.seq,
            log_time: t,
            publish_time: t,
        };
        self.mcap.write_to_known_channel(&header, &data).map_err(mcap_err)
    }

    /// Writes the pending samples as a block and ends the chunk (it is then on disk).
    ///
    /// # Errors
    /// When writing fails.
    pub fn flush(&mut self) -> Result<()> {
        if !self.block.is_empty() {
            self.bytes.clear();
            encode_block(&self.block, &mut self.bytes);
            let t = (self.block[0].t_secs.max(0.0) * 1e9) as u64;
            self.seq += 1;
            let header = mcap::records::MessageHeader {
                channel_id: self.samples_channel,
                sequence: self.seq,
                log_time: t,
                publish_time: t,
            };
            self.mcap.write_to_known_channel(&header, &self.bytes).map_err(mcap_err)?;
            self.block.clear();
        }
        self.mcap.flush().map_err(mcap_err)?;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Samples recorded so far.
    #[must_use]
    pub const fn samples(&self) -> u64 {
        self.samples
    }

    /// Writes the last samples, `events`, the summary (`dropped_samples`) and closes the file.
    ///
    /// # Errors
    /// When writing fails.
    pub fn finish(mut self, events: &[Event], dropped_samples: u64) -> Result<()> {
        self.flush()?;
        for e in events {
            self.event(e)?;
        }
        let metrics_ron = ron::to_string(&self.metrics.segments()).context("cannot write the metrics summary")?;
        let metadata = BTreeMap::from([
            ("samples".to_owned(), self.samples.to_string()),
            ("dropped_samples".to_owned(), dropped_samples.to_string()),
            ("metrics_ron".to_owned(), metrics_ron),
        ]);
        self.mcap.write_metadata(&mcap::records::Metadata { name: SUMMARY.into(), metadata }).map_err(mcap_err)?;
        self.mcap.finish().map_err(mcap_err)?;
        let mut w = self.mcap.into_inner();
        w.flush()?;
        Ok(())
    }
}

/// Creates `path` (and its folder) and starts a recording in it.
///
/// # Errors
/// When the file cannot be created or written.
pub fn create(path: &Path, header: &SessionHeader) -> Result<Recorder<SyncingFile>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    Recorder::new(SyncingFile::new(file), header).with_context(|| format!("cannot write {}", path.display()))
}

fn shuffle_into(raw: &[u8], width: usize, out: &mut Vec<u8>) {
    let n = raw.len() / width;
    for byte in 0..width {
        out.extend((0..n).map(|i| raw[i * width + byte]));
    }
}

/// Element `i` of a byte-shuffled column of `N`-byte values.
fn unshuffled<const N: usize>(data: &[u8], n: usize, i: usize) -> [u8; N] {
    std::array::from_fn(|byte| data[byte * n + i])
}

fn f32_columns(s: &Sample) -> [f32; F32_COLUMNS] {
    s.values().map(|v| v as f32)
}

/// Encodes samples as one block (see the module doc).
pub fn encode_block(samples: &[Sample], out: &mut Vec<u8>) {
    let n = samples.len();
    out.extend_from_slice(&(n as u32).to_le_bytes());
    let mut raw = Vec::with_capacity(n * 8);
    let mut prev = 0_u64;
    for s in samples {
        let bits = s.t_secs.to_bits();
        raw.extend_from_slice(&bits.wrapping_sub(prev).to_le_bytes());
        prev = bits;
    }
    shuffle_into(&raw, 8, out);
    out.extend(samples.iter().map(|s| s.stage.code()));
    out.extend(samples.iter().map(|s| u8::from(s.safety == SafetyState::Tripped)));
    let cols: Vec<[f32; F32_COLUMNS]> = samples.iter().map(f32_columns).collect();
    for c in 0..F32_COLUMNS {
        raw.clear();
        let mut prev = 0_u32;
        for row in &cols {
            let bits = row[c].to_bits();
            raw.extend_from_slice(&bits.wrapping_sub(prev).to_le_bytes());
            prev = bits;
        }
        shuffle_into(&raw, 4, out);
    }
}

/// Decodes a block.
///
/// # Errors
/// A description of what is malformed.
pub fn decode_block(b: &[u8]) -> Result<Vec<Sample>, String> {
    let n = b
        .get(..4)
        .map(|h| u32::from_le_bytes([h[0], h[1], h[2], h[3]]) as usize)
        .ok_or("block shorter than its header")?;
    let want = 4 + n * (8 + 2 + 4 * F32_COLUMNS);
    if b.len() != want {
        return Err(format!("a block of {n} samples needs {want} bytes, has {}", b.len()));
    }
    let t_col = &b[4..4 + 8 * n];
    let mut at = 4 + 8 * n;
    let (stages, safety) = (&b[at..at + n], &b[at + n..at + 2 * n]);
    at += 2 * n;
    let mut cols = vec![[0_f32; F32_COLUMNS]; n];
    for c in 0..F32_COLUMNS {
        let col = &b[at..at + 4 * n];
        at += 4 * n;
        let mut prev = 0_u32;
        for (i, row) in cols.iter_mut().enumerate() {
            prev = prev.wrapping_add(u32::from_le_bytes(unshuffled::<4>(col, n, i)));
            row[c] = f32::from_bits(prev);
        }
    }
    let mut prev = 0_u64;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        prev = prev.wrapping_add(u64::from_le_bytes(unshuffled::<8>(t_col, n, i)));
        let stage = Stage::from_code(stages[i]).ok_or_else(|| format!("unknown stage code {}", stages[i]))?;
        let safety = match safety[i] {
            0 => SafetyState::Ok,
            1 => SafetyState::Tripped,
            x => return Err(format!("unknown safety code {x}")),
        };
        out.push(Sample::from_values(f64::from_bits(prev), stage, safety, cols[i].map(f64::from)));
    }
    Ok(out)
}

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
    #[error("session format version {found}; this Tonus reads version {FORMAT_VERSION}")]
    WrongVersion {
        /// The version in the file.
        found: String,
    },
    /// The manifest does not parse.
    #[error("the manifest is damaged: {0}")]
    BadManifest(String),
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
    /// The metrics summary written at the close (absent in a file not closed).
    pub metrics: Option<Vec<SegmentMetrics>>,
}

/// The `samples`-independent parts of the `tonus.summary` record.
fn summary_of(m: &BTreeMap<String, String>) -> (Option<u64>, Option<Vec<SegmentMetrics>>) {
    (m.get("dropped_samples").and_then(|v| v.parse().ok()), m.get("metrics_ron").and_then(|v| ron::from_str(v).ok()))
}

/// Reads a session: through its index (the summary section) when the file is whole; a
/// truncated or partly damaged file is scanned instead and recovered up to its last good chunk.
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
struct Checksums {
    /// The MCAP data section: every record from the file's start to the data end record.
    data: Option<bool>,
    /// The summary section (the indexes) and the footer's offsets.
    summary: Option<bool>,
}

fn checksums(bytes: &[u8]) -> Checksums {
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
fn read_indexed(bytes: &[u8]) -> Result<Option<Recovered>, RecordingError> {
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
    }))
}

/// A file shorter than this that breaks off before a manifest was read is taken as cut inside
/// the manifest (which is the first record and takes a few kB), not as a foreign file.
const MANIFEST_CUT_BYTES: usize = 64 * 1024;

/// The largest uncompressed chunk believed: ours hold 100 ticks (about 10 kB) or a few events.
const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// How much of `bytes` the MCAP reader may be given: up to the first record that runs past the
/// end of the file (a cut: the reader then ends cleanly before it), or the first chunk claiming
/// an absurd uncompressed size (a damaged header: the reader would try to allocate it and abort
/// the process), with the reason for the latter.
fn sane_prefix(bytes: &[u8]) -> (usize, Option<String>) {
    let u64_at = |at: usize| bytes.get(at..at + 8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes);
    let mut at = mcap::MAGIC.len();
    while at < bytes.len() {
        if &bytes[at..] == mcap::MAGIC {
            break; // the closing magic after the footer
        }
        let Some(len) = u64_at(at + 1) else { return (at, None) };
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)).filter(|&e| e <= bytes.len())
        else {
            return (at, None);
        };
        if bytes[at] == mcap::records::op::CHUNK
            && let Some(size) = u64_at(body + 16)
            && size > MAX_CHUNK_BYTES
        {
            return (at, Some(format!("the chunk at byte {at} claims {size} bytes uncompressed (a damaged header)")));
        }
        at = end;
    }
    (bytes.len(), None)
}

/// The records of `buf`, chunks flattened, read with every guard the mcap reader has: no end
/// magic needed (a cut file), each chunk's CRC checked before its records are parsed (a bit
/// flip that still decompresses yields no garbage records), and no record or chunk longer than
/// [`MAX_CHUNK_BYTES`] (a damaged length must not make it allocate exabytes and abort).
struct GuardedRecords<'a> {
    buf: &'a [u8],
    reader: mcap::sans_io::LinearReader,
}

impl<'a> GuardedRecords<'a> {
    fn new(buf: &'a [u8]) -> Self {
        let options = mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(usize::try_from(MAX_CHUNK_BYTES).unwrap_or(usize::MAX));
        Self { buf, reader: mcap::sans_io::LinearReader::new_with_options(options) }
    }
}

impl<'a> Iterator for GuardedRecords<'a> {
    type Item = Result<mcap::records::Record<'a>, mcap::McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(self.buf.len());
                    self.reader.insert(len).copy_from_slice(&self.buf[..len]);
                    self.reader.notify_read(len);
                    self.buf = &self.buf[len..];
                }
                Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                    return Some(mcap::parse_record(opcode, data).map(mcap::records::Record::into_owned));
                }
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }
}

/// The linear scan, record by record, stopping at the first damaged one.
fn read_linear(whole: &[u8]) -> Result<Recovered, RecordingError> {
    let (sane, damaged) = sane_prefix(whole);
    let bytes = &whole[..sane];
    let records = GuardedRecords::new(bytes);
    let mut header: Option<SessionHeader> = None;
    // About 32 bytes a tick on disk: room for that many samples up front, no regrowth.
    let (mut samples, mut events) = (Vec::with_capacity(bytes.len() / 24), Vec::new());
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut stop: Option<String> = None;
    let (mut dropped, mut metrics) = (None, None);
    let (mut closed, mut data_end) = (false, false);
    for r in records {
        let record = match r {
            Ok(r) => r,
            // Short of the first kilobytes the manifest (the first record, a few kB of RON) may
            // simply have been cut: say so rather than call the file foreign.
            Err(e) if header.is_none() && whole.len() < MANIFEST_CUT_BYTES => {
                return Err(RecordingError::CutBeforeManifest(e.to_string()));
            }
            Err(e) if header.is_none() => return Err(RecordingError::NotTonus(e.to_string())),
            Err(e) => {
                stop = Some(e.to_string());
                break;
            }
        };
        match record {
            mcap::records::Record::Metadata(m) if m.name == MANIFEST => header = Some(manifest(&m.metadata)?),
            mcap::records::Record::Metadata(m) if m.name == SUMMARY => {
                (dropped, metrics) = summary_of(&m.metadata);
            }
            mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            mcap::records::Record::Message { header: h, data } => {
                if header.is_none() {
                    return Err(RecordingError::NotTonus("a message".into()));
                }
                match topics.get(&h.channel_id).map(String::as_str) {
                    Some(SAMPLES_TOPIC) => match decode_block(&data) {
                        Ok(mut block) => samples.append(&mut block),
                        Err(e) => {
                            stop = Some(format!("damaged sample block: {e}"));
                            break;
                        }
                    },
                    Some(EVENTS_TOPIC) => match serde_json::from_slice::<Event>(&data) {
                        Ok(e) => events.push(e),
                        Err(e) => {
                            stop = Some(format!("damaged event: {e}"));
                            break;
                        }
                    },
                    _ => {}
                }
            }
            mcap::records::Record::DataEnd(_) => data_end = true,
            // Closed means the footer and the closing magic after it: a file missing its
            // last bytes is cut, even when nothing recorded is lost.
            mcap::records::Record::Footer(_) => closed = bytes.ends_with(mcap::MAGIC),
            _ => {}
        }
    }
    // A damaged chunk header ended the scan early: that is why it stopped.
    if damaged.is_some() {
        stop = damaged;
    }
    let header = header.ok_or_else(|| {
        if whole.len() < MANIFEST_CUT_BYTES {
            RecordingError::CutBeforeManifest("the file ends".into())
        } else {
            RecordingError::NotTonus("the end of the file".into())
        }
    })?;
    let span = samples.last().map_or(0.0, |s| s.t_secs);
    let n = samples.len();
    let warning = match (stop, closed, data_end) {
        (Some(why), _, false) => Some(format!("kept {n} samples ({span:.2} s); the rest is damaged or cut off: {why}")),
        (Some(_), _, true) | (None, false, true) => {
            Some(format!("all {n} samples ({span:.2} s) kept; the index at the end of the file is damaged or cut off"))
        }
        (None, false, false) => {
            Some(format!("the recording was not closed (the program ended early); kept {n} samples ({span:.2} s)"))
        }
        (None, true, _) => None,
    };
    Ok(Recovered { session: Session { header, samples, events }, warning, dropped_samples: dropped, metrics })
}

fn manifest(m: &BTreeMap<String, String>) -> Result<SessionHeader, RecordingError> {
    let version = m.get("format_version").cloned().unwrap_or_default();
    if version != FORMAT_VERSION.to_string() {
        return Err(RecordingError::WrongVersion { found: version });
    }
    let text = m.get("manifest_ron").ok_or_else(|| RecordingError::BadManifest("no manifest_ron".into()))?;
    let h: SessionHeader = ron::from_str(text).map_err(|e| RecordingError::BadManifest(e.to_string()))?;
    h.validate().map_err(RecordingError::BadManifest)?;
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use control_core::model::kinematics::JointAngles;
    use control_core::model::math::Vec2;

    fn sample(i: u32) -> Sample {
        let t = f64::from(i) * 0.001;
        Sample {
            t_secs: t,
            stage: Stage::ALL[(i / 7 % 4) as usize],
            safety: if i.is_multiple_of(11) { SafetyState::Tripped } else { SafetyState::Ok },
            target_m: Vec2::new(0.35, 0.16 + 0.04 * (0.1 * t).sin()),
            command_m: Vec2::new(0.351, 0.161),
            tip_m: Vec2::new(0.349 + 1e-6 * f64::from(i), 0.159),
            tip_velocity_m_per_s: Vec2::new(-0.01, 0.02),
            joints: JointAngles::new(0.3, 1.7),
            force_n: Vec2::new(f64::from(i % 13) * 0.01, -1.5),
            pressures_pa: [200_000.0, 210_000.0, 190_000.0, 180_000.0, 220_000.0, 230_000.5],
            alpha: 0.25,
        }
    }

    #[test]
    fn a_block_round_trips_every_field() {
        let s: Vec<Sample> = (0..137).map(sample).collect();
        let mut b = Vec::new();
        encode_block(&s, &mut b);
        let back = decode_block(&b).expect("decode");
        assert_eq!(back.len(), s.len());
        for (a, b) in s.iter().zip(&back) {
            // Time and the codes exactly; the rest as f32.
            assert_eq!(a.t_secs.to_bits(), b.t_secs.to_bits());
            assert_eq!((a.stage, a.safety), (b.stage, b.safety));
            let fa = f32_columns(a);
            let fb = f32_columns(b);
            assert_eq!(fa.map(f32::to_bits), fb.map(f32::to_bits));
        }
        assert!(decode_block(&b[..b.len() - 1]).is_err());
    }

    fn header() -> SessionHeader {
        control_core::session::runner::SessionSetup {
            robot: control_core::config::RobotConfig::simulator_default(),
            protocol: control_core::config::Protocol::seed000(),
            patient: control_core::config::PatientConfig::builtin("none").expect("patient"),
            stage: Stage::Active,
            duration_secs: 1.0,
            seed: 7,
            patient_pseudonym: "P-rt".into(),
            faults: Vec::new(),
        }
        .header()
    }

    /// A closed recording of `n` samples and one event, in memory.
    fn closed(n: u32) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut buf, &header()).expect("recorder");
        for i in 0..n {
            r.push(&sample(i)).expect("push");
        }
        let e = Event { t_secs: 0.1, kind: control_core::session::EventKind::Note { text: "n".into() } };
        r.finish(&[e], 3).expect("finish");
        buf.into_inner()
    }

    fn cached() -> &'static [u8] {
        static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        BYTES.get_or_init(|| closed(1000))
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        #[test]
        fn a_cut_file_never_panics_and_keeps_a_prefix(cut in 0usize..20_000) {
            let bytes = cached();
            let cut = cut.min(bytes.len());
            if let Ok(r) = read(&bytes[..cut]) {
                let all: Vec<Sample> = (0..1000).map(sample).collect();
                proptest::prop_assert!(r.session.samples.len() <= all.len());
                for (a, b) in r.session.samples.iter().zip(&all) {
                    proptest::prop_assert_eq!(a.t_secs.to_bits(), b.t_secs.to_bits());
                }
                if cut < bytes.len() {
                    proptest::prop_assert!(r.warning.is_some());
                }
            }
        }

        #[test]
        fn flipped_bits_never_panic(flips in proptest::collection::vec((0usize..20_000, 0u8..8), 1..8)) {
            let mut bytes = cached().to_vec();
            let n = bytes.len();
            for (at, bit) in flips {
                bytes[at % n] ^= 1 << bit;
            }
            let _ = read(&bytes);
        }
    }

    #[test]
    fn a_file_missing_only_its_closing_magic_keeps_everything_and_says_it_was_cut() {
        // Found by the cut proptest: the footer is intact, only the last 8 bytes are gone.
        let bytes = cached();
        let r = read(&bytes[..bytes.len() - mcap::MAGIC.len()]).expect("readable");
        assert_eq!(r.session.samples.len(), 1000);
        let warning = r.warning.expect("a warning");
        assert!(warning.contains("all 1000 samples") && warning.contains("cut off"), "{warning}");
    }

    #[test]
    fn foreign_and_early_cut_files_are_named_for_what_they_are() {
        let e = read(b"random bytes, not a session at all").expect_err("foreign");
        assert!(matches!(e, RecordingError::NotMcap(_)), "{e}");
        assert!(e.to_string().contains("MCAP magic"), "{e}");
        // Cut inside the manifest (the first record): cut off, not foreign.
        for cut in [9, 100, 2000] {
            let e = read(&cached()[..cut]).expect_err("cut in the manifest");
            assert!(matches!(e, RecordingError::CutBeforeManifest(_)), "{cut}: {e}");
            assert!(e.to_string().contains("cut off"), "{e}");
        }
    }

    #[test]
    #[ignore = "exhaustive: every bit of a 12 kB file flipped in turn (about 5 minutes); run with --ignored"]
    fn every_single_bit_flip_reads_without_an_abort() {
        let bytes = cached();
        for at in 0..bytes.len() {
            for bit in 0..8 {
                eprintln!("flip {at} {bit}");
                let mut b = bytes.to_vec();
                b[at] ^= 1 << bit;
                let _ = read(&b);
            }
        }
    }

    /// The fifth chunk of the cached file (every block ends its chunk): its start and length,
    /// bytes, and how many sample blocks the chunks before it hold.
    fn fifth_chunk() -> (usize, usize, usize) {
        let summary = mcap::read::Summary::read(cached()).expect("summary").expect("indexed");
        let mut chunks = summary.chunk_indexes.clone();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let samples_id = summary.channels.values().find(|ch| ch.topic == SAMPLES_TOPIC).expect("channel").id;
        let blocks_before = chunks[..4].iter().filter(|c| c.message_index_offsets.contains_key(&samples_id)).count();
        let c = &chunks[4];
        let offset = |v: u64| usize::try_from(v).expect("offset");
        (offset(c.chunk_start_offset), offset(c.chunk_length), blocks_before)
    }

    #[test]
    fn a_chunk_header_claiming_exabytes_is_damage_not_an_abort() {
        // Found by the bit-flip proptest in CI: a flipped high bit in a chunk's uncompressed
        // size made the mcap reader allocate 8.8 EB and abort the process.
        let (start, _, before) = fifth_chunk();
        let mut bytes = cached().to_vec();
        bytes[start + 9 + 16 + 7] = 0x7a;
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 100 * before);
        let warning = r.warning.expect("a warning");
        assert!(warning.contains("uncompressed") && warning.contains("damaged"), "{warning}");
        // A record length flipped past the end of the file: the records before it are kept.
        let mut bytes = cached().to_vec();
        bytes[start + 1 + 7] = 0x40;
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 100 * before);
        assert!(r.warning.is_some());
    }

    #[test]
    fn a_changed_manifest_is_caught_by_the_files_checksum() {
        // The pseudonym P-rt becomes P-rs: the manifest still parses, only the data section's
        // CRC (written by the MCAP writer, checked on every read) tells.
        let mut bytes = cached().to_vec();
        let at = bytes.windows(4).position(|w| w == b"P-rt").expect("the pseudonym is in the manifest");
        bytes[at + 3] = b's';
        assert_eq!(checksums(&bytes), Checksums { data: Some(false), summary: Some(true) });
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 1000, "nothing recorded is dropped");
        let warning = r.warning.expect("a warning");
        assert!(warning.contains("checksum") && warning.contains("configs"), "{warning}");
        assert_eq!(checksums(cached()), Checksums { data: Some(true), summary: Some(true) });
    }

    #[test]
    fn a_damaged_chunk_of_a_whole_file_keeps_the_chunks_before_it() {
        // Flip one byte in the middle of the fifth chunk.
        let (start, length, blocks_before) = fifth_chunk();
        let mut bytes = cached().to_vec();
        bytes[start + length / 2] ^= 0x01;
        assert!(blocks_before >= 3, "{blocks_before}");
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 100 * blocks_before);
        let warning = r.warning.expect("a warning");
        assert!(warning.contains(&format!("kept {} samples", 100 * blocks_before)), "{warning}");
        // And an index that changed is not trusted either: all samples, from the linear scan.
        let mut bytes = cached().to_vec();
        // Two bytes before the footer: the summary section's last record.
        let in_summary = bytes.len() - mcap::MAGIC.len() - 29 - 2;
        bytes[in_summary] ^= 0x01;
        assert_eq!(checksums(&bytes), Checksums { data: Some(true), summary: Some(false) });
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 1000);
        assert!(r.warning.expect("a warning").contains("index"));
    }

    #[test]
    fn a_whole_file_is_read_through_its_index_and_both_paths_agree() {
        let bytes = closed(777);
        let indexed = read_indexed(&bytes).expect("ok").expect("an index");
        let linear = read_linear(&bytes).expect("linear");
        assert_eq!(indexed.session, linear.session);
        assert_eq!(indexed.dropped_samples, Some(3));
        // The metrics summary: what the samples give, in the file itself.
        let dir = indexed.session.header.protocol.trajectory.movement_dir();
        let expected = control_core::session::metrics::segment_metrics(
            &indexed.session.samples,
            dir,
            indexed.session.header.dt_secs,
        );
        assert!(!expected.is_empty());
        // Computed by the recorder from the f64 samples; the file keeps most values as f32.
        let close = |a: &SegmentMetrics, b: &SegmentMetrics| {
            // (positions near 0.35 m as f32: 3e-8 m apart; errors are their differences)
            let near = |x: f64, y: f64| (x - y).abs() <= 1e-7 + 1e-5 * x.abs().max(y.abs());
            (a.stage, a.samples) == (b.stage, b.samples)
                && near(a.start_secs, b.start_secs)
                && near(a.duration_secs, b.duration_secs)
                && near(a.mean_distance_m, b.mean_distance_m)
                && near(a.mean_abs_error_movement_m, b.mean_abs_error_movement_m)
                && near(a.mean_abs_error_cross_m, b.mean_abs_error_cross_m)
                && near(a.mean_abs_force_movement_n, b.mean_abs_force_movement_n)
                && near(a.mean_abs_force_cross_n, b.mean_abs_force_cross_n)
        };
        for got in [&indexed.metrics, &linear.metrics] {
            let got = got.as_ref().expect("a metrics summary");
            assert_eq!(got.len(), expected.len());
            let bad = got.iter().zip(&expected).find(|(a, b)| !close(a, b));
            assert!(bad.is_none(), "{bad:?}");
        }
        assert!(indexed.warning.is_none() && linear.warning.is_none());
        // A cut file has no usable index: the linear scan takes over.
        assert!(read_indexed(&bytes[..bytes.len() - 10]).expect("ok").is_none());
    }

    #[test]
    fn another_format_version_is_refused_by_number() {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new().profile("tonus").create(&mut buf).expect("writer");
        let metadata = BTreeMap::from([("format_version".to_owned(), "9".to_owned())]);
        w.write_metadata(&mcap::records::Metadata { name: MANIFEST.into(), metadata }).expect("metadata");
        w.finish().expect("finish");
        drop(w);
        let e = read(&buf.into_inner()).expect_err("version 9");
        assert!(matches!(&e, RecordingError::WrongVersion { found } if found == "9"), "{e}");
        assert!(e.to_string().contains("version 9") && e.to_string().contains("reads version 2"), "{e}");
    }

    #[test]
    fn a_file_round_trips_header_samples_events_and_the_dropped_count() {
        let bytes = closed(250);
        let back = read(&bytes).expect("read");
        assert!(back.warning.is_none(), "{:?}", back.warning);
        assert_eq!(back.dropped_samples, Some(3));
        assert_eq!(back.session.header, header());
        assert_eq!(back.session.samples.len(), 250);
        assert_eq!(back.session.samples[249].t_secs.to_bits(), sample(249).t_secs.to_bits());
        assert_eq!(back.session.events.len(), 1);
    }
}
