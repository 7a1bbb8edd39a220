//! A chunk's claims checked before any work is done for them, and the chunk compressions read:
//! `zstd` (what Tonus writes), `lz4` (the LZ4 frame format, as MCAP defines it, what other
//! writers such as the Python `mcap` writer produce) and none.
//!
//! A chunk says how large it is uncompressed. That claim is believed only when it is within
//! [`MAX_CHUNK_BYTES`] and within [`MAX_RATIO`] times the chunk's compressed bytes (plus
//! [`RATIO_FLOOR_BYTES`], for the smallest chunks): a few bytes of the file can never make the
//! reader decompress, allocate or checksum more than that. The decompressed bytes must then be
//! exactly the claim (the decoders are given no room past it), and their CRC must hold.
//!
//! The ratio: Tonus's chunks of 100 ticks compress about 1.7 : 1 (a real session) and at most
//! about 9 : 1 (every tick the same but its time and number; see the test
//! `our_writer_stays_far_below_the_ratio_limit`); zstd's own ceiling is about 32 000 : 1 (the
//! bombs of issue 23). 256 : 1 leaves other writers' larger, more repetitive chunks a margin of
//! some 30 times over ours, and bounds the decompression to 256 bytes per byte of file.

use std::io::Read as _;

/// The largest uncompressed chunk believed: ours hold 100 ticks (about 10 kB) or a few events;
/// the Python `mcap` writer's default is 1 MiB.
pub(super) const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// The largest ratio of uncompressed to compressed bytes believed (see the module doc).
pub(super) const MAX_RATIO: u64 = 256;

/// What any chunk may hold uncompressed whatever its ratio: a chunk of a few compressed bytes
/// (a handful of records) may still hold up to this.
pub(super) const RATIO_FLOOR_BYTES: u64 = 4096;

/// A compression this reader decodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Compression {
    None,
    Zstd,
    Lz4,
}

impl Compression {
    /// The compression a chunk names, or why it cannot be read.
    pub(super) fn of(name: &[u8]) -> Result<Self, String> {
        match name {
            b"" => Ok(Self::None),
            b"zstd" => Ok(Self::Zstd),
            b"lz4" => Ok(Self::Lz4),
            other => Err(unsupported(other)),
        }
    }
}

/// The reason a chunk compressed with `name` is not read.
pub(super) fn unsupported(name: &[u8]) -> String {
    let shown: String = String::from_utf8_lossy(&name[..name.len().min(32)])
        .chars()
        .map(|c| if c.is_control() { '\u{fffd}' } else { c })
        .collect();
    format!("a chunk compressed with \"{shown}\", which this Tonus does not read (it reads zstd, lz4 and none)")
}

/// The most that `compressed` bytes may decompress to at the ratio limit (before the
/// [`MAX_CHUNK_BYTES`] cap): [`MAX_RATIO`] times them plus [`RATIO_FLOOR_BYTES`].
pub(super) const fn most_from(compressed: u64) -> u64 {
    compressed.saturating_mul(MAX_RATIO).saturating_add(RATIO_FLOOR_BYTES)
}

/// Whether a chunk of `compressed` bytes may claim `uncompressed` bytes; why not, if not.
pub(super) fn check_claim(compression: Compression, uncompressed: u64, compressed: u64) -> Result<(), String> {
    if uncompressed > MAX_CHUNK_BYTES {
        return Err(format!(
            "claims {uncompressed} bytes uncompressed, more than the {} MiB a chunk may hold (a damaged header)",
            MAX_CHUNK_BYTES >> 20
        ));
    }
    let allowed = match compression {
        Compression::None => compressed,
        Compression::Zstd | Compression::Lz4 => most_from(compressed),
    };
    if uncompressed > allowed {
        return Err(match compression {
            Compression::None => {
                format!("claims {uncompressed} bytes uncompressed but holds {compressed} (a damaged header)")
            }
            _ => format!(
                "claims {uncompressed} bytes from {compressed} compressed, more than {MAX_RATIO} times as many \
                 (a damaged header, or a file made to exhaust the reader)"
            ),
        });
    }
    Ok(())
}

