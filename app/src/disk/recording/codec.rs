//! Format 2's sample block: a block of ticks as columns, each numeric column delta-coded on its
//! raw bit patterns and byte-shuffled. Read, no longer written (the encoder is kept for the
//! tests).
//!
//! A block is `u32 n`, then column after column: `t_secs` as `n` f64, then `stage` (`n` u8: 0
//! passive, 1 active-assistive, 2 active, 3 resistive), `safety` (`n` u8: 0 ok, 1 tripped),
//! then 19 f32 columns: target x, y; command x, y; tip x, y; tip velocity x, y; joint θ1, θ2;
//! force x, y; pressures 1+, 1−, 2+, 2−, 3+, 3−; α (one for both axes). SI units. Each numeric
//! column is stored as the wrapping difference of consecutive raw bit patterns (u64 for time,
//! u32 for the f32s), byte-shuffled (all first bytes, then all second bytes, …).

/// The f32 columns of a block.
const F32_COLUMNS: usize = 19;
use control_core::model::stage::Stage;
use control_core::session::{SafetyState, Sample};

#[cfg(test)]
fn shuffle_into(raw: &[u8], width: usize, out: &mut Vec<u8>) {
    let n = raw.len() / width;
    for byte in 0..width {
        out.extend((0..n).map(|i| raw[i * width + byte]));
    }
}

/// Element `i` of a byte-shuffled column of `N`-byte values.
fn unshuffled<const N: usize>(data: &[u8], n: usize, i: usize) -> [u8; N] {
    std::array::from_fn(|byte| data[byte * n + i])
}

/// The block's columns of a sample: every value up to α, α once (its x).
#[cfg(test)]
fn f32_columns(s: &Sample) -> [f32; F32_COLUMNS] {
    let v = s.values();
    std::array::from_fn(|i| v[i] as f32)
}

/// Encodes samples as one block, as format 2 wrote it (see the module doc).
#[cfg(test)]
pub fn encode_block(samples: &[Sample], out: &mut Vec<u8>) {
    let n = samples.len();
    out.extend_from_slice(&(n as u32).to_le_bytes());
    let mut raw = Vec::with_capacity(n * 8);
    let mut prev = 0_u64;
    for s in samples {
        let bits = s.t_secs.to_bits();
        raw.extend_from_slice(&bits.wrapping_sub(prev).to_le_bytes());
        prev = bits;
    }
    shuffle_into(&raw, 8, out);
    out.extend(samples.iter().map(|s| s.stage.code()));
    out.extend(samples.iter().map(|s| u8::from(s.safety == SafetyState::Tripped)));
    let cols: Vec<[f32; F32_COLUMNS]> = samples.iter().map(f32_columns).collect();
    for c in 0..F32_COLUMNS {
        raw.clear();
        let mut prev = 0_u32;
        for row in &cols {
            let bits = row[c].to_bits();
            raw.extend_from_slice(&bits.wrapping_sub(prev).to_le_bytes());
            prev = bits;
        }
        shuffle_into(&raw, 4, out);
    }
}

/// Decodes a block.
///
/// # Errors
/// A description of what is malformed.
pub fn decode_block(b: &[u8]) -> Result<Vec<Sample>, String> {
    let n = b
        .get(..4)
        .map(|h| u32::from_le_bytes([h[0], h[1], h[2], h[3]]) as usize)
        .ok_or("block shorter than its header")?;
    let want = 4 + n * (8 + 2 + 4 * F32_COLUMNS);
    if b.len() != want {
        return Err(format!("a block of {n} samples needs {want} bytes, has {}", b.len()));
    }
    let t_col = &b[4..4 + 8 * n];
    let mut at = 4 + 8 * n;
    let (stages, safety) = (&b[at..at + n], &b[at + n..at + 2 * n]);
    at += 2 * n;
    let mut cols = vec![[0_f32; F32_COLUMNS]; n];
    for c in 0..F32_COLUMNS {
        let col = &b[at..at + 4 * n];
        at += 4 * n;
        let mut prev = 0_u32;
        for (i, row) in cols.iter_mut().enumerate() {
            prev = prev.wrapping_add(u32::from_le_bytes(unshuffled::<4>(col, n, i)));
            row[c] = f32::from_bits(prev);
        }
    }
    let mut prev = 0_u64;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        prev = prev.wrapping_add(u64::from_le_bytes(unshuffled::<8>(t_col, n, i)));
        let stage = Stage::from_code(stages[i]).ok_or_else(|| format!("unknown stage code {}", stages[i]))?;
        let safety = match safety[i] {
            0 => SafetyState::Ok,
            1 => SafetyState::Tripped,
            x => return Err(format!("unknown safety code {x}")),
        };
        let c = cols[i];
        // α was one number for both axes; format 2 had no force training (F_d′, F_d are 0).
        let values = std::array::from_fn(|v| if v <= F32_COLUMNS { f64::from(c[v.min(F32_COLUMNS - 1)]) } else { 0.0 });
        out.push(Sample::from_values(f64::from_bits(prev), stage, safety, values));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk::recording::tests::sample;
    const _: () =
        assert!(control_core::session::SAMPLE_VALUES == F32_COLUMNS + 5, "α was one column, F_d′ and F_d none");

    #[test]
    fn a_block_round_trips_every_field() {
        let s: Vec<Sample> = (0..137).map(sample).collect();
        let mut b = Vec::new();
        encode_block(&s, &mut b);
        let back = decode_block(&b).expect("decode");
        assert_eq!(back.len(), s.len());
        for (a, b) in s.iter().zip(&back) {
            // Time and the codes exactly; the rest as f32.
            assert_eq!(a.t_secs.to_bits(), b.t_secs.to_bits());
            assert_eq!((a.stage, a.safety), (b.stage, b.safety));
            let fa = f32_columns(a);
            let fb = f32_columns(b);
            assert_eq!(fa.map(f32::to_bits), fb.map(f32::to_bits));
        }
        assert!(decode_block(&b[..b.len() - 1]).is_err());
    }
}
