//! The lengths inside a record, checked before the `mcap` crate parses it. Its string fields
//! (`binrw`'s `count`) reserve what their `u32` length prefix claims before reading a byte: a
//! 90-byte file whose header record claimed a library name of 889 MB had the reader hold
//! 889 MB. [`parse_record`] walks the record's layout (the MCAP specification's) first and
//! refuses any string, byte array or map that runs past the record's end; only then is the
//! record parsed, so nothing is reserved beyond the record's own bytes.

use mcap::records::op;

/// A record's fields, as far as their lengths go.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed bytes (integers).
    Fixed(usize),
    /// A string: `u32` length, bytes.
    Str,
    /// A byte array: `u32` byte length, bytes.
    Bytes32,
    /// A map or array of entries of so many bytes: `u32` byte length, a whole number of
    /// entries (the parser reads whole entries while it is short of the length, so a length
    /// between two entries would have it read past where this walk goes on).
    Entries32(usize),
    /// A byte array: `u64` byte length, bytes.
    Bytes64,
    /// A map of strings to strings: `u32` byte length, then key and value strings.
    StrMap,
}

use Field::{Bytes32, Bytes64, Entries32, Fixed, Str, StrMap};

/// The fields of a record with `opcode`, in order, up to the last that holds a length (what
/// follows is read from what is left, or is fixed); `None` for a record without a length
/// prefix (messages, footers, and opcodes this reader skips unparsed).
fn layout(opcode: u8) -> Option<&'static [Field]> {
    Some(match opcode {
        op::HEADER => &[Str, Str],
        // id | name | encoding | data
        op::SCHEMA => &[Fixed(2), Str, Str, Bytes32],
        // id | schema id | topic | message encoding | metadata
        op::CHANNEL => &[Fixed(2), Fixed(2), Str, Str, StrMap],
        // start, end time | uncompressed size | CRC | compression | records
        op::CHUNK => &[Fixed(8 + 8 + 8 + 4), Str, Bytes64],
        // channel | (time, offset) entries
        op::MESSAGE_INDEX => &[Fixed(2), Entries32(16)],
        // start, end time | chunk offset, length | message index offsets | index length |
        // compression | compressed, uncompressed size
        op::CHUNK_INDEX => &[Fixed(8 * 4), Entries32(2 + 8), Fixed(8), Str, Fixed(16)],
        // log, create time | name | media type | data | CRC
        op::ATTACHMENT => &[Fixed(16), Str, Str, Bytes64, Fixed(4)],
        // offset, length, log time, create time, data size | name | media type
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        // counts, start and end time | message counts per channel
        op::STATISTICS => &[Fixed(8 + 2 + 4 * 4 + 16), Entries32(2 + 8)],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        _ => return None,
    })
}

/// Why `body`, the body of a record with `opcode`, may not be given to the parser: a length
/// inside it that runs past its end. `Ok` when every length fits (the parser may still find
/// the record malformed in other ways).
///
/// # Errors
/// The field whose length does not fit, and the length claimed against the bytes left.
pub fn lengths_fit(opcode: u8, body: &[u8]) -> Result<(), String> {
    let Some(fields) = layout(opcode) else { return Ok(()) };
    let mut at = 0_usize;
    // A length prefix of `size` bytes at `at`, and the bytes it claims: where they end.
    let claimed = |at: usize, size: usize| -> Result<usize, String> {
        let prefix = body.get(at..at + size).ok_or_else(|| format!("ends inside a length at byte {at}"))?;
        let mut le = [0_u8; 8];
        le[..size].copy_from_slice(prefix);
        let len = u64::from_le_bytes(le);
        let left = body.len() - (at + size);
        usize::try_from(len)
            .ok()
            .filter(|&l| l <= left)
            .map(|l| at + size + l)
            .ok_or_else(|| format!("claims {len} bytes at byte {at} where {left} are left"))
    };
    for &field in fields {
        at = match field {
            Fixed(n) => at.checked_add(n).filter(|&e| e <= body.len()).ok_or_else(|| "is cut short".to_owned())?,
            Str | Bytes32 => claimed(at, 4)?,
            Entries32(size) => {
                let end = claimed(at, 4)?;
                let len = end - (at + 4);
                if !len.is_multiple_of(size) {
                    return Err(format!("holds {len} bytes of {size}-byte entries at byte {at}"));
                }
                end
            }
            Bytes64 => claimed(at, 8)?,
            StrMap => {
                let end = claimed(at, 4)?;
                let mut p = at + 4;
                // Keys and values, as the parser reads them: while it has not passed the
                // map's byte length (each string checked against the record's end).
                while p < end {
                    p = claimed(p, 4)?;
                    p = claimed(p, 4)?;
                }
                p
            }
        };
    }
    Ok(())
}