/// The decompressed bytes a whole file may cost, per byte of it: our writer's sessions come to
/// 1.7 times their size (15 at most), so 32 leaves other writers a margin while a file of
/// chunks each at the ratio limit (LZ4 or zstd of zeros, 256 : 1 apiece) costs an eighth of
/// what it claims, and then is refused.
pub(super) const DECOMPRESSED_PER_BYTE: u64 = 32;
/// What any file may decompress to, whatever its size: one chunk of the largest size.
pub(super) const DECOMPRESSED_FLOOR: u64 = MAX_CHUNK_BYTES;

/// What is left of a file's decompression budget ([`DECOMPRESSED_PER_BYTE`]), shared by the
/// threads reading its chunks.
#[derive(Clone, Debug)]
pub(super) struct Budget(std::sync::Arc<std::sync::atomic::AtomicU64>);

impl Default for Budget {
    /// The budget of an empty file: the floor.
    fn default() -> Self {
        Self::for_file(0)
    }
}

impl Budget {
    /// The budget of a file of `len` bytes.
    pub(super) fn for_file(len: usize) -> Self {
        let total = (len as u64).saturating_mul(DECOMPRESSED_PER_BYTE).saturating_add(DECOMPRESSED_FLOOR);
        Self(std::sync::Arc::new(std::sync::atomic::AtomicU64::new(total)))
    }

    /// Whether any is left.
    pub(super) fn left(&self) -> Result<(), String> {
        if self.0.load(std::sync::atomic::Ordering::Relaxed) > 0 { Ok(()) } else { Err(Self::spent()) }
    }

    /// Takes `n` bytes (all that is left, when less is).
    ///
    /// # Errors
    /// When less than `n` was left.
    pub(super) fn take(&self, n: u64) -> Result<(), String> {
        use std::sync::atomic::Ordering::Relaxed;
        let before = self.0.fetch_update(Relaxed, Relaxed, |left| Some(left.saturating_sub(n))).unwrap_or(0);
        if before >= n { Ok(()) } else { Err(Self::spent()) }
    }

    fn spent() -> String {
        format!(
            "its chunks decompress to more than {DECOMPRESSED_PER_BYTE} times the file's size (a file made to exhaust \
             the reader): not decompressed"
        )
    }
}

/// Decompresses `compressed` into `out` (cleared first), which must come to exactly `size`
/// bytes (a claim already checked with [`check_claim`]); `dctx` is the zstd context reused
/// across chunks.
pub(super) fn decompress(
    compression: Compression,
    compressed: &[u8],
    size: usize,
    dctx: &mut zstd::bulk::Decompressor<'_>,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    out.clear();
    match compression {
        Compression::None => out.extend_from_slice(compressed),
        Compression::Zstd => {
            // No room past the claim: a stream that would write more fails here.
            out.resize(size, 0);
            let n = dctx.decompress_to_buffer(compressed, out.as_mut_slice()).map_err(|e| format!("zstd: {e}"))?;
            out.truncate(n);
        }
        Compression::Lz4 => lz4_into(compressed, size, out)?,
    }
    if out.len() == size {
        Ok(())
    } else {
        Err(format!("decompressed to {} bytes, the chunk claims {size}", out.len()))
    }
}

/// Decodes the LZ4 frames of `compressed` into `out`, reading no more than `size + 1` bytes of
/// output (one more tells a stream longer than its claim).
fn lz4_into(compressed: &[u8], size: usize, out: &mut Vec<u8>) -> Result<(), String> {
    out.reserve_exact(size);
    let limit = u64::try_from(size).unwrap_or(u64::MAX).saturating_add(1);
    lz4_flex::frame::FrameDecoder::new(compressed)
        .take(limit)
        .read_to_end(out)
        .map(drop)
        .map_err(|e| format!("lz4: {e}"))
}

