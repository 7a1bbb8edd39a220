//! Sensor checks: readings that are finite and within range, the handle force under its limit,
//! and encoders that are not frozen while the arm should be moving.

use crate::device::DeviceFrame;
use crate::model::math::Vec2Ext;
use crate::runtime::safety::{Motion, SafetySupervisor, SensorFault, TIME_EPSILON_SECS, Trip, TripKind};

impl SafetySupervisor {
    fn sensor_trip(&mut self, now_secs: f64, fault: SensorFault) -> Trip {
        self.trip(Trip::new(now_secs, TripKind::SensorInvalid(fault)))
    }

    /// Finite readings, the force within the sensor's range, then the force limit.
    pub(super) fn check_sensors(&mut self, now_secs: f64, f: &DeviceFrame) -> Result<(), Trip> {
        if !f.force_n.all_finite() {
            return Err(self.sensor_trip(now_secs, SensorFault::ForceNotFinite));
        }
        if !(f.joints.theta1_rad.is_finite() && f.joints.theta2_rad.is_finite()) {
            return Err(self.sensor_trip(now_secs, SensorFault::EncoderNotFinite));
        }
        if let Some(muscle) = f.pressures_pa.iter().position(|p| !p.is_finite()) {
            return Err(self.sensor_trip(now_secs, SensorFault::PressureNotFinite { muscle }));
        }
        let reading_n = f.force_n.x.abs().max(f.force_n.y.abs());
        if reading_n >= self.force_range_n {
            let range_n = self.force_range_n;
            return Err(self.sensor_trip(now_secs, SensorFault::ForceOutOfRange { reading_n, range_n }));
        }
        let force_n = f.force_n.norm();
        let limit_n = self.limits.force_limit_n;
        if force_n > limit_n {
            return Err(self.trip(Trip::new(now_secs, TripKind::ForceLimit { force_n, limit_n })));
        }
        Ok(())
    }

    /// A frozen encoder: bit-identical joints while the command travelled (or the target
    /// travelled and a hand pushed on the handle).
    pub(super) fn check_stuck_encoder(
        &mut self,
        now_secs: f64,
        previous_secs: f64,
        f: &DeviceFrame,
        previous: Option<&DeviceFrame>,
        motion: Motion,
    ) -> Result<(), Trip> {
        let same = previous.is_some_and(|p| p.joints == f.joints);
        match (same, self.frozen) {
            (false, _) => self.frozen = None,
            // Frozen since the previous frame, the last one that could have changed.
            (true, None) => self.frozen = Some((previous_secs, motion)),
            (true, Some((since_secs, start)))
                if now_secs - since_secs + TIME_EPSILON_SECS >= self.limits.stuck_encoder_secs =>
            {
                let travel_limit_m = self.limits.stuck_command_travel_m;
                let command_travel_m = (motion.command_m - start.command_m).norm();
                let target_travel_m = (motion.target_m - start.target_m).norm();
                let hand_force_n = f.force_n.norm();
                let fault = if command_travel_m > travel_limit_m {
                    SensorFault::EncoderStuck { since_secs, command_travel_m, travel_limit_m }
                } else if target_travel_m > travel_limit_m && hand_force_n >= self.limits.stuck_hand_force_n {
                    SensorFault::EncoderStuckUnderHand { since_secs, target_travel_m, travel_limit_m, hand_force_n }
                } else {
                    return Ok(());
                };
                return Err(self.sensor_trip(now_secs, fault));
            }
            (true, Some(_)) => {}
        }
        Ok(())
    }
}
