//! Motion checks: the tip inside the workspace and slower than the speed limit.

use crate::device::DeviceFrame;
use crate::model::math::Vec2;
use crate::runtime::safety::{SafetySupervisor, Trip, TripKind};

impl SafetySupervisor {
    /// Workspace and tip speed.
    pub(super) fn check_motion(&mut self, now_secs: f64, f: &DeviceFrame, tip: Vec2) -> Result<(), Trip> {
        if !self.limits.workspace.contains(tip) {
            let w = &self.limits.workspace;
            let outside_m = (w.x_min_m - tip.x).max(tip.x - w.x_max_m).max(w.y_min_m - tip.y).max(tip.y - w.y_max_m);
            return Err(self.trip(Trip::new(now_secs, TripKind::WorkspaceLimit { outside_m })));
        }
        if let Some((last_tip, last_t)) = self.last_tip_m
            && f.t_secs > last_t
        {
            let speed_m_per_s = (tip - last_tip).norm() / (f.t_secs - last_t);
            let limit_m_per_s = self.limits.velocity_limit_m_per_s;
            if speed_m_per_s > limit_m_per_s {
                return Err(self.trip(Trip::new(now_secs, TripKind::VelocityLimit { speed_m_per_s, limit_m_per_s })));
            }
        }
        self.last_tip_m = Some((tip, f.t_secs));
        Ok(())
    }
}