/// The largest zstd window a chunk may ask for, log₂ bytes: 8 MiB. A zstd frame header names
/// its window and the decoder sets that much aside whatever the input's length (a 113-byte
/// file held 32 MiB); our chunks need some 16 kB, a 1 MiB chunk of another writer 1 MiB.
pub(super) const ZSTD_WINDOW_LOG_MAX: u32 = 23;

/// A zstd context that refuses frames asking for a window over [`ZSTD_WINDOW_LOG_MAX`].
///
/// # Errors
/// When zstd cannot make a context.
pub(super) fn zstd_context() -> std::io::Result<zstd::bulk::Decompressor<'static>> {
    let mut d = zstd::bulk::Decompressor::new()?;
    d.set_parameter(zstd::zstd_safe::DParameter::WindowLogMax(ZSTD_WINDOW_LOG_MAX))?;
    Ok(d)
}

/// How one [`Whole`] decodes.
enum WholeCodec {
    /// LZ4 frames (the mcap crate's own decoder needs the C library).
    Lz4,
    /// zstd with the window bounded (the crate's own sizes it by the frame header); `None` when
    /// no context could be made, said at the first chunk.
    Zstd(Option<zstd::bulk::Decompressor<'static>>),
}

/// A decoder for the mcap crate's linear reader, in place of its own for `lz4` and `zstd`. It
/// asks for the chunk's compressed bytes whole (the reader caps them at its record length
/// limit), decodes them at once into a buffer no larger than [`most_from`] its size (what
/// [`check_claim`] lets through, and never over [`MAX_CHUNK_BYTES`]) and hands the output out
/// as the reader asks for it.
pub(super) struct Whole {
    codec: WholeCodec,
    out: Vec<u8>,
    handed: usize,
    decoded: bool,
    budget: Budget,
}

impl Whole {
    /// The `lz4` decoder, its output taken from `budget`.
    pub(super) const fn lz4(budget: Budget) -> Self {
        Self { codec: WholeCodec::Lz4, out: Vec::new(), handed: 0, decoded: false, budget }
    }

    /// The `zstd` decoder, its window at most [`ZSTD_WINDOW_LOG_MAX`], its output taken from
    /// `budget`.
    pub(super) fn zstd(budget: Budget) -> Self {
        Self { codec: WholeCodec::Zstd(zstd_context().ok()), out: Vec::new(), handed: 0, decoded: false, budget }
    }

    /// Decodes `src` whole into `self.out`, at most `cap` bytes, and takes them from the budget
    /// (none is decoded once it is spent).
    fn decode(&mut self, src: &[u8], cap: usize) -> Result<(), String> {
        self.budget.left()?;
        self.decode_unbudgeted(src, cap)?;
        self.budget.take(self.out.len() as u64)
    }

    fn decode_unbudgeted(&mut self, src: &[u8], cap: usize) -> Result<(), String> {
        match &mut self.codec {
            WholeCodec::Lz4 => {
                lz4_into(src, cap, &mut self.out)?;
                if self.out.len() > cap {
                    return Err(format!("lz4: more than {MAX_RATIO} times its {} compressed bytes", src.len()));
                }
            }
            WholeCodec::Zstd(dctx) => {
                let Some(dctx) = dctx.as_mut() else { return Err("zstd: no decompression context".into()) };
                self.out.clear();
                self.out.resize(cap, 0);
                let n = dctx.decompress_to_buffer(src, self.out.as_mut_slice()).map_err(|e| format!("zstd: {e}"))?;
                self.out.truncate(n);
            }
        }
        Ok(())
    }
}

impl mcap::sans_io::decompressor::Decompressor for Whole {
    fn next_read_size(&self) -> usize {
        if self.decoded { 0 } else { usize::MAX }
    }

