//! A session file taken from disk: checked before it is read whole.
//!
//! A session of an hour is some 1.4 GB, so a file is not refused for its size; but what is read
//! into memory is bounded by the file's structure. The record headers are walked first (9
//! bytes each, the bodies skipped); where one makes no sense (an opcode MCAP does not define, a
//! length past the end of the file or over the [`MAX_CHUNK_BYTES`] any record may have), the
//! next chunk header is looked for, as the recovery scan would, within [`JUNK_BYTES`]; when
//! none is found, what follows is not read. Damage to one record spans at most that record, so
//! no readable part of a damaged file is lost, while a file of a few real bytes and gigabytes
//! of holes (a sparse file of the MCAP magic and nothing else) costs at most [`JUNK_BYTES`].
//! A device, a fifo or a folder is refused before it is opened.

use super::bytes::{u32_at, u64_at};
use super::chunk::MAX_CHUNK_BYTES;
use std::fs::File;
use std::io::{BufReader, Read as _, Seek as _, SeekFrom};
use std::path::Path;

/// How far past the last record that makes sense a chunk is looked for, and the file read: the
/// largest record believed, and a margin for the message indexes and summary around it.
pub(super) const JUNK_BYTES: u64 = MAX_CHUNK_BYTES + (1 << 20);

/// A session file's bytes, as far as they are worth reading.
#[derive(Debug)]
pub struct Loaded {
    /// The bytes read: the whole file, or its part up to [`Loaded::unread_from`].
    pub bytes: Vec<u8>,
    /// The file's length.
    pub file_len: u64,
    /// Where the bytes left unread begin: nothing from there on looks like MCAP records.
    pub unread_from: Option<u64>,
}

impl Loaded {
    /// What was left unread, for a warning: `None` when the whole file was read.
    #[must_use]
    pub fn unread_note(&self) -> Option<String> {
        self.unread_from.map(|at| {
            format!(
                "the file has {} bytes, but nothing from byte {at} on looks like MCAP records (over {} MiB without \
                 one): not read",
                self.file_len,
                JUNK_BYTES >> 20
            )
        })
    }
}

/// Reads the session file at `path`, its structure checked first (see the module doc).
///
/// # Errors
/// When the file cannot be opened or read, or is not a regular file.
pub fn load(path: &Path) -> std::io::Result<Loaded> {
    let not_regular =
        || std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file (a device, a fifo or a folder?)");
    // Refused before it is opened: opening a fifo waits for a writer.
    if !std::fs::metadata(path)?.is_file() {
        return Err(not_regular());
    }
    // Checked again on the open file: it may have become a fifo since it was looked at.
    let file = crate::disk::regular::open_regular(path)?;
    let file_len = file.metadata()?.len();
    let holes = holes_limit(&file, file_len);
    (&file).seek(SeekFrom::Start(0))?;
    let readable = readable_len(&file, file_len)?.min(holes);
    let mut bytes = Vec::with_capacity(usize::try_from(readable).unwrap_or(0));
    (&file).seek(SeekFrom::Start(0))?;
    (&file).take(readable).read_to_end(&mut bytes)?;
    Ok(Loaded { bytes, file_len, unread_from: (readable < file_len).then_some(readable) })
}

/// Whether `op` is a record opcode: MCAP's own (1 to 15) or one reserved for private records.
const fn is_opcode(op: u8) -> bool {
    matches!(op, 0x01..=0x0f | 0x80..=0xff)
}

/// Whether the reader has a use for a record with opcode `op`: all of MCAP's own but the
/// attachments and their index; no private record (0x80 and over).
const fn is_used(op: u8) -> bool {
    matches!(op, 0x01..=0x08 | 0x0b..=0x0f)
}

