//! The pacer: absolute deadlines, missed periods skipped and counted, and the bare
//! reference loop that is timed by the same code.

use crate::runtime::clock::Clock;
use crate::runtime::stats::LoopStats;

/// The loop's timing: absolute deadlines one period apart, sleep to just before each and spin
/// the rest, the period error of every wake-up recorded, and after a stall the swallowed
/// periods skipped (counted) — never a burst of late ticks. The one pacer: the control loop,
/// the bare reference loop of `tonus bench loop` (so both are timed by the same code),
/// `identify`, `tonus emulate`, `simulate` in real time and `tonus bench gui`.
#[derive(Debug)]
pub struct Pacer<C: Clock> {
    clock: C,
    period_secs: f64,
    spin_secs: f64,
    overrun_threshold_secs: f64,
    start_secs: f64,
    deadline_secs: f64,
    stats: LoopStats,
}

impl<C: Clock> Pacer<C> {
    /// A pacer at `period_secs` from now on `clock`; `spin_secs` before each deadline it stops
    /// sleeping and spins; a wake-up later than `overrun_threshold_secs` is an overrun.
    pub fn new(clock: C, period_secs: f64, spin_secs: f64, overrun_threshold_secs: f64) -> Self {
        let start_secs = clock.now_secs();
        Self {
            clock,
            period_secs,
            spin_secs,
            overrun_threshold_secs,
            start_secs,
            deadline_secs: start_secs,
            stats: LoopStats::default(),
        }
    }

    /// Starts the deadlines afresh from now (the loop's first tick is due at once).
    pub fn restart(&mut self) {
        self.start_secs = self.clock.now_secs();
        self.deadline_secs = self.start_secs;
    }

    /// Waits for the next deadline; returns the time since the start and the lateness, s.
    pub fn wait(&mut self) -> (f64, f64) {
        self.clock.sleep_until(self.deadline_secs, self.spin_secs);
        let now = self.clock.now_secs();
        let lateness = now - self.deadline_secs;
        self.stats.record(lateness);
        if lateness > self.overrun_threshold_secs {
            self.stats.overruns += 1;
        }
        if lateness >= self.period_secs {
            // Skip the periods the stall swallowed: never a burst of late ticks.
            let missed = (lateness / self.period_secs).floor();
            self.stats.missed_periods += missed as u64;
            if lateness > self.stats.worst_stall.1 {
                self.stats.worst_stall = (self.deadline_secs - self.start_secs, lateness);
            }
            self.deadline_secs += missed * self.period_secs;
        }
        self.deadline_secs += self.period_secs;
        (now - self.start_secs, lateness)
    }

    /// The timing statistics so far.
    pub const fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// Ends the pacing; its timing statistics.
    #[must_use]
    pub fn into_stats(self) -> LoopStats {
        self.stats
    }

    /// The period, s.
    pub const fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// The clock's present reading, s.
    pub fn clock_secs(&self) -> f64 {
        self.clock.now_secs()
    }
}

/// The bare reference loop: the same pacing as the control loop, doing nothing, for `ticks`
/// ticks.
pub fn run_bare<C: Clock>(clock: C, period_secs: f64, spin_secs: f64, ticks: u64) -> LoopStats {
    let mut pacer = Pacer::new(clock, period_secs, spin_secs, f64::INFINITY);
    for _ in 0..ticks {
        std::hint::black_box(pacer.wait());
    }
    pacer.stats
}
