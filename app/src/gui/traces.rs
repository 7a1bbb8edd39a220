//! The live traces the console plots: fixed-capacity columns of the last 60 s of samples at
//! 1 kHz (allocated once), and min/max decimation so a plot draws two points per pixel column
//! however many samples its window holds.

use control_core::session::Sample;
use control_core::{Vec2, Vec2Ext};

/// A plotted quantity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Series {
    /// Handle force along the movement direction, N.
    ForceMovement,
    /// Handle force across it, N.
    ForceCross,
    /// Tracking error (tip − target) along the movement direction, mm.
    ErrorMovement,
    /// Tracking error across it, mm.
    ErrorCross,
    /// One muscle's pressure, kPa (`[1+, 1−, 2+, 2−, 3+, 3−]`).
    Pressure(usize),
    /// Force training: a component (0 x, 1 y) of the handle force `F_h`, N.
    Force(usize),
    /// Force training: a component of the modified force reference `F_d′`, N.
    ForceReference(usize),
    /// Force training: a component of the desired force `F_d`, N.
    DesiredForce(usize),
    /// Force training: α on an axis (0 x, 1 y).
    Alpha(usize),
}

impl Series {
    /// Index of the column.
    const fn column(self) -> usize {
        match self {
            Self::ForceMovement => 0,
            Self::ForceCross => 1,
            Self::ErrorMovement => 2,
            Self::ErrorCross => 3,
            Self::Pressure(i) => 4 + if i < 6 { i } else { 5 },
            Self::Force(i) => 10 + axis(i),
            Self::ForceReference(i) => 12 + axis(i),
            Self::DesiredForce(i) => 14 + axis(i),
            Self::Alpha(i) => 16 + axis(i),
        }
    }
}

/// An axis index, 0 (x) or 1 (y).
const fn axis(i: usize) -> usize {
    if i == 0 { 0 } else { 1 }
}

const COLUMNS: usize = 18;
/// Samples per block of the min/max cache.
const BLOCK: usize = 16;

/// Minimum and maximum of one block of storage slots, with their slots.
#[derive(Clone, Copy, Debug, Default)]
struct BlockMinMax {
    lo: f64,
    lo_at: usize,
    hi: f64,
    hi_at: usize,
}

/// Ring buffers of the plotted quantities.
#[derive(Clone, Debug)]
pub struct Traces {
    capacity: usize,
    t_secs: Vec<f64>,
    values: Vec<Vec<f64>>,
    /// Per column, the min/max of each block of `BLOCK` storage slots (all blocks but the one
    /// being written hold their slots' latest values).
    blocks: Vec<Vec<BlockMinMax>>,
    /// Index of the oldest sample.
    head: usize,
    len: usize,
    movement_dir: Vec2,
}

impl Traces {
    /// Room for `capacity` samples of a path along `movement_dir`.
    #[must_use]
    pub fn new(capacity: usize, movement_dir: Vec2) -> Self {
        let capacity = capacity.max(1);
        Self {
            capacity,
            t_secs: vec![0.0; capacity],
            values: vec![vec![0.0; capacity]; COLUMNS],
            blocks: vec![vec![BlockMinMax::default(); capacity.div_ceil(BLOCK)]; COLUMNS],
            head: 0,
            len: 0,
            movement_dir,
        }
    }

    /// Forgets every sample (a new session).
    pub fn clear(&mut self, movement_dir: Vec2) {
        self.head = 0;
        self.len = 0;
        self.movement_dir = movement_dir;
    }

