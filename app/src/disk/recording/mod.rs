//! The Tonus session file, format version 2: an MCAP file (<https://mcap.dev>), so the `mcap`
//! tools, the Python reader and Foxglove open it too.
//!
//! Layout (everything little-endian):
//! - MCAP profile `tonus`, library `tonus <version>`.
//! - First record after the header: metadata `tonus.manifest` with the keys `format_version`
//!   (`"2"`), `software_version`, and `manifest_ron` (the session header in RON: pseudonym,
//!   device, robot config, protocol, virtual patient, seed, initial stage, duration, period);
//!   then the same metadata again as `tonus.manifest.copy`, so that a damaged manifest leaves
//!   the recording readable (older files of format 2 have no copy).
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
//!
//! The code: `writer` records, `codec` encodes the sample blocks, `reader` reads a whole file
//! through its index and `linear` recovers a cut or damaged one.

mod codec;
mod linear;
mod reader;
mod writer;

pub use codec::{decode_block, encode_block};
pub use reader::{looks_like_mcap, read};
pub use writer::{Recorder, SyncingFile, create};

use control_core::session::metrics::SegmentMetrics;
use control_core::session::{Session, SessionHeader};
use std::collections::BTreeMap;
use std::time::Duration;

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
/// The manifest's copy, written right after it (files since 2026-12-15; older ones have none).
const MANIFEST_COPY: &str = "tonus.manifest.copy";
const SUMMARY: &str = "tonus.summary";
const F32_COLUMNS: usize = control_core::session::SAMPLE_VALUES;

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
    /// Time ranges lost to damage inside the file, s (from the last sample before the damage
    /// to the first after it; to the session's end when nothing came after).
    pub gaps: Vec<(f64, f64)>,
}