    fn decompress(
        &mut self,
        src: &[u8],
        dst: &mut [u8],
    ) -> mcap::McapResult<mcap::sans_io::decompressor::DecompressResult> {
        let mut consumed = 0;
        if !self.decoded {
            let cap = most_from(u64::try_from(src.len()).unwrap_or(u64::MAX)).min(MAX_CHUNK_BYTES);
            self.decode(src, usize::try_from(cap).unwrap_or(usize::MAX))
                .map_err(mcap::McapError::DecompressionError)?;
            (self.decoded, consumed) = (true, src.len());
        }
        let n = dst.len().min(self.out.len() - self.handed);
        dst[..n].copy_from_slice(&self.out[self.handed..self.handed + n]);
        self.handed += n;
        Ok(mcap::sans_io::decompressor::DecompressResult { consumed, wrote: n })
    }

    fn reset(&mut self) -> mcap::McapResult<()> {
        self.out.clear();
        (self.handed, self.decoded) = (0, false);
        Ok(())
    }

    fn name(&self) -> &'static str {
        match self.codec {
            WholeCodec::Lz4 => "lz4",
            WholeCodec::Zstd(_) => "zstd",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn claims_are_believed_only_within_the_size_and_ratio_limits() {
        // 1000 compressed bytes may hold 256 000 + 4096 uncompressed, no more.
        assert!(check_claim(Compression::Zstd, 260_096, 1000).is_ok());
        let e = check_claim(Compression::Zstd, 260_097, 1000).expect_err("over the ratio");
        assert!(e.contains("260097 bytes from 1000 compressed") && e.contains("256 times"), "{e}");
        assert!(check_claim(Compression::Lz4, 4096, 0).is_ok(), "the floor");
        // 64 MiB at most, whatever the ratio.
        assert!(check_claim(Compression::Zstd, 64 << 20, 1 << 20).is_ok());
        let e = check_claim(Compression::Zstd, (64 << 20) + 1, 1 << 20).expect_err("over 64 MiB");
        assert!(e.contains("67108865 bytes") && e.contains("64 MiB"), "{e}");
        // Uncompressed: exactly what it holds.
        assert!(check_claim(Compression::None, 10, 10).is_ok());
        assert!(check_claim(Compression::None, 11, 10).is_err());
        assert_eq!(Compression::of(b"lz4"), Ok(Compression::Lz4));
        let e = Compression::of(b"bz2\n").expect_err("unknown");
        assert!(e.contains("\"bz2\u{fffd}\"") && e.contains("does not read"), "{e}");
    }

    #[test]
    fn a_stream_longer_or_shorter_than_its_claim_is_refused() {
        let data: Vec<u8> = (0..10_000_u32).map(|i| (i % 251) as u8).collect();
        let mut dctx = zstd_context().expect("zstd");
        let mut out = Vec::new();
        let z = zstd::bulk::compress(&data, 3).expect("zstd");
        let mut lz = lz4_flex::frame::FrameEncoder::new(Vec::new());
        std::io::Write::write_all(&mut lz, &data).expect("lz4");
        let lz = lz.finish().expect("lz4");
        for (c, bytes) in [(Compression::Zstd, &z), (Compression::Lz4, &lz)] {
            decompress(c, bytes, data.len(), &mut dctx, &mut out).expect("as claimed");
            assert_eq!(out, data, "{c:?}");
            let e = decompress(c, bytes, data.len() - 1, &mut dctx, &mut out).expect_err("longer");
            assert!(!e.is_empty(), "{c:?}");
            let e = decompress(c, bytes, data.len() + 1, &mut dctx, &mut out).expect_err("shorter");
            assert!(e.contains("10000 bytes, the chunk claims 10001"), "{c:?}: {e}");
            // Never more output than claimed (plus the one byte that tells).
            assert!(out.len() <= data.len() + 1);
        }
    }
}
