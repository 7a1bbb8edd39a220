//! The loop's timing statistics: a histogram of period errors, allocated once.

/// Histogram of period errors: 1 µs bins up to 10 ms, then 1 ms bins up to 10 s.
const FINE_BINS: usize = 10_000;
const COARSE_BINS: usize = 10_000;

/// Timing statistics of the loop. The histogram is allocated once, at construction.
#[derive(Clone, Debug)]
pub struct LoopStats {
    bins: Box<[u32]>,
    /// Ticks run.
    pub ticks: u64,
    /// Periods skipped after stalls.
    pub missed_periods: u64,
    /// Ticks that started later than the overrun threshold.
    pub overruns: u64,
    /// Largest period error, s.
    pub max_error_secs: f64,
    /// The longest stall seen: `(started_at_secs, length_secs)`.
    pub worst_stall: (f64, f64),
}

impl Default for LoopStats {
    fn default() -> Self {
        Self {
            bins: vec![0; FINE_BINS + COARSE_BINS].into_boxed_slice(),
            ticks: 0,
            missed_periods: 0,
            overruns: 0,
            max_error_secs: 0.0,
            worst_stall: (0.0, 0.0),
        }
    }
}

impl LoopStats {
    /// Records one tick's period error (its start minus its deadline), s.
    pub fn record(&mut self, error_secs: f64) {
        let e = error_secs.max(0.0);
        let us = e * 1e6;
        let bin = if us < FINE_BINS as f64 {
            us as usize
        } else {
            (FINE_BINS + ((us / 1000.0) as usize).saturating_sub(10)).min(FINE_BINS + COARSE_BINS - 1)
        };
        self.bins[bin] += 1;
        self.ticks += 1;
        self.max_error_secs = self.max_error_secs.max(e);
    }

    /// The period error below which `q` (0..=1) of the ticks fall, µs (bin upper edge).
    #[must_use]
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.ticks == 0 {
            return 0.0;
        }
        let rank = (q * self.ticks as f64).ceil().max(1.0) as u64;
        let mut seen = 0_u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return if i < FINE_BINS { (i + 1) as f64 } else { ((i - FINE_BINS + 11) * 1000) as f64 };
            }
        }
        self.max_error_secs * 1e6
    }

    /// Adds another run's statistics to these.
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.bins.iter_mut().zip(other.bins.iter()) {
            *a += b;
        }
        self.ticks += other.ticks;
        self.missed_periods += other.missed_periods;
        self.overruns += other.overruns;
        self.max_error_secs = self.max_error_secs.max(other.max_error_secs);
        if other.worst_stall.1 > self.worst_stall.1 {
            self.worst_stall = other.worst_stall;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_histogram() {
        let mut s = LoopStats::default();
        for _ in 0..98 {
            s.record(0.000_010_5); // 10.5 µs → bin 10 → upper edge 11 µs
        }
        s.record(0.000_500_2);
        s.record(0.020);
        assert!((s.quantile_us(0.5) - 11.0).abs() < 1e-9);
        assert!((s.quantile_us(0.99) - 501.0).abs() < 1e-9);
        assert!((s.quantile_us(1.0) - 21_000.0).abs() < 1e-9);
        assert!((s.max_error_secs - 0.020).abs() < 1e-12);
    }
}
