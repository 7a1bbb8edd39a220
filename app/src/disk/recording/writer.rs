//! The writer: a session recorded as it runs, block by block, each block its own chunk so
//! that a cut file keeps everything before the cut; synced to disk at least once a second.

use super::codec::encode_block;
use super::{
    BLOCK_SAMPLES, EVENTS_TOPIC, FLUSH_EVERY, FORMAT_VERSION, MANIFEST, MANIFEST_COPY, SAMPLES_ENCODING, SAMPLES_TOPIC,
};
use super::{SUMMARY, SYNC_EVERY};
use crate::disk::output::DiskFile;
use anyhow::{Context, Result};
use control_core::session::metrics::SegmentTracker;
use control_core::session::{Event, Sample, SessionHeader};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::Instant;

/// The sample schema's data. Every session file holds these bytes, so they stay as written,
/// though the module doc they point to is now in `app/src/disk/recording/mod.rs`.
const SCHEMA_TEXT: &[u8] = b"see the module doc of app/src/disk/recording/mod.rs";

/// A file that syncs itself to disk when flushed, at most once per [`SYNC_EVERY`].
pub struct SyncingFile {
    inner: BufWriter<DiskFile>,
    last_sync: Instant,
}

impl SyncingFile {
    fn new(file: File) -> Self {
        Self { inner: BufWriter::with_capacity(1 << 16, DiskFile::new(file)), last_sync: Instant::now() }
    }
}

impl Write for SyncingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.last_sync.elapsed() >= SYNC_EVERY {
            self.inner.get_ref().file().sync_data()?;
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
    /// Samples in chunks written and flushed: what a failed write leaves readable.
    kept: u64,
    last_flush: Instant,
    /// The metrics summary, kept up to date as samples come.
    metrics: SegmentTracker,
}

#[allow(clippy::needless_pass_by_value)] // the shape `map_err` wants
fn mcap_err(e: mcap::McapError) -> anyhow::Error {
    match e {
        // The OS's own reason ("No space left on device"), not mcap's "I/O error from writing".
        mcap::McapError::Io(io) => anyhow::Error::from(io),
        e => anyhow::anyhow!("{e}"),
    }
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
        // The manifest twice: a damaged first one leaves its copy, so the samples stay readable.
        let copy = mcap::records::Metadata { name: MANIFEST_COPY.into(), metadata: metadata.clone() };
        mcap.write_metadata(&mcap::records::Metadata { name: MANIFEST.into(), metadata }).map_err(mcap_err)?;
        mcap.write_metadata(&copy).map_err(mcap_err)?;
        let schema = mcap.add_schema("tonus.SampleBlock", SAMPLES_ENCODING, SCHEMA_TEXT).map_err(mcap_err)?;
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
            kept: 0,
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
        self.kept = self.samples;
        Ok(())
    }

    /// Samples recorded so far.
    #[must_use]
    pub const fn samples(&self) -> u64 {
        self.samples
    }

    /// Samples in chunks on disk: after a failed write, those the file keeps.
    #[must_use]
    pub const fn samples_kept(&self) -> u64 {
        self.kept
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
/// When the file cannot be created or written (a file that could not take its manifest is
/// removed: nothing in it could be read), or another process is writing it (its file is left
/// alone).
pub fn create(path: &Path, header: &SessionHeader) -> Result<Recorder<SyncingFile>> {
    // Locked while it is written: a second writer of this path is refused meanwhile.
    let file = crate::disk::output::lock_session_file(path)?;
    // From here the file is ours (locked and emptied).
    Recorder::new(SyncingFile::new(file), header).map_err(|e| {
        let _ = std::fs::remove_file(path);
        e.context(format!("cannot write {}", path.display()))
    })
}