/// Where the holes of `file` (`file_len` bytes: ranges never written, which read as zeros and
/// take no disk) have come to over [`JUNK_BYTES`] in all; `file_len` when they never do (or the
/// file system cannot say). A session is written from start to end and has none; a sparse file
/// of gigabytes of holes between sound record headers would otherwise be read whole, whatever
/// its records claim to be.
fn holes_limit(file: &File, file_len: u64) -> u64 {
    use rustix::fs::{SeekFrom as Seek, seek};
    let (mut at, mut holes) = (0_u64, 0_u64);
    while at < file_len {
        let Ok(hole) = seek(file, Seek::Hole(at)) else { return file_len };
        if hole >= file_len {
            break;
        }
        // No data after the hole: it runs to the end.
        let data = seek(file, Seek::Data(hole)).unwrap_or(file_len).min(file_len);
        let left = JUNK_BYTES - holes;
        if data - hole > left {
            return hole + left;
        }
        holes += data - hole;
        at = data;
    }
    file_len
}

/// How much of the file (`file_len` bytes) is worth reading: its end, or where a stretch of
/// over [`JUNK_BYTES`] holds no record that makes sense, or where the records the reader has
/// no use for (attachments, private records) have come to over [`JUNK_BYTES`] in all.
fn readable_len(file: &File, file_len: u64) -> std::io::Result<u64> {
    let mut r = BufReader::with_capacity(1 << 16, file);
    let mut head = [0_u8; 9];
    let (mut at, mut pos) = (0_u64, 0_u64);
    let mut unused = 0_u64;
    while at < file_len {
        // Relative: within the buffer, no system call (most records are small).
        let delta = i64::try_from(i128::from(at) - i128::from(pos))
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "an offset past 2^63"))?;
        r.seek_relative(delta)?;
        let n = read_up_to(&mut r, &mut head)?;
        pos = at + n as u64;
        if head[..n].starts_with(mcap::MAGIC) {
            // The opening or closing magic (or another file's, joined on).
            at += mcap::MAGIC.len() as u64;
            continue;
        }
        if n < head.len() {
            break;
        }
        let len = u64::from_le_bytes([head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8]]);
        let end = (at + 9).checked_add(len).filter(|&e| e <= file_len && len <= MAX_CHUNK_BYTES);
        match end {
            Some(end) if is_opcode(head[0]) && !is_used(head[0]) => {
                unused += len;
                if unused > JUNK_BYTES {
                    return Ok(at);
                }
                at = end;
            }
            Some(end) if is_opcode(head[0]) => at = end,
            _ => match next_chunk_within(&mut r, at + 1, file_len)? {
                Some(p) => (at, pos) = (p, r.stream_position()?),
                None => return Ok(file_len.min(at.saturating_add(JUNK_BYTES))),
            },
        }
    }
    Ok(file_len)
}