/// [`mcap::parse_record`], its lengths checked first ([`lengths_fit`]).
///
/// # Errors
/// The parser's error, or the length that does not fit, as text.
pub fn parse_record(opcode: u8, body: &[u8]) -> Result<mcap::records::Record<'_>, String> {
    lengths_fit(opcode, body).map_err(|why| format!("a record (opcode {opcode:#04x}) {why}"))?;
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// Whether every record of the summary section of `bytes` (from the footer's summary start to
/// the footer) has lengths that fit: the `mcap` crate's summary reader parses them unguarded.
/// `false` for a section that does not walk record by record to the footer.
#[must_use]
pub fn summary_fits(bytes: &[u8]) -> bool {
    // footer record (opcode, length 20, summary start, summary offset start, CRC) | magic
    const FOOTER: usize = 1 + 8 + 20;
    let Some(footer) = bytes.len().checked_sub(mcap::MAGIC.len() + FOOTER) else { return false };
    let Some(start) = super::bytes::u64_at(bytes, footer + 9).and_then(|s| usize::try_from(s).ok()) else {
        return false;
    };
    if start == 0 {
        return true;
    }
    let mut at = start;
    while at < footer {
        let Some(len) = super::bytes::u64_at(bytes, at + 1).and_then(|l| usize::try_from(l).ok()) else { return false };
        let Some(end) = (at + 9).checked_add(len).filter(|&e| e <= footer) else { return false };
        if lengths_fit(bytes[at], &bytes[at + 9..end]).is_err() {
            return false;
        }
        at = end;
    }
    at == footer
}

/// Whether the record `offset..offset + length` of `bytes` (a metadata index's) is one record
/// whose lengths fit.
#[must_use]
pub fn record_fits(bytes: &[u8], offset: u64, length: u64) -> bool {
    let (Ok(offset), Ok(length)) = (usize::try_from(offset), usize::try_from(length)) else { return false };
    let Some(record) = offset.checked_add(length).and_then(|end| bytes.get(offset..end)) else { return false };
    let Some(len) = super::bytes::u64_at(record, 1).and_then(|l| usize::try_from(l).ok()) else { return false };
    9_usize.checked_add(len) == Some(record.len()) && lengths_fit(record[0], &record[9..]).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut b = u32::try_from(s.len()).expect("short").to_le_bytes().to_vec();
        b.extend_from_slice(s);
        b
    }

    #[test]
    fn a_header_whose_string_claims_more_than_the_record_is_refused_before_parsing() {
        // The fuzz case: profile "tonus", then a library claiming 0x3506000b bytes in 24.
        let mut body = string(b"tonus");
        body.extend_from_slice(&0x3506_000b_u32.to_le_bytes());
        body.extend_from_slice(&[0; 11]);
        let why = lengths_fit(op::HEADER, &body).expect_err("refused");
        assert!(why.contains("claims 889585675 bytes at byte 9 where 11 are left"), "{why}");
        assert!(parse_record(op::HEADER, &body).is_err());
    }

    #[test]
    fn records_as_the_writer_writes_them_fit_and_parse() {
        let mut header = string(b"tonus");
        header.extend(string(b"tonus 1"));
        assert!(lengths_fit(op::HEADER, &header).is_ok());
        assert!(matches!(parse_record(op::HEADER, &header), Ok(mcap::records::Record::Header(_))));
        // Metadata: name, then a map of one key and value (byte length 4 + 1 + 4 + 2 = 11).
        let mut metadata = string(b"m");
        metadata.extend_from_slice(&11_u32.to_le_bytes());
        metadata.extend(string(b"k"));
        metadata.extend(string(b"vv"));
        assert!(lengths_fit(op::METADATA, &metadata).is_ok());
        assert!(matches!(parse_record(op::METADATA, &metadata), Ok(mcap::records::Record::Metadata(_))));
    }

    #[test]
    fn a_map_value_running_past_the_record_is_refused() {
        let mut metadata = string(b"m");
        metadata.extend_from_slice(&11_u32.to_le_bytes());
        metadata.extend(string(b"k"));
        metadata.extend_from_slice(&u32::MAX.to_le_bytes());
        metadata.extend_from_slice(b"vv");
        let why = lengths_fit(op::METADATA, &metadata).expect_err("refused");
        assert!(why.contains("claims 4294967295 bytes"), "{why}");
    }

    #[test]
    fn a_map_whose_length_falls_between_entries_is_refused() {
        // The second pass: a chunk index whose map claims 1 byte. The parser reads a whole
        // 10-byte entry, so its compression string lay 9 bytes past where the walk took it,
        // on a length of 0xfffffff0: 4 GiB reserved from 217 kB.
        let mut body = vec![0_u8; 32];
        body.extend_from_slice(&1_u32.to_le_bytes());
        body.extend_from_slice(&[0; 9]);
        body.extend_from_slice(&0xffff_fff0_u32.to_le_bytes());
        body.extend_from_slice(&[0; 40]);
        let why = lengths_fit(op::CHUNK_INDEX, &body).expect_err("refused");
        assert!(why.contains("holds 1 bytes of 10-byte entries"), "{why}");
        // Whole entries are fine: one entry (channel 1, offset 7), then the rest.
        let mut ok = vec![0_u8; 32];
        ok.extend_from_slice(&10_u32.to_le_bytes());
        ok.extend_from_slice(&1_u16.to_le_bytes());
        ok.extend_from_slice(&7_u64.to_le_bytes());
        ok.extend_from_slice(&[0; 8]);
        ok.extend(string(b"zstd"));
        ok.extend_from_slice(&[0; 16]);
        assert!(lengths_fit(op::CHUNK_INDEX, &ok).is_ok());
        assert!(matches!(parse_record(op::CHUNK_INDEX, &ok), Ok(mcap::records::Record::ChunkIndex(_))));
    }

    #[test]
    fn records_without_length_prefixes_are_left_to_the_parser() {
        assert!(lengths_fit(op::MESSAGE, &[1, 2]).is_ok());
        assert!(lengths_fit(op::FOOTER, &[]).is_ok());
        // A cut fixed part is refused (the parser would fail on it anyway).
        assert!(lengths_fit(op::METADATA_INDEX, &[0; 10]).is_err());
    }
}
