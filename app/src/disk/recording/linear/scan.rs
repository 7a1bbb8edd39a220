//! What the scan found, record by record, and the session and warning made of it at the end.

use super::records::joined_at;
use crate::disk::recording::chunk::Budget;
use crate::disk::recording::codec::decode_block;
use crate::disk::recording::layout::{EVENTS_TOPIC, MANIFEST, SAMPLE_BLOCKS_TOPIC, SAMPLE_TOPIC, SUMMARY};
use crate::disk::recording::message;
use crate::disk::recording::recovered::{RecordingError, Recovered, dropped_events_of, manifest, summary_of};
use control_core::session::metrics::SegmentMetrics;
use control_core::session::{Event, Sample, Session, SessionHeader};
use std::collections::BTreeMap;

/// A file shorter than this that breaks off before a manifest was read is taken as cut inside
/// the manifest (which is the first record and takes a few kB), not as a foreign file.
pub(super) const MANIFEST_CUT_BYTES: usize = 64 * 1024;

/// The work the scan may do, in bytes touched (fed to the MCAP reader, walked over, searched),
/// per byte of file: a whole file costs about 1, a damaged one a little more per damaged part.
/// Past it the scan stops and says so, so no file can make it do more (chunks nested in chunks,
/// each tried in turn, would otherwise cost the square of the file's size). Decompression is
/// bounded apart: at most [`super::chunk::MAX_RATIO`] bytes out per byte fed.
pub(super) const WORK_PER_BYTE: u64 = 8;
/// The damaged parts a warning names one by one; the rest are counted.
const SHOWN_GAPS: usize = 10;

/// Work any file may cost, whatever its size.
pub(super) const WORK_FLOOR: u64 = 64 << 20;

/// What the linear scan has read so far.
#[derive(Default)]
pub(super) struct Scan {
    pub(super) header: Option<SessionHeader>,
    pub(super) samples: Vec<Sample>,
    pub(super) events: Vec<Event>,
    /// Channel id → topic.
    pub(super) topics: BTreeMap<u16, String>,
    pub(super) dropped: Option<u64>,
    pub(super) dropped_events: Option<u64>,
    pub(super) metrics: Option<Vec<SegmentMetrics>>,
    /// The footer and the closing magic were read.
    pub(super) closed: bool,
    /// The data end record was read.
    pub(super) data_end: bool,
    /// Time ranges lost to damage, s: from the last sample before to the first after.
    pub(super) gaps: Vec<(f64, f64)>,
    /// A gap begun at this sample time (0 before any), waiting for the next sample.
    pub(super) open_gap: Option<f64>,
    /// What the first damage skipped was.
    pub(super) first_damage: Option<String>,
    /// The manifest was damaged (why) and its copy read.
    pub(super) manifest_damaged: Option<String>,
    /// Samples dropped for coming out of time order.
    pub(super) out_of_order: usize,
    /// The sequence number of the last sample taken (format 3 numbers them from 1).
    pub(super) last_seq: Option<u32>,
    /// Messages whose chunk was whole but that could not be decoded (an unknown stage or event
    /// kind, say, from a newer Tonus): skipped one by one, the first's reason kept.
    pub(super) undecodable: usize,
    pub(super) first_undecodable: Option<String>,
    /// Where bytes follow a closed recording, and whether another MCAP file begins there.
    pub(super) trailing: Option<(usize, bool)>,
    /// Where the first MCAP file joined on begins (looked for once).
    pub(super) join: Option<usize>,
    /// The work done so far, in bytes touched (see [`WORK_PER_BYTE`]).
    pub(super) work: u64,
    /// The first chunk met whose compression this Tonus does not read: why.
    pub(super) unsupported: Option<String>,
    /// Chunks not read for what their headers claim (a size or ratio not believed, an unknown
    /// compression), and the first's reason.
    pub(super) refused: usize,
    pub(super) first_refused: Option<String>,
    /// What the file may still decompress to ([`super::chunk::DECOMPRESSED_PER_BYTE`]).
    pub(super) budget: Budget,
}