/// The `samples`-independent parts of the `tonus.summary` record.
fn summary_of(m: &BTreeMap<String, String>) -> (Option<u64>, Option<Vec<SegmentMetrics>>) {
    (m.get("dropped_samples").and_then(|v| v.parse().ok()), m.get("metrics_ron").and_then(|v| ron::from_str(v).ok()))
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
    use super::linear::read_linear;
    use super::reader::{Checksums, checksums, read_indexed};
    use super::*;
    use control_core::control::stage::Stage;
    use control_core::model::kinematics::JointAngles;
    use control_core::model::math::Vec2;
    use control_core::session::{Event, SafetyState, Sample};

    /// Sample `i` of a made-up session: every field varies, stages and trips included.
    pub(super) fn sample(i: u32) -> Sample {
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
    #[ignore = "exhaustive: every bit of a 1000-sample file flipped in turn (about 6 minutes); run with --ignored"]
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
        // The chunk is skipped; every one before and after it is kept.
        assert_eq!(r.session.samples.len(), 1000 - 100, "{:?}", r.warning);
        assert_eq!(r.gaps.len(), 1, "{:?}", r.gaps);
        let warning = r.warning.expect("a warning");
        assert!(warning.contains("uncompressed") && warning.contains("damaged"), "{warning}");
        // A record length flipped past the end of the file: the chunks after it are found again.
        let mut bytes = cached().to_vec();
        bytes[start + 1 + 7] = 0x40;
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 1000 - 100, "{:?}", r.warning);
        assert!(r.warning.is_some());
        let _ = before;
    }

    #[test]
    fn a_damaged_manifest_leaves_its_copy_and_every_sample() {
        let bytes = cached();
        let copy = bytes.windows(MANIFEST_COPY.len()).position(|w| w == MANIFEST_COPY.as_bytes()).expect("a copy");
        let first = bytes.windows(MANIFEST.len()).position(|w| w == MANIFEST.as_bytes()).expect("a manifest");
        assert!(first < copy, "the manifest comes first");
        // The header record, the manifest's record length, its name, and inside its RON.
        for at in [12, 20, first - 13 + 1, first - 13 + 5, first + 3, usize::midpoint(first, copy), copy - 40] {
            let mut b = bytes.to_vec();
            b[at] ^= 0x5a;
            let r = read(&b).unwrap_or_else(|e| panic!("flip at {at}: {e}"));
            assert_eq!(r.session.samples.len(), 1000, "flip at {at}: {:?}", r.warning);
            assert_eq!(r.session.header, header(), "flip at {at}");
            let warning = r.warning.unwrap_or_else(|| panic!("flip at {at}: no warning"));
            assert!(warning.contains("checksum") || warning.contains("its copy was read"), "flip at {at}: {warning}");
        }
        // A damaged record length: only the copy could be read.
        let mut b = bytes.to_vec();
        b[first - 13 + 1] ^= 0x5a;
        assert!(read(&b).expect("readable").warning.expect("warning").contains("its copy was read"));
    }

    #[test]
    fn chunks_repeated_missing_or_out_of_place_are_named_not_read_as_whole() {
        let (start, length, _) = fifth_chunk();
        let bytes = cached();
        let chunk = &bytes[start..start + length];
        // Repeated: the copy is dropped, every sample once, in order.
        let mut dup = bytes[..start + length].to_vec();
        dup.extend_from_slice(chunk);
        dup.extend_from_slice(&bytes[start + length..]);
        let r = read(&dup).expect("readable");
        assert_eq!(r.session.samples.len(), 1000);
        assert!(r.session.samples.windows(2).all(|w| w[0].t_secs < w[1].t_secs));
        assert!(r.warning.expect("warning").contains("out of time order dropped"));
        // Missing: a gap where its 100 ticks were.
        let mut del = bytes[..start].to_vec();
        del.extend_from_slice(&bytes[start + length..]);
        let r = read(&del).expect("readable");
        assert_eq!(r.session.samples.len(), 900);
        assert_eq!(r.gaps.len(), 1, "{:?}", r.gaps);
        let (from, to) = r.gaps[0];
        assert!((to - from - 0.101).abs() < 1e-6, "{:?}", r.gaps);
        // The first chunk, which declares the channels, damaged: the samples after it are read.
        let summary = mcap::read::Summary::read(bytes).expect("summary").expect("indexed");
        let first = summary.chunk_indexes.iter().map(|c| c.chunk_start_offset).min().expect("chunks");
        let mut b = bytes.to_vec();
        let at = usize::try_from(first).expect("offset") + 60;
        b[at] ^= 0xff;
        let r = read(&b).expect("readable");
        assert!(r.session.samples.len() >= 900, "{} samples, {:?}", r.session.samples.len(), r.warning);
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
    fn a_damaged_chunk_of_a_whole_file_keeps_every_chunk_before_and_after_it() {
        // Flip one byte in the middle of the fifth chunk: its block of 100 samples is lost, the
        // blocks before and after it are kept, and the gap is the time between them.
        let (start, length, blocks_before) = fifth_chunk();
        let mut bytes = cached().to_vec();
        bytes[start + length / 2] ^= 0x01;
        assert!(blocks_before >= 3, "{blocks_before}");
        let r = read(&bytes).expect("readable");
        let all: Vec<Sample> = (0..1000).map(sample).collect();
        let lost = 100 * blocks_before..100 * (blocks_before + 1);
        let expected: Vec<u64> =
            all.iter().enumerate().filter(|(i, _)| !lost.contains(i)).map(|(_, s)| s.t_secs.to_bits()).collect();
        let got: Vec<u64> = r.session.samples.iter().map(|s| s.t_secs.to_bits()).collect();
        assert_eq!(got, expected);
        assert_eq!(r.gaps, vec![(all[lost.start - 1].t_secs, all[lost.end].t_secs)]);
        let warning = r.warning.expect("a warning");
        assert!(warning.contains("a damaged part skipped, the chunks after kept"), "{warning}");
        assert_eq!(r.session.events.len(), 1, "the event after the damage is kept too");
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
