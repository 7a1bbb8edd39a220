//! The recovery scan: a file read record by record from its start, every guard on — for a cut
//! file, or one whose checksums or index cannot be trusted. MCAP chunks stand alone, so past a
//! damaged record the scan looks for the next chunk that is whole (its header plausible, its
//! CRC holding) and goes on from there: every intact chunk is kept, before and after the
//! damage, and the time ranges lost are reported as gaps.

mod records;
mod scan;

use super::bytes::{u32_at, u64_at};
use super::chunk::Budget;
use super::layout::MANIFEST_COPY;
use super::recovered::{RecordingError, Recovered, manifest};
use control_core::session::SessionHeader;
use records::{GuardedRecords, Refused, joined_at, next_chunk, sane_prefix};
use scan::{MANIFEST_CUT_BYTES, Scan, WORK_FLOOR, WORK_PER_BYTE};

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
    pub(super) fn at(why: String, whole: &[u8], resume_from: usize, scan: &mut Scan) -> Self {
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