impl Scan {
    /// Where another MCAP file begins in `whole` at or after `from` (the one found first, when
    /// it is there; looked for again only past it).
    pub(super) fn joined_at(&mut self, whole: &[u8], from: usize) -> Option<usize> {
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
    pub(super) fn gap_from_here(&mut self, why: String) {
        self.first_damage.get_or_insert(why);
        if self.open_gap.is_none() {
            self.open_gap = Some(self.samples.last().map_or(0.0, |s| s.t_secs));
        }
    }

    /// Takes one record of `bytes` (the part of the file scanned); `Some(why)` when it is
    /// damaged and the scan stops there.
    pub(super) fn take(
        &mut self,
        record: mcap::records::Record<'_>,
        bytes: &[u8],
    ) -> Result<Option<String>, RecordingError> {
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
            Some(SAMPLE_TOPIC) => match message::decode(data, h.log_time) {
                Ok(sample) => self.take_block(std::slice::from_ref(&sample), Some(h.sequence)),
                Err(e) => self.skip(format!("a sample at {:.3} s: {e}", message::secs(h.log_time))),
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
    pub(super) fn finish(mut self, stop: Option<String>, file_len: usize) -> Result<Recovered, RecordingError> {
        let header = self.header.take().ok_or_else(|| {
            if file_len < MANIFEST_CUT_BYTES {
                RecordingError::CutBeforeManifest("the file ends".into())
            } else {
                RecordingError::NotTonus("the end of the file".into())
            }
        })?;
        let n = self.samples.len();
        // Chunks this Tonus cannot decompress are not "no samples": the file says nothing of
        // them, and must not read as an empty session.
        if n == 0
            && let Some(why) = self.unsupported.take()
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
        let gaps = self.gaps_to_the_end(header.duration_secs);
        let warning = self.warning(stop, &gaps);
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

    /// The time ranges lost to damage, s; one still open when nothing recorded came after the
    /// last damage runs to the end of the session (`duration_secs`).
    fn gaps_to_the_end(&mut self, duration_secs: f64) -> Vec<(f64, f64)> {
        let mut gaps = std::mem::take(&mut self.gaps);
        if let Some(from) = self.open_gap {
            // Nothing recorded came after the last damage: lost to the end of the session.
            gaps.push((from, duration_secs.max(from)));
        }
        // The times of the samples, to the microsecond (no float noise from the sums of periods).
        gaps.iter().map(|&(a, b)| ((a * 1e6).round() / 1e6, (b * 1e6).round() / 1e6)).collect()
    }

    /// The warning of the file read (`None`: whole, and read whole): how the scan ended
    /// (`stop`), then each thing lost or left out on the way, in the order it is said.
    fn warning(&self, stop: Option<String>, gaps: &[(f64, f64)]) -> Option<String> {
        let n = self.samples.len();
        let span = self.samples.last().map_or(0.0, |s| s.t_secs);
        let kept = format!("kept {n} samples ({span:.2} s)");
        let mut warning = self.ending(stop, !gaps.is_empty() || self.out_of_order > 0);
        if !gaps.is_empty() {
            warning =
                Some(noted(warning, &kept, &skipped_parts(gaps, self.first_damage.as_deref().unwrap_or_default())));
        }
        if self.out_of_order > 0 {
            let dropped =
                format!("{} samples out of time order dropped (a chunk repeated or out of place)", self.out_of_order);
            warning = Some(noted(warning, &kept, &dropped));
        }
        if self.undecodable > 0 {
            let note = format!(
                "{} message(s) could not be decoded and were skipped (the first: {})",
                self.undecodable,
                self.first_undecodable.as_deref().unwrap_or_default()
            );
            warning = Some(noted(warning, &kept, &note));
        }
        if self.refused > 0 {
            let note = format!(
                "{} chunk(s) not read for what their headers claim (the first: {})",
                self.refused,
                self.first_refused.as_deref().unwrap_or_default()
            );
            warning = Some(noted(warning, &kept, &note));
        }
        if let Some((at, mcap_follows)) = self.trailing {
            let what = if mcap_follows { "another MCAP file (files joined?)" } else { "bytes that are not part of it" };
            let note = format!("the recording ends at byte {at}; {what} follows, not read");
            warning = Some(noted(warning, &format!("all {n} samples kept"), &note));
        }
        match &self.manifest_damaged {
            Some(why) => {
                let note = format!("the manifest was damaged ({why}); its copy was read");
                Some(warning.map_or_else(|| format!("{note}; all {n} samples kept"), |w| format!("{note}; {w}")))
            }
            None => warning,
        }
    }

    /// How the scan ended: stopped by damage (`stop`), at an index that is damaged (nothing
    /// else `lost_some`), or at the end of a recording that was not closed.
    fn ending(&self, stop: Option<String>, lost_some: bool) -> Option<String> {
        let n = self.samples.len();
        let span = self.samples.last().map_or(0.0, |s| s.t_secs);
        match (stop, self.closed, self.data_end) {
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
        }
    }
}

/// `warning` with `note` added, or `alone` and `note` when there was no warning yet.
fn noted(warning: Option<String>, alone: &str, note: &str) -> String {
    warning.map_or_else(|| format!("{alone}; {note}"), |w| format!("{w}; {note}"))
}

/// What the damaged parts `gaps` lost, the first few by name and the rest counted (a file of
/// many damaged parts does not make a warning of megabytes), and `why` the first was damaged.
fn skipped_parts(gaps: &[(f64, f64)], why: &str) -> String {
    let mut parts = gaps.iter().take(SHOWN_GAPS).map(|(a, b)| format!("{a:.3}–{b:.3} s")).collect::<Vec<_>>();
    if gaps.len() > SHOWN_GAPS {
        let lost: f64 = gaps.iter().map(|(a, b)| b - a).sum();
        parts.push(format!("and {} more ({} in all, {lost:.3} s)", gaps.len() - SHOWN_GAPS, gaps.len()));
    }
    let parts = parts.join(", ");
    let what = if gaps.len() == 1 { "a damaged part" } else { "damaged parts" };
    format!("{what} skipped, the chunks after kept; lost: {parts} ({why})")
}
