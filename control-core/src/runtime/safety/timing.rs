//! Timing checks: a tick beyond the overrun bound or a run of overruns too long, and the
//! console's heartbeat.

use crate::runtime::safety::{SafetySupervisor, Trip, TripKind};

impl SafetySupervisor {
    /// Timing check of one tick that started `lateness_secs` after its deadline.
    ///
    /// # Errors
    /// The trip when the tick broke the overrun bound or ended a run of overruns too long, or
    /// an attached console fell silent.
    pub fn check_timing(&mut self, now_secs: f64, lateness_secs: f64) -> Result<(), Trip> {
        if let Some(t) = self.tripped {
            return Err(t);
        }
        let t = &self.timing;
        if lateness_secs > t.overrun_threshold_secs {
            if self.consecutive_overruns == 0 {
                self.first_overrun_secs = now_secs - lateness_secs;
            }
            self.consecutive_overruns += 1;
        } else {
            self.consecutive_overruns = 0;
        }
        if lateness_secs > t.overrun_bound_secs || self.consecutive_overruns >= t.max_consecutive_overruns {
            let kind = TripKind::DeadlineOverrun {
                lateness_secs,
                bound_secs: t.overrun_bound_secs,
                since_secs: self.first_overrun_secs,
                in_a_row: self.consecutive_overruns,
            };
            return Err(self.trip(Trip::new(now_secs, kind)));
        }
        if let Some(last) = self.heartbeat
            && now_secs - last > t.heartbeat_timeout_secs
        {
            let kind = TripKind::HeartbeatLost { silent_secs: now_secs - last, timeout_secs: t.heartbeat_timeout_secs };
            return Err(self.trip(Trip::new(now_secs, kind)));
        }
        Ok(())
    }
}
