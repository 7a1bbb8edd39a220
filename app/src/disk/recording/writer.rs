//! The writer (format 3): one protobuf message per tick, the chunk closed every 100 ticks (or
//! 100 ms), so that a cut file keeps everything before the cut; synced to disk at least once a
//! second. Nothing is rewritten: the writer never seeks.

use super::layout::{
    CHUNK_SAMPLES, EVENT_SCHEMA, EVENTS_TOPIC, FLUSH_EVERY, FORMAT_VERSION, LOG_TOPIC, MANIFEST, MANIFEST_COPY,
    SAMPLE_TOPIC, SCENE_TOPIC, SUMMARY, SYNC_EVERY,
};
use super::message::{DESCRIPTOR_SET, SCHEMA_NAME, encode};
use super::scene::SceneMaker;
use crate::disk::output::DiskFile;
use anyhow::{Context, Result};
use control_core::session::metrics::SegmentTracker;
use control_core::session::{Event, EventKind, Sample, SessionHeader};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::Instant;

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
    sample_channel: u16,
    events_channel: u16,
    log_channel: u16,
    scene_channel: u16,
    scene: SceneMaker,
    bytes: Vec<u8>,
    /// Sequence numbers of the events and the scene (the samples' is their count).
    event_seq: u32,
    scene_seq: u32,
    samples: u64,
    /// Samples in the chunk being written.
    in_chunk: usize,
    /// Samples in chunks written and flushed: what a failed write leaves readable.
    kept: u64,
    last_flush: Instant,
    /// The metrics summary, kept up to date as samples come.
    metrics: SegmentTracker,
}

