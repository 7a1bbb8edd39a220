//! The Tonus session file, format version 3: an MCAP file (<https://mcap.dev>) whose every
//! tick is one protobuf message with its schema in the file, so the `mcap` tools, the Python
//! reader (with `mcap-protobuf-support`) and Foxglove open it and decode every field without
//! Tonus code. Files of format 2 are still read (by every command).
//!
//! Layout of format 3 (everything little-endian):
//! - MCAP profile `tonus`, library `tonus <version>`.
//! - First record after the header: metadata `tonus.manifest` with the keys `format_version`
//!   (`"3"`), `software_version`, and `manifest_ron` (the [`manifest::Manifest`] in RON:
//!   pseudonym, device, robot config, protocol, virtual patient, seed, initial stage, duration,
//!   period, start time, faults); then the same metadata again as `tonus.manifest.copy`, so that
//!   a damaged manifest leaves the recording readable.
//! - Channel 1, `/tonus/sample`: schema `tonus.Sample` (encoding `protobuf`, the
//!   `FileDescriptorSet` of `app/proto/tonus/sample.proto`), one message per tick, `log_time` =
//!   `publish_time` = the sample's time (ns since the start, to the nearest: the time is not
//!   repeated in the message), `sequence` = the sample's number from 1 (a missing chunk is a
//!   jump). Fields named with their unit: `stage` and `safety` as enums, then target, command,
//!   tip, tip velocity, joint angles, force, the six pressures and α per axis as float32 — the
//!   CSV export's columns, by the same names.
//! - Channel 2, `/tonus/events`: schema `tonus.Event` (encoding `jsonschema`), one JSON message
//!   per event (`{"t_secs": …, "kind": {…}}`): stage changes with their parameters, parameter
//!   edits, trips, notes, start and end.
//! - `/tonus/log`: each event again as a `foxglove.Log` line (Foxglove's Log panel).
//! - `/tonus/scene`: 50 times a second a `foxglove.SceneUpdate` for Foxglove's 3D panel (see
//!   [`scene`]).
//! - Chunks are zstd-compressed and closed every [`CHUNK_SAMPLES`] ticks or [`FLUSH_EVERY`],
//!   whichever comes first, so a file cut anywhere keeps every whole chunk before the cut;
//!   synced every [`SYNC_EVERY`]. Nothing is ever rewritten: the writer does not seek. Each
//!   chunk is followed by its message indexes.
//! - At the end: metadata `tonus.summary` (`samples`, `dropped_samples`, `dropped_events`, and `metrics_ron`: the
//!   per-stage-segment metrics of SPEC §3.6 as a RON list of `SegmentMetrics` — stage, start,
//!   duration, mean distance, mean absolute errors and forces along and across, samples; tripped
//!   samples left out), then the MCAP summary section (schemas, channels, chunk and metadata
//!   indexes, statistics) and footer.
//!
//! Format 2 differs only in the samples: channel 1 is `/tonus/samples` (schema
//! `tonus.SampleBlock`, encoding `tonus-columns-v1`), one message per block of up to 100 ticks
//! in Tonus's own column codec ([`codec`]), with a single α; events on channel 2 without a
//! schema; no log or scene.
//!
//! The code: `writer` records, `message` is the sample message, `scene` the 3D view,
//! `manifest` the manifest's types, `codec` decodes format 2's blocks, `reader` reads a whole
//! file through its index and `linear` recovers a cut or damaged one.

mod bytes;
mod chunk;
mod codec;
mod guard;
mod layout;
mod linear;
pub mod manifest;
pub mod message;
mod reader;
mod recovered;
pub mod scene;
pub mod source;
mod writer;

pub use layout::{CHUNK_SAMPLES, FLUSH_EVERY, FORMAT_VERSION, READS, SYNC_EVERY};
pub use reader::{looks_like_mcap, read};
pub use recovered::{RecordingError, Recovered};
pub use writer::{Recorder, SyncingFile, create};

