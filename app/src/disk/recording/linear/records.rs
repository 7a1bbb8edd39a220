//! The records the scan gives the MCAP reader: only a prefix it can read without believing a
//! damaged header, and each record within what the file may cost.

use crate::disk::recording::bytes::{u32_at, u64_at};
use crate::disk::recording::chunk::{Budget, Compression, MAX_CHUNK_BYTES, Whole, check_claim, most_from};

/// Why the MCAP reader is not given a record: a damaged chunk header, or a chunk compressed
/// with what this reader does not decode.
pub(super) struct Refused {
    pub(super) why: String,
    /// The compression is one this Tonus does not read (not damage: a file of another writer).
    pub(super) unsupported: bool,
}

/// How much of `bytes`, from the record boundary `from`, the MCAP reader may be given: up to
/// the first record that runs past `limit` (the end of the file, or where another file is
/// joined on: a cut; the reader then ends cleanly before it), or the first chunk whose header
/// is not believed (an absurd size or ratio — the reader would allocate and decompress what it
/// claims — or an unknown compression), with the reason for the latter; and the record headers
/// walked over.
pub(super) fn sane_prefix(bytes: &[u8], from: usize, limit: usize) -> (usize, Option<Refused>, u64) {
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
pub(super) fn next_chunk(bytes: &[u8], from: usize) -> Option<usize> {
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
pub(super) fn joined_at(whole: &[u8], from: usize) -> Option<usize> {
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
pub(super) struct GuardedRecords<'a, 'w> {
    buf: &'a [u8],
    reader: mcap::sans_io::LinearReader,
    /// Bytes handed to the reader so far: after a record, where it ends.
    pub(super) fed: usize,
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
    pub(super) fn new(buf: &'a [u8], at_file_start: bool, work: &'w mut u64, budget: &Budget) -> Self {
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
                    return Some(
                        crate::disk::recording::guard::parse_record(opcode, data)
                            .map(mcap::records::Record::into_owned),
                    );
                }
                Err(e) => return Some(Err(e.to_string())),
            }
        }
        None
    }
}