/// A message header: `log_time` and `publish_time` the time `t_secs`, to the nearest ns.
fn header_at(channel_id: u16, sequence: u32, t_secs: f64) -> mcap::records::MessageHeader {
    let t = super::message::nanos(t_secs);
    mcap::records::MessageHeader { channel_id, sequence, log_time: t, publish_time: t }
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
            // Level 3 takes 6 % off the file against level 1 (85 against 90 bytes a tick: level
            // 1 would miss the 90-byte target), for about a third more of the recorder
            // thread's time (zstd is most of it).
            .compression_level(3)
            .chunk_size(None)
            .disable_seeking(true);
        let mut mcap = opts.create(w).map_err(mcap_err)?;
        let manifest_ron = super::manifest::to_ron(header).context("cannot write the manifest")?;
        let metadata = BTreeMap::from([
            ("format_version".to_owned(), FORMAT_VERSION.to_string()),
            ("software_version".to_owned(), env!("CARGO_PKG_VERSION").to_owned()),
            ("manifest_ron".to_owned(), manifest_ron),
        ]);
        // The manifest twice: a damaged first one leaves its copy, so the samples stay readable.
        let copy = mcap::records::Metadata { name: MANIFEST_COPY.into(), metadata: metadata.clone() };
        mcap.write_metadata(&mcap::records::Metadata { name: MANIFEST.into(), metadata }).map_err(mcap_err)?;
        mcap.write_metadata(&copy).map_err(mcap_err)?;
        // Channel ids 1 (samples) and 2 (events): the recovery scan falls back on them when the
        // chunk that declares the channels is lost.
        let none = BTreeMap::new();
        let schema = mcap.add_schema(SCHEMA_NAME, "protobuf", DESCRIPTOR_SET).map_err(mcap_err)?;
        let sample_channel = mcap.add_channel(schema, SAMPLE_TOPIC, "protobuf", &none).map_err(mcap_err)?;
        let schema = mcap.add_schema("tonus.Event", "jsonschema", EVENT_SCHEMA.as_bytes()).map_err(mcap_err)?;
        let events_channel = mcap.add_channel(schema, EVENTS_TOPIC, "json", &none).map_err(mcap_err)?;
        let channel = |mcap: &mut mcap::Writer<W>, topic: &str, schema: Option<foxglove::Schema>| {
            let schema = schema.context("a Foxglove schema")?;
            let id = mcap.add_schema(&schema.name, &schema.encoding, &schema.data).map_err(mcap_err)?;
            mcap.add_channel(id, topic, "protobuf", &BTreeMap::new()).map_err(mcap_err)
        };
        let log_channel = channel(&mut mcap, LOG_TOPIC, <foxglove::messages::Log as foxglove::Encode>::get_schema())?;
        let scene_channel =
            channel(&mut mcap, SCENE_TOPIC, <foxglove::messages::SceneUpdate as foxglove::Encode>::get_schema())?;
        debug_assert_eq!((sample_channel, events_channel), (1, 2));
        mcap.flush().map_err(mcap_err)?;
        Ok(Self {
            mcap,
            sample_channel,
            events_channel,
            log_channel,
            scene_channel,
            scene: SceneMaker::new(header),
            bytes: Vec::with_capacity(4096),
            event_seq: 0,
            scene_seq: 0,
            samples: 0,
            in_chunk: 0,
            kept: 0,
            last_flush: Instant::now(),
            metrics: SegmentTracker::new(header.protocol.trajectory.movement_dir(), header.dt_secs)
                .converged_within(header.protocol.force_training.converged_error_m),
        })
    }

    /// Adds a sample (and, 50 times a second, the 3D scene); a chunk of
    /// [`CHUNK_SAMPLES`] (or one older than [`FLUSH_EVERY`]) goes to disk.
    ///
    /// # Errors
    /// When writing fails.
    pub fn push(&mut self, s: &Sample) -> Result<()> {
        encode(s, &mut self.bytes);
        // The samples' sequence numbers count them from 1: a missing chunk is a jump.
        let seq = (self.samples + 1) as u32;
        self.mcap
            .write_to_known_channel(&header_at(self.sample_channel, seq, s.t_secs), &self.bytes)
            .map_err(mcap_err)?;
        if self.scene.due(self.samples) {
            self.bytes.clear();
            let _ = prost::Message::encode(&self.scene.scene(s), &mut self.bytes);
            self.scene_seq += 1;
            let h = header_at(self.scene_channel, self.scene_seq, s.t_secs);
            self.mcap.write_to_known_channel(&h, &self.bytes).map_err(mcap_err)?;
        }
        self.samples += 1;
        self.in_chunk += 1;
        self.metrics.push(s);
        if self.in_chunk >= CHUNK_SAMPLES || self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    /// Records an event now: as JSON on `/tonus/events`, and as a line of Foxglove's log.
    ///
    /// # Errors
    /// When writing fails.
    pub fn event(&mut self, e: &Event) -> Result<()> {
        let data = serde_json::to_vec(e).context("cannot encode an event")?;
        self.event_seq += 1;
        let h = header_at(self.events_channel, self.event_seq, e.t_secs);
        self.mcap.write_to_known_channel(&h, &data).map_err(mcap_err)?;
        self.bytes.clear();
        let _ = prost::Message::encode(&log_line(e), &mut self.bytes);
        let h = header_at(self.log_channel, self.event_seq, e.t_secs);
        self.mcap.write_to_known_channel(&h, &self.bytes).map_err(mcap_err)
    }

    /// Ends the chunk being written (it is then on disk).
    ///
    /// # Errors
    /// When writing fails.
    pub fn flush(&mut self) -> Result<()> {
        self.mcap.flush().map_err(mcap_err)?;
        self.last_flush = Instant::now();
        self.kept = self.samples;
        self.in_chunk = 0;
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
    pub fn finish(self, events: &[Event], dropped_samples: u64) -> Result<()> {
        self.finish_counted(events, dropped_samples, 0)
    }

    /// [`Recorder::finish`] with the loop events the control loop dropped too (`dropped_events`
    /// in the summary).
    ///
    /// # Errors
    /// When writing fails.
    pub fn finish_counted(mut self, events: &[Event], dropped_samples: u64, dropped_events: u64) -> Result<()> {
        self.flush()?;
        for e in events {
            self.event(e)?;
        }
        let metrics_ron = ron::to_string(&self.metrics.segments()).context("cannot write the metrics summary")?;
        let metadata = BTreeMap::from([
            ("samples".to_owned(), self.samples.to_string()),
            ("dropped_samples".to_owned(), dropped_samples.to_string()),
            ("dropped_events".to_owned(), dropped_events.to_string()),
            ("metrics_ron".to_owned(), metrics_ron),
        ]);
        self.mcap.write_metadata(&mcap::records::Metadata { name: SUMMARY.into(), metadata }).map_err(mcap_err)?;
        self.mcap.finish().map_err(mcap_err)?;
        let mut w = self.mcap.into_inner();
        w.flush()?;
        Ok(())
    }
}

/// An event as a line of Foxglove's Log panel: a trip is an error, the rest information.
fn log_line(e: &Event) -> foxglove::messages::Log {
    use foxglove::messages::log::Level;
    let (level, message) = match &e.kind {
        EventKind::Started => (Level::Info, "session started".to_owned()),
        EventKind::StageChange { from, to, movement_n_per_m, cross_n_per_m, ramp_secs } => (
            Level::Info,
            format!(
                "stage {from} → {to}: {movement_n_per_m:.0} N/m along the path, {cross_n_per_m:.0} N/m across, ramp {ramp_secs:.1} s"
            ),
        ),
        EventKind::ParameterEdit { name, value } => (Level::Info, format!("{name} = {value}")),
        EventKind::Trip { cause, detail } => (Level::Error, format!("safety trip {cause}: {detail}")),
        EventKind::Note { text } => (Level::Info, format!("note: {text}")),
        EventKind::Ended { reason } => (Level::Info, format!("session ended: {reason}")),
        EventKind::ApproachStarted { stage, from_m, to_m, duration_secs } => (
            Level::Info,
            format!(
                "approach to the {stage} path: ({:.3}, {:.3}) → ({:.3}, {:.3}) m in {duration_secs:.2} s",
                from_m[0], from_m[1], to_m[0], to_m[1]
            ),
        ),
        EventKind::ApproachEnded { stage, at_m, elapsed_secs, completed } => (
            Level::Info,
            format!(
                "approach to the {stage} path {} at ({:.3}, {:.3}) m after {elapsed_secs:.2} s",
                if *completed { "ended" } else { "cut short" },
                at_m[0],
                at_m[1]
            ),
        ),
        EventKind::Assessment { posture_m, stiffness_n_per_m: k, r_squared, .. } => (
            Level::Info,
            format!(
                "impedance assessment at ({:.3}, {:.3}) m: K [[{:.0}, {:.0}], [{:.0}, {:.0}]] N/m, R² {r_squared:.3}",
                posture_m[0], posture_m[1], k[0][0], k[0][1], k[1][0], k[1][1]
            ),
        ),
    };
    foxglove::messages::Log {
        timestamp: Some(super::scene::timestamp(e.t_secs)),
        level: level.into(),
        message,
        name: "tonus".into(),
        file: String::new(),
        line: 0,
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
