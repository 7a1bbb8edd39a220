//! The live traces the console plots: fixed-capacity columns of the last 60 s of samples at
//! 1 kHz (allocated once), and min/max decimation so a plot draws two points per pixel column
//! however many samples its window holds.

use control_core::Vec2;
use control_core::session::Sample;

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
        }
    }
}

const COLUMNS: usize = 10;

/// Ring buffers of the plotted quantities.
#[derive(Clone, Debug)]
pub struct Traces {
    capacity: usize,
    t_secs: Vec<f64>,
    values: Vec<Vec<f64>>,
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
        let n = u.perp();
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
        let row = [s.force_n.dot(u), s.force_n.dot(n), e.dot(u) * 1000.0, e.dot(n) * 1000.0];
        for (c, v) in row.into_iter().enumerate() {
            self.values[c][at] = v;
        }
        for (i, p) in s.pressures_pa.iter().enumerate() {
            self.values[4 + i][at] = p / 1000.0;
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
            let (mut lo, mut hi) = (a, a);
            for i in a..b {
                let k = self.slot(i);
                if col[k] < col[self.slot(lo)] {
                    lo = i;
                }
                if col[k] > col[self.slot(hi)] {
                    hi = i;
                }
            }
            for i in if lo <= hi { [lo, hi] } else { [hi, lo] } {
                let k = self.slot(i);
                out.push([self.t_secs[k] - t1, col[k]]);
            }
        }
        out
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
