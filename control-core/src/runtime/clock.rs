//! Loop time: the [`Clock`] trait, the monotonic wall clock for real runs and a simulated
//! clock for tests, with stalls injected on purpose.

use std::time::{Duration, Instant};

/// A source of loop time.
pub trait Clock {
    /// Seconds since the clock's start.
    fn now_secs(&self) -> f64;
    /// Waits until `deadline_secs`: sleeps to `spin_secs` before it, then spins.
    fn sleep_until(&mut self, deadline_secs: f64, spin_secs: f64);
}

/// The monotonic wall clock.
#[derive(Clone, Copy, Debug)]
pub struct MonotonicClock {
    start: Instant,
}

impl MonotonicClock {
    /// A clock starting now.
    #[must_use]
    pub fn new() -> Self {
        Self { start: Instant::now() }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now_secs(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn sleep_until(&mut self, deadline_secs: f64, spin_secs: f64) {
        let coarse = deadline_secs - spin_secs - self.now_secs();
        if coarse > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(coarse));
        }
        while self.now_secs() < deadline_secs {
            std::hint::spin_loop();
        }
    }
}

/// A simulated clock: waiting jumps to the deadline; stalls can be injected.
#[derive(Clone, Debug, Default)]
pub struct SimClock {
    now_secs: f64,
    stalls: Vec<(f64, f64)>,
}

impl SimClock {
    /// A clock at 0 with `stalls` of `(at_secs, length_secs)`: the first wait that crosses
    /// `at_secs` wakes up `length_secs` late.
    #[must_use]
    pub fn with_stalls(mut stalls: Vec<(f64, f64)>) -> Self {
        stalls.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self { now_secs: 0.0, stalls }
    }
}

impl Clock for SimClock {
    fn now_secs(&self) -> f64 {
        self.now_secs
    }

    fn sleep_until(&mut self, deadline_secs: f64, _spin_secs: f64) {
        let mut t = self.now_secs.max(deadline_secs);
        if let Some(&(at, len)) = self.stalls.first()
            && at <= t
        {
            t += len;
            self.stalls.remove(0);
        }
        self.now_secs = t;
    }
}