/// Reads into `buf` until it is full or the file ends; how much was read.
fn read_up_to(r: &mut impl std::io::Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The first offset in `[from, from + JUNK_BYTES)` where a chunk header seems to start (as the
/// recovery scan looks for one: the opcode, a compression it reads, a length within the file).
fn next_chunk_within(r: &mut BufReader<&File>, from: u64, file_len: u64) -> std::io::Result<Option<u64>> {
    const PIECE: usize = 1 << 20;
    const HEADER: usize = 45;
    let end = file_len.min(from.saturating_add(JUNK_BYTES));
    let mut buf = vec![0_u8; PIECE + HEADER];
    let mut start = from;
    while start < end {
        r.seek(SeekFrom::Start(start))?;
        let n = read_up_to(r, &mut buf)?;
        let piece = &buf[..n];
        let candidates = usize::try_from(end - start).unwrap_or(usize::MAX).min(n.saturating_sub(HEADER - 1));
        let found = (0..candidates).find(|&p| {
            piece[p] == mcap::records::op::CHUNK
                && match u32_at(piece, p + 37) {
                    Some(4) => &piece[p + 41..p + 45] == b"zstd",
                    Some(3) => &piece[p + 41..p + 44] == b"lz4",
                    _ => false,
                }
                && u64_at(piece, p + 1).is_some_and(|l| {
                    (start + p as u64 + 9).checked_add(l).is_some_and(|e| e <= file_len) && l <= MAX_CHUNK_BYTES
                })
        });
        if let Some(p) = found {
            return Ok(Some(start + p as u64));
        }
        if n < buf.len() {
            break;
        }
        start += PIECE as u64;
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str, bytes: &[u8]) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).expect("write");
        (dir, p)
    }

    #[test]
    fn a_sparse_file_of_the_magic_is_read_only_as_far_as_records_could_reach() {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join("sparse.session");
        let f = File::create(&p).expect("create");
        std::io::Write::write_all(&mut &f, mcap::MAGIC).expect("magic");
        // 3 GB of holes: no disk space, and without the check 3 GB of memory.
        f.set_len(3 << 30).expect("sparse");
        drop(f);
        let loaded = load(&p).expect("loads");
        assert_eq!(loaded.file_len, 3 << 30);
        assert_eq!(loaded.bytes.len() as u64, 8 + JUNK_BYTES);
        assert_eq!(loaded.unread_from, Some(8 + JUNK_BYTES));
        let note = loaded.unread_note().expect("a note");
        assert!(note.contains("3221225472 bytes") && note.contains("not read"), "{note}");
    }

    #[test]
    fn records_of_holes_are_not_read_past_the_junk_limit() {
        // The magic, then records of 40 MiB each, every header sound, their bodies holes:
        // private records (0x80), message indexes (0x07), metadata (0x0c), chunks, messages.
        // Without the limits the whole 3 GB file was read.
        for op in [0x80_u8, 0x07, 0x0c, 0x06, 0x05] {
            let dir = tempfile::tempdir().expect("temp dir");
            let p = dir.path().join("holes.session");
            let f = File::create(&p).expect("create");
            let body = 40_u64 << 20;
            let mut at = mcap::MAGIC.len() as u64;
            std::io::Write::write_all(&mut &f, mcap::MAGIC).expect("magic");
            while at + 9 + body <= 3 << 30 {
                let mut head = vec![op];
                head.extend_from_slice(&body.to_le_bytes());
                std::os::unix::fs::FileExt::write_all_at(&f, &head, at).expect("head");
                at += 9 + body;
            }
            f.set_len(3 << 30).expect("sparse");
            drop(f);
            let loaded = load(&p).expect("loads");
            // Private records: the second one's 40 MiB takes the bytes the reader has no use
            // for past the 65 MiB limit, read up to it. Any other: the holes pass the limit
            // 65 MiB in (where the file system tells holes; it reads them whole otherwise).
            let unread = loaded.unread_from.expect("not read whole");
            if op == 0x80 {
                assert_eq!(unread, 8 + (9 + body));
            } else {
                assert!(unread <= JUNK_BYTES + (64 << 10), "opcode {op:#04x}: {unread}");
            }
            assert!(loaded.bytes.len() as u64 <= JUNK_BYTES + (64 << 10), "{}", loaded.bytes.len());
        }
    }

    #[test]
    fn a_session_is_read_whole_damaged_or_not() {
        let bytes = super::super::tests::closed(300);
        let (_d, p) = temp("s.session", &bytes);
        let loaded = load(&p).expect("loads");
        assert_eq!((loaded.bytes.as_slice(), loaded.unread_from), (bytes.as_slice(), None));
        // A damaged record length in the middle: the next chunk is found, all of it is read.
        let summary = mcap::read::Summary::read(&bytes).expect("summary").expect("indexed");
        let chunk = summary.chunk_indexes[1].chunk_start_offset as usize;
        let mut damaged = bytes.clone();
        damaged[chunk + 8] = 0xff;
        let (_d, p) = temp("d.session", &damaged);
        assert_eq!(load(&p).expect("loads").unread_from, None);
        // Not a session at all: read, for the reader to say so.
        let (_d, p) = temp("t.txt", b"hello");
        assert_eq!(load(&p).expect("loads").bytes, b"hello");
    }

    #[test]
    fn devices_fifos_and_folders_are_refused_before_they_are_read() {
        let dir = tempfile::tempdir().expect("temp dir");
        for p in [Path::new("/dev/zero"), dir.path()] {
            let e = load(p).expect_err("not a regular file");
            assert!(e.to_string().contains("not a regular file"), "{}: {e}", p.display());
        }
    }
}
