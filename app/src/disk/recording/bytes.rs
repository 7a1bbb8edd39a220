//! Little-endian numbers read out of MCAP bytes, none past the end.

/// The little-endian `u64` at `at` in `b` (none past its end): MCAP's lengths, sizes and times.
pub(super) fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    b.get(at..at.checked_add(8)?).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes)
}

/// The little-endian `u32` at `at` in `b` (none past its end).
pub(super) fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at.checked_add(4)?).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes)
}