#[cfg(test)]
mod tests {
    use super::bytes::{u32_at, u64_at};
    use super::layout::{EVENT_SCHEMA, MANIFEST, MANIFEST_COPY, SAMPLE_TOPIC};
    use super::linear::read_linear;
    use super::reader::{Checksums, checksums, read_indexed};
    use super::*;
    use control_core::model::kinematics::JointAngles;
    use control_core::model::math::Vec2;
    use control_core::model::stage::Stage;
    use control_core::session::SessionHeader;
    use control_core::session::metrics::SegmentMetrics;
    use control_core::session::{Event, EventKind, SafetyState, Sample};
    use std::collections::BTreeMap;

    /// Sample `i` of a made-up session: every field varies, stages and trips included.
    pub(super) fn sample(i: u32) -> Sample {
        // A time the file keeps exactly: a whole number of ns.
        let t = super::message::secs(super::message::nanos(f64::from(i) * 0.001));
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
            alpha: Vec2::new(0.25, 0.75),
            force_reference_n: Vec2::new(-2.5, 0.125 * f64::from(i % 5)),
            desired_force_n: Vec2::new(30.0, -0.5),
        }
    }

    pub(super) fn header() -> SessionHeader {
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
    pub(super) fn closed(n: u32) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut buf, &header()).expect("recorder");
        for i in 0..n {
            r.push(&sample(i)).expect("push");
        }
        let e = Event { t_secs: 0.1, kind: control_core::session::EventKind::Note { text: "n".into() } };
        r.finish(&[e], 3).expect("finish");
        buf.into_inner()
    }

    /// The format-2 fixture: the example session as Tonus wrote it before format 3.
    fn format_2() -> &'static [u8] {
        include_bytes!("../../../../tests/fixtures/format2-P-014.session")
    }

    #[test]
    fn the_format_2_fixture_reads_whole_through_its_index_and_by_the_scan_alike() {
        let indexed = read_indexed(format_2()).expect("an index");
        let linear = read_linear(format_2()).expect("linear");
        assert_eq!(indexed.session, linear.session);
        assert_eq!((indexed.session.header.format_version, indexed.session.samples.len()), (2, 6000));
        assert!(indexed.warning.is_none() && linear.warning.is_none());
        // Format 2's single α reads into both axes.
        assert!(indexed.session.samples.iter().all(|s| s.alpha.x.to_bits() == s.alpha.y.to_bits()));
        assert_eq!(indexed.session.header.patient_pseudonym, "P-014");
    }

    #[test]
    fn the_first_format_3_file_still_reads() {
        // Kept as written on the day format 3 came (the example session then): whatever the
        // internal configs gain later, this file must read, through both paths alike.
        let bytes: &[u8] = include_bytes!("../../../../tests/fixtures/format3-P-014.session");
        let indexed = read_indexed(bytes).expect("an index");
        assert_eq!(indexed.session, read_linear(bytes).expect("linear").session);
        let h = &indexed.session.header;
        assert_eq!((h.format_version, h.patient_pseudonym.as_str(), h.seed), (3, "P-014", 14));
        assert_eq!((indexed.session.samples.len(), indexed.warning), (6000, None));
        assert!(indexed.session.events.iter().any(|e| matches!(e.kind, EventKind::StageChange { .. })));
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
        fn a_format_2_file_cut_or_flipped_never_panics_and_keeps_a_prefix(
            cut in 0usize..210_000,
            flips in proptest::collection::vec((0usize..210_000, 0u8..8), 0..4),
        ) {
            let whole = format_2();
            let mut bytes = whole[..cut.min(whole.len())].to_vec();
            let n = bytes.len();
            if n > 0 {
                for (at, bit) in &flips {
                    bytes[at % n] ^= 1 << bit;
                }
            }
            if let Ok(r) = read(&bytes) {
                proptest::prop_assert!(r.session.samples.len() <= 6000);
                if flips.is_empty() && cut < whole.len() {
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
                crate::errln!("flip {at} {bit}");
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
        let samples_id = summary.channels.values().find(|ch| ch.topic == SAMPLE_TOPIC).expect("channel").id;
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
        // A damaged record length that cuts the manifest short (its second byte halved: the
        // manifest is some 6 kB, so this takes kilobytes off): only the copy could be read. (A
        // flip that lengthens it instead reads the manifest whole, with the checksum warning —
        // the loop above.)
        let mut b = bytes.to_vec();
        b[first - 13 + 1] /= 2;
        assert!(b[first - 13 + 1] < bytes[first - 13 + 1], "the manifest's length must shrink");
        let w = read(&b).expect("readable").warning.expect("warning");
        assert!(w.contains("its copy was read"), "{w}");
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
        let indexed = read_indexed(&bytes).expect("an index");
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
        assert!(read_indexed(&bytes[..bytes.len() - 10]).is_none());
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
        assert!(e.to_string().contains("version 9") && e.to_string().contains("reads versions 2 and 3"), "{e}");
    }

    /// A file written with the mcap crate directly: Tonus's manifest, then `n` sample messages
    /// (channel 1), message `i` with the sequence number `seq(i)`, the time of `sample(time(i))`
    /// and the bytes `message(i)`; closed, in one chunk, with its CRCs.
    fn handmade(
        n: u32,
        seq: impl Fn(u32) -> u32,
        time: impl Fn(u32) -> u32,
        message: impl Fn(u32) -> Vec<u8>,
    ) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new().profile("tonus").create(&mut buf).expect("writer");
        let metadata = BTreeMap::from([
            ("format_version".to_owned(), "3".to_owned()),
            ("manifest_ron".to_owned(), manifest::to_ron(&header()).expect("ron")),
        ]);
        w.write_metadata(&mcap::records::Metadata { name: MANIFEST.into(), metadata }).expect("metadata");
        let schema = w.add_schema(message::SCHEMA_NAME, "protobuf", message::DESCRIPTOR_SET).expect("schema");
        let channel = w.add_channel(schema, SAMPLE_TOPIC, "protobuf", &BTreeMap::new()).expect("channel");
        for i in 0..n {
            let t = message::nanos(sample(time(i)).t_secs);
            let h =
                mcap::records::MessageHeader { channel_id: channel, sequence: seq(i), log_time: t, publish_time: t };
            w.write_to_known_channel(&h, &message(i)).expect("message");
        }
        w.finish().expect("finish");
        drop(w);
        buf.into_inner()
    }

    fn encoded(i: u32) -> Vec<u8> {
        let mut b = Vec::new();
        message::encode(&sample(i), &mut b);
        b
    }

    #[test]
    fn a_message_this_tonus_cannot_decode_is_skipped_alone_and_named() {
        // Found by the review: one sample with an unknown stage (a newer Tonus's) lost every
        // sample after it in its chunk (a whole 1 MB chunk of another writer).
        let bytes = handmade(
            1000,
            |i| i + 1,
            |i| i,
            |i| {
                if i == 300 {
                    let mut m = message::message(&sample(i));
                    m.stage = 9;
                    prost::Message::encode_to_vec(&m)
                } else {
                    encoded(i)
                }
            },
        );
        let r = read(&bytes).expect("readable");
        assert_eq!(r.session.samples.len(), 999, "{:?}", r.warning);
        let warning = r.warning.expect("a warning");
        assert!(
            warning.contains("1 message(s) could not be decoded") && warning.contains("unknown stage 9"),
            "{warning}"
        );
    }

    #[test]
    fn samples_out_of_order_or_unnumbered_in_a_whole_file() {
        // Whole files with their CRCs, but a sample back in time: the index path leaves it to
        // the scan, which drops it and says so.
        let back = handmade(200, |i| i + 1, |i| if i == 150 { 100 } else { i }, encoded);
        let r = read(&back).expect("readable");
        assert_eq!(r.session.samples.len(), 199);
        assert!(r.session.samples.windows(2).all(|w| w[0].t_secs < w[1].t_secs));
        assert!(r.warning.is_some_and(|w| w.contains("out of time order")));
        // Sequence 0 on every sample (MCAP's "not numbered", another writer's default) is no
        // damage: every sample, no gap.
        let none = handmade(200, |_| 0, |i| i, encoded);
        let r = read(&none).expect("readable");
        assert_eq!((r.session.samples.len(), r.gaps.len()), (200, 0), "{:?}", r.warning);
    }

    #[test]
    fn two_files_joined_are_read_as_the_first_and_the_rest_named() {
        // Found by the review: a cut file with another patient's appended was read as one
        // session, the second's samples under the first's manifest.
        let bytes = cached();
        let mut joined = bytes.to_vec();
        joined.extend_from_slice(bytes);
        let r = read(&joined).expect("readable");
        assert_eq!((r.session.samples.len(), r.gaps.len()), (1000, 0), "{:?}", r.warning);
        assert!(r.warning.expect("a warning").contains("another MCAP file (files joined?) follows"));
        // The second file's samples come later (2.0–2.7 s): none of them may be taken.
        let mut spliced = bytes[..bytes.len() / 2].to_vec();
        spliced.extend_from_slice(&handmade(700, |i| i + 1, |i| i + 2000, |i| encoded(i + 2000)));
        let r = read(&spliced).expect("readable");
        assert!(r.session.samples.iter().all(|s| s.t_secs < 1.0), "{:?}", r.warning);
        let w = r.warning.expect("a warning");
        assert!(w.contains("another MCAP file begins"), "{w}");
    }

    #[test]
    fn the_event_schema_is_json_and_names_every_kind_of_event() {
        let schema: serde_json::Value = serde_json::from_str(EVENT_SCHEMA).expect("JSON");
        let kinds = &schema["properties"]["kind"]["properties"];
        let stage = control_core::Stage::Passive;
        let all = [
            EventKind::StageChange {
                from: stage,
                to: stage,
                movement_n_per_m: 1.0,
                cross_n_per_m: 1.0,
                ramp_secs: 1.0,
            },
            EventKind::ParameterEdit { name: "x".into(), value: 1.0 },
            EventKind::Trip { cause: "c".into(), detail: "d".into() },
            EventKind::Note { text: "n".into() },
            EventKind::Ended { reason: "r".into() },
        ];
        for kind in all {
            let json = serde_json::to_value(&Event { t_secs: 1.0, kind }).expect("json");
            let (name, fields) = json["kind"].as_object().and_then(|o| o.iter().next()).expect("one key");
            let described = kinds[name]["properties"].as_object().unwrap_or_else(|| panic!("{name} described"));
            for field in fields.as_object().expect("fields").keys() {
                assert!(described.contains_key(field), "{name}.{field}");
            }
        }
        let started = serde_json::to_value(&Event { t_secs: 0.0, kind: EventKind::Started }).expect("json");
        assert_eq!(started["kind"], "Started", "as the schema's description says");
    }

    /// A chunk record: `compression`, the uncompressed size and CRC it claims, and its data.
    pub(super) fn chunk_record(compression: &str, uncompressed_size: u64, crc: u32, data: &[u8]) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&0_u64.to_le_bytes());
        body.extend_from_slice(&0_u64.to_le_bytes());
        body.extend_from_slice(&uncompressed_size.to_le_bytes());
        body.extend_from_slice(&crc.to_le_bytes());
        body.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        body.extend_from_slice(compression.as_bytes());
        body.extend_from_slice(&(data.len() as u64).to_le_bytes());
        body.extend_from_slice(data);
        let mut r = vec![mcap::records::op::CHUNK];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(&body);
        r
    }

    /// `bytes` (a closed file of ours) with every chunk's records recompressed by `recompress`
    /// (its name and data), the data section closed by a data end and a footer without CRCs or
    /// summary (the offsets of the index would no longer hold).
    pub(super) fn rechunked(bytes: &[u8], recompress: impl Fn(&[u8]) -> (&'static str, Vec<u8>)) -> Vec<u8> {
        let mut out = mcap::MAGIC.to_vec();
        let mut at = mcap::MAGIC.len();
        loop {
            let op = bytes[at];
            let len = usize::try_from(u64_at(bytes, at + 1).expect("length")).expect("length");
            let body = &bytes[at + 9..at + 9 + len];
            match op {
                mcap::records::op::CHUNK => {
                    let size = u64_at(body, 16).expect("size");
                    let crc = u32_at(body, 24).expect("crc");
                    let name_len = u32_at(body, 28).expect("name") as usize;
                    assert_eq!(&body[32..32 + name_len], b"zstd");
                    let records = zstd::bulk::decompress(&body[32 + name_len + 8..], size as usize).expect("zstd");
                    let (name, data) = recompress(&records);
                    out.extend(chunk_record(name, size, crc, &data));
                }
                mcap::records::op::DATA_END => break,
                _ => out.extend_from_slice(&bytes[at..at + 9 + len]),
            }
            at += 9 + len;
        }
        out.push(mcap::records::op::DATA_END);
        out.extend_from_slice(&4_u64.to_le_bytes());
        out.extend_from_slice(&0_u32.to_le_bytes());
        out.push(mcap::records::op::FOOTER);
        out.extend_from_slice(&20_u64.to_le_bytes());
        out.extend_from_slice(&[0; 20]);
        out.extend_from_slice(mcap::MAGIC);
        out
    }

    /// Where the chunk records of a whole file start, walked record by record.
    pub(super) fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
        let (mut at, mut chunks) = (mcap::MAGIC.len(), Vec::new());
        while let Some(len) = u64_at(bytes, at + 1) {
            if bytes[at] == mcap::records::op::CHUNK {
                chunks.push(at);
            }
            at += 9 + usize::try_from(len).expect("length");
        }
        chunks
    }

    fn lz4_frame(records: &[u8]) -> Vec<u8> {
        let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
        std::io::Write::write_all(&mut e, records).expect("lz4");
        e.finish().expect("lz4")
    }

    #[test]
    fn lz4_chunks_read_as_the_zstd_ones_and_unknown_ones_are_an_error_naming_them() {
        // Issue 23: an MCAP file with LZ4 chunks (other writers' default) read as "0 samples,
        // damaged", exit 0.
        let bytes = cached();
        let want = read(bytes).expect("ours");
        let lz4 = rechunked(bytes, |r| ("lz4", lz4_frame(r)));
        let got = read(&lz4).expect("lz4 chunks");
        assert_eq!(got.session, want.session);
        assert_eq!((got.warning, got.metrics.is_some()), (None, true));
        // Uncompressed chunks, which MCAP allows too.
        let plain = rechunked(bytes, |r| ("", r.to_vec()));
        assert_eq!(read(&plain).expect("uncompressed").session, want.session);
        // A compression this Tonus does not read: an error that names it, not an empty session.
        let bz2 = rechunked(bytes, |r| ("bz2", r.to_vec()));
        let e = read(&bz2).expect_err("no sample readable");
        assert!(matches!(e, RecordingError::Unsupported(_)), "{e}");
        assert!(e.to_string().contains("compressed with \"bz2\", which this Tonus does not read"), "{e}");
        // An LZ4 chunk damaged in the middle: the chunks before and after it are still found.
        let mut damaged = lz4.clone();
        let chunk = chunk_offsets(&lz4)[5];
        damaged[chunk + 200] ^= 0x55;
        let r = read(&damaged).expect("readable");
        assert!(r.session.samples.len() >= 800 && r.session.samples.len() < 1000, "{:?}", r.warning);
        assert_eq!(r.gaps.len(), 1, "{:?}", r.warning);
    }

    #[test]
    fn a_file_of_chunks_each_at_the_ratio_limit_decompresses_to_a_bounded_multiple_of_its_size() {
        // The adversarial pass: LZ4 chunks of 60 MiB of zeros, 243 : 1 each (within the ratio
        // limit, their claims exact), kept `report` busy 35 s for a 10 MB file. The file's
        // chunks together may decompress to 32 times its size (and one chunk's 64 MiB).
        let bytes = cached();
        let first = chunk_offsets(bytes)[0];
        let zeros = vec![0_u8; 60 << 20];
        let bomb = chunk_record("lz4", zeros.len() as u64, 0, &lz4_frame(&zeros));
        let mut file = bytes[..first].to_vec();
        for _ in 0..8 {
            file.extend_from_slice(&bomb);
        }
        let budget = file.len() as u64 * chunk::DECOMPRESSED_PER_BYTE + chunk::DECOMPRESSED_FLOOR;
        assert!(budget < 3 * (60 << 20), "two chunks at most: {budget}");
        // No sample reads: an error naming why, not an empty session.
        let e = read(&file).expect_err("nothing decoded").to_string();
        assert!(e.contains("no sample can be read") && e.contains("more than 32 times the file's size"), "{e}");
        // With samples before the bombs, they are kept and the rest is named.
        let mut kept = bytes[..chunk_offsets(bytes)[3]].to_vec();
        for _ in 0..8 {
            kept.extend_from_slice(&bomb);
        }
        let r = read(&kept).expect("the samples before read");
        assert!(!r.session.samples.is_empty());
        let w = r.warning.expect("a warning");
        assert!(w.contains("decompress to more than 32 times the file's size"), "{w}");
    }

    /// The largest ratio of uncompressed to compressed bytes among the chunks of `bytes`.
    fn worst_ratio(bytes: &[u8]) -> f64 {
        chunk_offsets(bytes)
            .into_iter()
            .map(|at| {
                let body = &bytes[at + 9..];
                let name_len = u32_at(body, 28).expect("name") as usize;
                let size = u64_at(body, 16).expect("size") as f64;
                size / u64_at(body, 32 + name_len).expect("compressed") as f64
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn our_writer_stays_far_below_the_ratio_limit() {
        // The figures of chunk.rs's doc: a real session (the first format-3 file, a simulated
        // session of 6 s), and the most repetitive one our writer can make: every tick the
        // same but its time and number.
        let real = worst_ratio(include_bytes!("../../../../tests/fixtures/format3-P-014.session"));
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut buf, &header()).expect("recorder");
        for i in 0..3000 {
            r.push(&Sample { t_secs: sample(i).t_secs, ..sample(0) }).expect("push");
        }
        r.finish(&[], 0).expect("finish");
        let still = worst_ratio(&buf.into_inner());
        crate::errln!("worst chunk ratio: a real session {real:.2}, a still one {still:.2}");
        assert!(real > 1.0 && still > real, "{real} {still}");
        assert!(still * 16.0 < chunk::MAX_RATIO as f64, "{still}: the limit must leave other writers a margin");
    }

    #[test]
    fn zstd_bombs_are_refused_by_their_claims_before_any_is_decompressed() {
        // Issue 23: 0.5 MB of zstd chunks that each decompress to 64 MiB kept `report` busy for
        // 50 s. Chunks as a crafted file would hold them (their CRCs right), before our own.
        let zeros = vec![0_u8; 64 << 20];
        let crc = crc32fast::hash(&zeros);
        let bomb = zstd::bulk::compress(&zeros, 19).expect("zstd");
        assert!(bomb.len() < 64 << 10, "{} bytes", bomb.len());
        drop(zeros);
        let bytes = cached();
        let first = mcap::read::Summary::read(bytes).expect("summary").expect("indexed").chunk_indexes[0]
            .chunk_start_offset as usize;
        let mut crafted = bytes[..first].to_vec();
        for _ in 0..8 {
            crafted.extend(chunk_record("zstd", 64 << 20, crc, &bomb));
        }
        crafted.extend_from_slice(&bytes[first..]);
        let r = read(&crafted).expect("readable");
        assert_eq!(r.session.samples.len(), 1000, "every sample kept: {:?}", r.warning);
        let w = r.warning.expect("a warning");
        assert!(w.contains("8 chunk(s) not read") && w.contains("more than 256 times as many"), "{w}");
        // Size claims past what the file's bytes could hold are refused the same way, through
        // the index too (a claim of exabytes once aborted the process).
        let mut huge = bytes[..first].to_vec();
        huge.extend(chunk_record("zstd", u64::MAX, 0, &bomb));
        huge.extend_from_slice(&bytes[first..]);
        assert_eq!(read(&huge).expect("readable").session.samples.len(), 1000);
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