    /// Samples held.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.len
    }

    /// True when empty.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Time of the newest sample, s.
    #[must_use]
    pub fn last_t_secs(&self) -> Option<f64> {
        (self.len > 0).then(|| self.t_secs[self.slot(self.len - 1)])
    }

    const fn slot(&self, i: usize) -> usize {
        (self.head + i) % self.capacity
    }

    /// Adds a sample, dropping the oldest when full.
    pub fn push(&mut self, s: &Sample) {
        let u = self.movement_dir;
        let n = u.perp_ccw();
        let e = s.tip_m - s.target_m;
        let at = if self.len < self.capacity {
            self.len += 1;
            self.slot(self.len - 1)
        } else {
            let at = self.head;
            self.head = (self.head + 1) % self.capacity;
            at
        };
        self.t_secs[at] = s.t_secs;
        let p = s.pressures_pa.map(|p| p / 1000.0);
        let row = [
            s.force_n.dot(&u),
            s.force_n.dot(&n),
            e.dot(&u) * 1000.0,
            e.dot(&n) * 1000.0,
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            s.force_n.x,
            s.force_n.y,
            s.force_reference_n.x,
            s.force_reference_n.y,
            s.desired_force_n.x,
            s.desired_force_n.y,
            s.alpha.x,
            s.alpha.y,
        ];
        for (c, v) in row.into_iter().enumerate() {
            self.values[c][at] = v;
            let b = &mut self.blocks[c][at / BLOCK];
            if at % BLOCK == 0 {
                *b = BlockMinMax { lo: v, lo_at: at, hi: v, hi_at: at };
            } else {
                if v < b.lo {
                    (b.lo, b.lo_at) = (v, at);
                }
                if v > b.hi {
                    (b.hi, b.hi_at) = (v, at);
                }
            }
        }
    }

    /// First index (oldest = 0) with time ≥ `t_secs`.
    fn lower_bound(&self, t_secs: f64) -> usize {
        let (mut lo, mut hi) = (0, self.len);
        while lo < hi {
            let mid = usize::midpoint(lo, hi);
            if self.t_secs[self.slot(mid)] < t_secs {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Points of `series` over `[t0, t1]` decimated to at most `2 × columns`: each column of
    /// the window contributes its minimum and maximum, in time order, so spikes survive.
    /// Time is given relative to `t1` (the newest sample at 0, older ones negative).
    #[must_use]
    pub fn decimated(&self, series: Series, t0: f64, t1: f64, columns: usize) -> Vec<[f64; 2]> {
        let col = &self.values[series.column()];
        let (from, to) = (self.lower_bound(t0), self.lower_bound(t1.next_up()));
        let n = to.saturating_sub(from);
        let columns = columns.max(1);
        let mut out = Vec::with_capacity(2 * columns.min(n));
        if n <= 2 * columns {
            for i in from..to {
                let k = self.slot(i);
                out.push([self.t_secs[k] - t1, col[k]]);
            }
            return out;
        }
        for c in 0..columns {
            let (a, b) = (from + n * c / columns, from + n * (c + 1) / columns);
            if a >= b {
                continue;
            }
            let (lo, hi) = self.min_max(series.column(), a, b);
            for k in if self.order(lo) <= self.order(hi) { [lo, hi] } else { [hi, lo] } {
                out.push([self.t_secs[k] - t1, col[k]]);
            }
        }
        out
    }

    /// Position in time order (0 = oldest) of storage slot `k`.
    const fn order(&self, k: usize) -> usize {
        (k + self.capacity - self.head) % self.capacity
    }

    /// Storage slots of the minimum and maximum of column `c` over the samples `a..b` (time
    /// order): one or two contiguous runs of storage; whole blocks come from the block cache
    /// (except the one being written), the ends are scanned.
    fn min_max(&self, c: usize, a: usize, b: usize) -> (usize, usize) {
        let col = &self.values[c];
        let blocks = &self.blocks[c];
        let open = self.slot(self.len - 1) / BLOCK;
        let (sa, sb) = (self.slot(a), self.slot(b - 1) + 1);
        let runs: [(usize, usize); 2] = if sa < sb { [(sa, sb), (0, 0)] } else { [(sa, self.capacity), (0, sb)] };
        let (mut lo, mut hi) = (sa, sa);
        let (mut vlo, mut vhi) = (col[sa], col[sa]);
        for (start, end) in runs {
            let mut k = start;
            while k < end {
                if k % BLOCK == 0 && k + BLOCK <= end && k / BLOCK != open {
                    let m = blocks[k / BLOCK];
                    if m.lo < vlo {
                        (vlo, lo) = (m.lo, m.lo_at);
                    }
                    if m.hi > vhi {
                        (vhi, hi) = (m.hi, m.hi_at);
                    }
                    k += BLOCK;
                } else {
                    let v = col[k];
                    if v < vlo {
                        (vlo, lo) = (v, k);
                    }
                    if v > vhi {
                        (vhi, hi) = (v, k);
                    }
                    k += 1;
                }
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, fy: f64) -> Sample {
        Sample { t_secs: t, force_n: Vec2::new(0.0, fy), ..Sample::default() }
    }

    #[test]
    fn the_ring_keeps_the_newest_samples_in_order() {
        let mut tr = Traces::new(4, Vec2::new(0.0, 1.0));
        for i in 0..6 {
            tr.push(&sample(f64::from(i), f64::from(i)));
        }
        assert_eq!(tr.len(), 4);
        assert_eq!(tr.last_t_secs(), Some(5.0));
        let pts = tr.decimated(Series::ForceMovement, 0.0, 5.0, 100);
        assert_eq!(pts, vec![[-3.0, 2.0], [-2.0, 3.0], [-1.0, 4.0], [0.0, 5.0]]);
    }

    #[test]
    fn the_block_cache_gives_the_brute_force_extremes_after_wrapping() {
        // 1000 slots written 2.5 times over with a pseudo-random signal.
        let mut tr = Traces::new(1000, Vec2::new(0.0, 1.0));
        let mut x = 12_345_u64;
        for i in 0..2_537 {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            tr.push(&sample(f64::from(i) * 0.001, (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5));
        }
        let col = Series::ForceMovement.column();
        for (a, b) in [(0, 1000), (3, 997), (17, 18), (500, 1000), (0, 31), (463, 600)] {
            let (lo, hi) = tr.min_max(col, a, b);
            let vals: Vec<f64> = (a..b).map(|i| tr.values[col][tr.slot(i)]).collect();
            let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!((tr.values[col][lo] - min).abs() < 1e-15 && (tr.values[col][hi] - max).abs() < 1e-15, "{a}..{b}");
            assert!((a..b).any(|i| tr.slot(i) == lo) && (a..b).any(|i| tr.slot(i) == hi), "inside {a}..{b}");
        }
    }

    #[test]
    fn decimation_keeps_every_spike_and_bounds_the_points() {
        // 60 s at 1 kHz of zeros with one 1-sample spike up and one down.
        let mut tr = Traces::new(60_000, Vec2::new(0.0, 1.0));
        for i in 0..60_000 {
            let f = match i {
                12_345 => 9.0,
                40_000 => -7.0,
                _ => 0.0,
            };
            tr.push(&sample(f64::from(i) * 0.001, f));
        }
        let pts = tr.decimated(Series::ForceMovement, 0.0, 59.999, 800);
        assert!(pts.len() <= 1600, "{}", pts.len());
        let max = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let min = pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        assert!((max - 9.0).abs() < 1e-12 && (min + 7.0).abs() < 1e-12);
        // Time runs forward.
        assert!(pts.windows(2).all(|w| w[0][0] <= w[1][0]));
        // A 10 s window only looks at its own samples.
        let recent = tr.decimated(Series::ForceMovement, 50.0, 59.999, 800);
        assert!(recent.iter().all(|p| p[0] >= -10.0 - 1e-9) && recent.iter().all(|p| p[1] == 0.0));
    }
}
