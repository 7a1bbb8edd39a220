//! The safety supervisor (SPEC §5): checked every tick, independent of any GUI, latched.
//!
//! A trip moves the robot to its safe state (every muscle at the configured low pressure),
//! is recorded with its cause, time and numbers, and stays until an explicit reset. The trip
//! record is `Copy` and holds numbers only, so tripping allocates nothing in the tick; its text
//! is made afterwards by [`Trip::detail`].

use crate::config::{RobotConfig, SafetyConfig, TimingConfig};
use crate::device::DeviceFrame;
use crate::model::math::{Vec2, Vec2Ext};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Why the supervisor tripped. The names (`snake_case`) are part of the CLI contract.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TripCause {
    /// The emergency stop (button, key, signal, command).
    EmergencyStop,
    /// Handle force above the limit.
    ForceLimit,
    /// Tip speed above the limit.
    VelocityLimit,
    /// Tip outside the workspace.
    WorkspaceLimit,
    /// A muscle pressure out of range or away from what its valve should deliver.
    PressureLimit,
    /// A sensor reads NaN, out of range, or is stuck.
    SensorInvalid,
    /// No fresh frame from the device within the link timeout.
    DeviceLinkLost,
    /// The loop ran late: one tick beyond the bound, or too many in a row.
    DeadlineOverrun,
    /// The attached GUI stopped sending heartbeats.
    HeartbeatLost,
}

impl TripCause {
    /// The cause's name (`force_limit`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::EmergencyStop => "emergency_stop",
            Self::ForceLimit => "force_limit",
            Self::VelocityLimit => "velocity_limit",
            Self::WorkspaceLimit => "workspace_limit",
            Self::PressureLimit => "pressure_limit",
            Self::SensorInvalid => "sensor_invalid",
            Self::DeviceLinkLost => "device_link_lost",
            Self::DeadlineOverrun => "deadline_overrun",
            Self::HeartbeatLost => "heartbeat_lost",
        }
    }

    /// The cause in plain words, for the therapist.
    #[must_use]
    pub const fn plain_words(self) -> &'static str {
        match self {
            Self::EmergencyStop => "emergency stop pressed",
            Self::ForceLimit => "the force at the handle was too high",
            Self::VelocityLimit => "the arm moved too fast",
            Self::WorkspaceLimit => "the arm left the allowed workspace",
            Self::PressureLimit => "a muscle pressure went wrong (valve fault or limit)",
            Self::SensorInvalid => "a sensor gave impossible readings",
            Self::DeviceLinkLost => "the robot stopped answering",
            Self::DeadlineOverrun => "the control loop ran late",
            Self::HeartbeatLost => "the console stopped responding",
        }
    }
}

impl fmt::Display for TripCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which reading a `SensorInvalid` trip is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SensorFault {
    /// Not applicable.
    None,
    /// The force sensor read NaN or infinity.
    ForceNotFinite,
    /// The force sensor read at or beyond its range.
    ForceOutOfRange,
    /// An encoder read NaN or infinity.
    EncoderNotFinite,
    /// The encoders did not change while the command moved.
    EncoderStuck,
    /// The encoders did not change while the target moved and a hand pushed on the handle.
    EncoderStuckUnderHand,
    /// A pressure sensor read NaN or infinity.
    PressureNotFinite,
}

/// Where the arm is asked to be this tick: the evidence that it should be moving, for the
/// frozen-encoder check.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// The controller's commanded tip position, m.
    pub command_m: Vec2,
    /// The exercise target the patient follows, m.
    pub target_m: Vec2,
}

impl Motion {
    /// Nothing asked to move: command and target at `at_m`.
    #[must_use]
    pub const fn still(at_m: Vec2) -> Self {
        Self { command_m: at_m, target_m: at_m }
    }
}

/// A trip: cause, time and the numbers behind it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trip {
    /// Cause.
    pub cause: TripCause,
    /// Loop time of the trip, s.
    pub at_secs: f64,
    /// The offending value (force N, speed m/s, lateness s, silence s, pressure Pa, …).
    pub value: f64,
    /// The limit it broke, same unit.
    pub limit: f64,
    /// Which muscle (pressure trips) or axis, where it applies.
    pub index: Option<usize>,
    /// Which reading, for sensor trips.
    pub sensor: SensorFault,
    /// For timing and stuck-encoder trips: when the condition began, s of loop time.
    pub since_secs: f64,
    /// For pressure trips: the measured pressure, Pa; for a frozen encoder under a hand: the
    /// handle force, N.
    pub reading: f64,
}

impl Trip {
    fn new(cause: TripCause, at_secs: f64, value: f64, limit: f64) -> Self {
        Self {
            cause,
            at_secs,
            value,
            limit,
            index: None,
            sensor: SensorFault::None,
            since_secs: at_secs,
            reading: f64::NAN,
        }
    }

    /// What happened, in words with the numbers (made outside the tick: it allocates).
    #[must_use]
    pub fn detail(&self) -> String {
        let (v, l) = (self.value, self.limit);
        match self.cause {
            TripCause::EmergencyStop => {
                format!("pressed at {:.3} s; the muscles were vented to the safe pressure", self.at_secs)
            }
            TripCause::ForceLimit => format!("handle force {v:.1} N above the {l:.1} N limit"),
            TripCause::VelocityLimit => format!("tip speed {v:.3} m/s above the {l:.3} m/s limit"),
            TripCause::WorkspaceLimit => format!("tip {:.1} mm outside the workspace", v * 1e3),
            TripCause::PressureLimit => format!(
                "muscle {} pressure {:.0} kPa is {:.0} kPa from what its valve should deliver (tolerance {:.0} kPa)",
                muscle_name(self.index.unwrap_or(0)),
                self.reading / 1e3,
                v / 1e3,
                l / 1e3
            ),
            TripCause::SensorInvalid => match self.sensor {
                SensorFault::ForceNotFinite => "force sensor reads NaN".into(),
                SensorFault::ForceOutOfRange => format!("force sensor reads {v:.1} N, at or beyond its {l:.0} N range"),
                SensorFault::EncoderNotFinite => "encoder reads NaN".into(),
                SensorFault::EncoderStuck => format!(
                    "encoders unchanged for {:.0} ms while the command moved {:.2} mm",
                    (self.at_secs - self.since_secs) * 1e3,
                    v * 1e3
                ),
                SensorFault::EncoderStuckUnderHand => format!(
                    "encoders unchanged for {:.0} ms while the target moved {:.2} mm and the hand pushed {:.1} N",
                    (self.at_secs - self.since_secs) * 1e3,
                    v * 1e3,
                    self.reading
                ),
                SensorFault::PressureNotFinite => {
                    format!("pressure sensor {} reads NaN", muscle_name(self.index.unwrap_or(0)))
                }
                SensorFault::None => "invalid sensor reading".into(),
            },
            TripCause::DeviceLinkLost => {
                format!("no fresh frame from the device for {:.1} ms (timeout {:.1} ms)", v * 1e3, l * 1e3)
            }
            TripCause::DeadlineOverrun => format!(
                "stall: the loop started a tick {:.1} ms late at {:.3} s (bound {:.1} ms); overruns in a row: {}",
                v * 1e3,
                self.since_secs,
                l * 1e3,
                self.index.unwrap_or(1)
            ),
            TripCause::HeartbeatLost => {
                format!("no heartbeat from the console for {:.0} ms (timeout {:.0} ms)", v * 1e3, l * 1e3)
            }
        }
    }
}

/// Slack for comparing loop times that are sums of periods, s.
const TIME_EPSILON_SECS: f64 = 1e-9;

/// Name of muscle `i` in `[1+, 1−, 2+, 2−, 3+, 3−]` order.
#[must_use]
pub const fn muscle_name(i: usize) -> &'static str {
    match i {
        0 => "shoulder flexor",
        1 => "shoulder extensor",
        2 => "elbow flexor",
        3 => "elbow extensor",
        4 => "bi-articular flexor",
        _ => "bi-articular extensor",
    }
}

/// The supervisor.
#[derive(Clone, Debug)]
pub struct SafetySupervisor {
    limits: SafetyConfig,
    timing: TimingConfig,
    force_range_n: f64,
    max_pressure_pa: f64,
    valve_alpha_per_sec: f64,
    tripped: Option<Trip>,
    last_fresh_secs: f64,
    last_frame: Option<DeviceFrame>,
    last_tip_m: Option<(Vec2, f64)>,
    /// The valve model's pressure band `[low, high]`: the first-order valve fed with the
    /// lowest and the highest command the valves may have had (one value when the device
    /// applies each command as it is written).
    expected_pa: Option<[[f64; 6]; 2]>,
    /// Since when the encoders read the same, and the command and target then.
    frozen: Option<(f64, Motion)>,
    consecutive_overruns: u32,
    first_overrun_secs: f64,
    heartbeat: Option<f64>,
}

impl SafetySupervisor {
    /// A supervisor with the robot's limits and timing rules, starting at loop time `now_secs`.
    #[must_use]
    pub fn new(robot: &RobotConfig, now_secs: f64) -> Self {
        Self {
            limits: robot.safety,
            timing: robot.timing,
            force_range_n: robot.sensors.force_range_n,
            max_pressure_pa: robot.muscles.max_pressure_pa,
            valve_alpha_per_sec: 1.0 / robot.muscles.valve_time_constant_secs,
            tripped: None,
            last_fresh_secs: now_secs,
            last_frame: None,
            last_tip_m: None,
            expected_pa: None,
            frozen: None,
            consecutive_overruns: 0,
            first_overrun_secs: now_secs,
            heartbeat: None,
        }
    }

    /// The latched trip, if any.
    #[must_use]
    pub const fn tripped(&self) -> Option<Trip> {
        self.tripped
    }

    /// The safe state's pressure for every muscle, Pa.
    #[must_use]
    pub const fn safe_pressures_pa(&self) -> [f64; 6] {
        [self.limits.safe_pressure_pa; 6]
    }

    fn trip(&mut self, t: Trip) -> Trip {
        *self.tripped.get_or_insert(t)
    }

    /// Latches an emergency stop.
    pub fn emergency_stop(&mut self, now_secs: f64) -> Trip {
        self.trip(Trip::new(TripCause::EmergencyStop, now_secs, 0.0, 0.0))
    }

    /// Clears a latched trip (an explicit reset). The checks start afresh at `now_secs`.
    pub fn reset(&mut self, now_secs: f64) {
        self.tripped = None;
        self.last_fresh_secs = now_secs;
        self.last_tip_m = None;
        self.expected_pa = None;
        self.frozen = None;
        self.consecutive_overruns = 0;
        if self.heartbeat.is_some() {
            self.heartbeat = Some(now_secs);
        }
    }

    /// From now on a console is attached and must send heartbeats.
    pub const fn require_heartbeat(&mut self, now_secs: f64) {
        self.heartbeat = Some(now_secs);
    }

    /// A heartbeat from the console.
    pub const fn heartbeat(&mut self, now_secs: f64) {
        if self.heartbeat.is_some() {
            self.heartbeat = Some(now_secs);
        }
    }

    /// Timing check of one tick that started `lateness_secs` after its deadline.
    ///
    /// # Errors
    /// The trip when the tick broke the overrun bound or ended a run of overruns too long.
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
            let mut trip = Trip::new(TripCause::DeadlineOverrun, now_secs, lateness_secs, t.overrun_bound_secs);
            trip.since_secs = self.first_overrun_secs;
            trip.index = Some(self.consecutive_overruns as usize);
            return Err(self.trip(trip));
        }
        if let Some(last) = self.heartbeat
            && now_secs - last > t.heartbeat_timeout_secs
        {
            return Err(self.trip(Trip::new(
                TripCause::HeartbeatLost,
                now_secs,
                now_secs - last,
                t.heartbeat_timeout_secs,
            )));
        }
        Ok(())
    }

    /// Checks one read: `frame` is `None` when no fresh frame came, with `tip_m` the tip
    /// position of its joints; `commanded_pa` the valve commands of the last tick (the frame's
    /// own `command_range_pa` takes precedence); `motion` the last command and target.
    ///
    /// # Errors
    /// The trip, when a limit is broken (or one is latched).
    pub fn check_frame(
        &mut self,
        now_secs: f64,
        frame: Option<(&DeviceFrame, Vec2)>,
        commanded_pa: Option<&[f64; 6]>,
        motion: Motion,
    ) -> Result<(), Trip> {
        if let Some(t) = self.tripped {
            return Err(t);
        }
        let fresh = frame.filter(|(f, _)| self.last_frame.is_none_or(|l| f.seq > l.seq));
        let Some((&f, tip)) = fresh else {
            let silent = now_secs - self.last_fresh_secs;
            // The epsilon keeps a silence of exactly the timeout (in floating point) within it.
            if silent > self.timing.link_timeout_secs + TIME_EPSILON_SECS {
                return Err(self.trip(Trip::new(
                    TripCause::DeviceLinkLost,
                    now_secs,
                    silent,
                    self.timing.link_timeout_secs,
                )));
            }
            return Ok(());
        };
        let dt_device = self.last_frame.map_or(0.0, |l| f.t_secs - l.t_secs);
        let previous_fresh_secs = self.last_fresh_secs;
        self.last_fresh_secs = now_secs;
        let previous = self.last_frame.replace(f);
        // Sensor sanity first: nothing else means anything with a broken sensor.
        self.check_sensors(now_secs, &f)?;
        self.check_stuck_encoder(now_secs, previous_fresh_secs, &f, previous.as_ref(), motion)?;
        self.check_motion(now_secs, &f, tip)?;
        self.check_pressures(now_secs, &f, commanded_pa, dt_device)
    }

    fn sensor_trip(&mut self, now_secs: f64, s: SensorFault, value: f64, limit: f64) -> Trip {
        let mut t = Trip::new(TripCause::SensorInvalid, now_secs, value, limit);
        t.sensor = s;
        self.trip(t)
    }

    fn check_sensors(&mut self, now_secs: f64, f: &DeviceFrame) -> Result<(), Trip> {
        if !f.force_n.all_finite() {
            return Err(self.sensor_trip(now_secs, SensorFault::ForceNotFinite, f64::NAN, self.force_range_n));
        }
        if !(f.joints.theta1_rad.is_finite() && f.joints.theta2_rad.is_finite()) {
            return Err(self.sensor_trip(now_secs, SensorFault::EncoderNotFinite, f64::NAN, 0.0));
        }
        if let Some(i) = f.pressures_pa.iter().position(|p| !p.is_finite()) {
            let mut t = Trip::new(TripCause::SensorInvalid, now_secs, f64::NAN, 0.0);
            t.sensor = SensorFault::PressureNotFinite;
            t.index = Some(i);
            return Err(self.trip(t));
        }
        let axis_max = f.force_n.x.abs().max(f.force_n.y.abs());
        if axis_max >= self.force_range_n {
            return Err(self.sensor_trip(now_secs, SensorFault::ForceOutOfRange, axis_max, self.force_range_n));
        }
        let force = f.force_n.norm();
        if force > self.limits.force_limit_n {
            return Err(self.trip(Trip::new(TripCause::ForceLimit, now_secs, force, self.limits.force_limit_n)));
        }
        Ok(())
    }

    /// A frozen encoder: bit-identical joints while the command travelled.
    fn check_stuck_encoder(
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
            (true, Some((since, start))) if now_secs - since + TIME_EPSILON_SECS >= self.limits.stuck_encoder_secs => {
                let travel = self.limits.stuck_command_travel_m;
                let command = (motion.command_m - start.command_m).norm();
                let target = (motion.target_m - start.target_m).norm();
                let hand = f.force_n.norm();
                let (sensor, value) = if command > travel {
                    (SensorFault::EncoderStuck, command)
                } else if target > travel && hand >= self.limits.stuck_hand_force_n {
                    (SensorFault::EncoderStuckUnderHand, target)
                } else {
                    return Ok(());
                };
                let mut t = Trip::new(TripCause::SensorInvalid, now_secs, value, travel);
                t.sensor = sensor;
                t.since_secs = since;
                t.reading = hand;
                return Err(self.trip(t));
            }
            (true, Some(_)) => {}
        }
        Ok(())
    }

    /// Workspace and tip speed.
    fn check_motion(&mut self, now_secs: f64, f: &DeviceFrame, tip: Vec2) -> Result<(), Trip> {
        if !self.limits.workspace.contains(tip) {
            let w = &self.limits.workspace;
            let outside = (w.x_min_m - tip.x).max(tip.x - w.x_max_m).max(w.y_min_m - tip.y).max(tip.y - w.y_max_m);
            return Err(self.trip(Trip::new(TripCause::WorkspaceLimit, now_secs, outside, 0.0)));
        }
        if let Some((last_tip, last_t)) = self.last_tip_m
            && f.t_secs > last_t
        {
            let speed = (tip - last_tip).norm() / (f.t_secs - last_t);
            if speed > self.limits.velocity_limit_m_per_s {
                return Err(self.trip(Trip::new(
                    TripCause::VelocityLimit,
                    now_secs,
                    speed,
                    self.limits.velocity_limit_m_per_s,
                )));
            }
        }
        self.last_tip_m = Some((tip, f.t_secs));
        Ok(())
    }

    /// Pressures within the supply range, and close to the valve model's expectation. The
    /// model is a band: a first-order valve fed with the lowest and one fed with the highest
    /// command the device may have applied since the last frame. A first-order lag keeps its
    /// output between those two (it is monotone in its input), so a pressure outside the band
    /// by more than the tolerance is the valve's fault, not the link's timing.
    fn check_pressures(
        &mut self,
        now_secs: f64,
        f: &DeviceFrame,
        commanded_pa: Option<&[f64; 6]>,
        dt_device: f64,
    ) -> Result<(), Trip> {
        let tol = self.limits.pressure_tracking_tolerance_pa;
        if let Some(i) = f.pressures_pa.iter().position(|&p| p < -tol || p > self.max_pressure_pa + tol) {
            let mut t = Trip::new(TripCause::PressureLimit, now_secs, f.pressures_pa[i], self.max_pressure_pa);
            t.index = Some(i);
            t.reading = f.pressures_pa[i];
            return Err(self.trip(t));
        }
        let band = f.command_range_pa.or_else(|| commanded_pa.map(|c| [*c, *c]));
        match (self.expected_pa.as_mut(), band) {
            (Some([low, high]), Some([cmd_low, cmd_high])) => {
                let a = (self.valve_alpha_per_sec * dt_device.max(0.0)).min(1.0);
                let (mut worst, mut worst_off) = (0, 0.0);
                for i in 0..6 {
                    low[i] += (cmd_low[i] - low[i]) * a;
                    high[i] += (cmd_high[i] - high[i]) * a;
                    let p = f.pressures_pa[i];
                    let off = (low[i] - p).max(p - high[i]).max(0.0);
                    if off > worst_off {
                        (worst, worst_off) = (i, off);
                    }
                }
                if worst_off > tol {
                    let mut t = Trip::new(TripCause::PressureLimit, now_secs, worst_off, tol);
                    t.index = Some(worst);
                    t.reading = f.pressures_pa[worst];
                    return Err(self.trip(t));
                }
            }
            _ => self.expected_pa = Some([f.pressures_pa; 2]),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::kinematics::JointAngles;

    fn robot() -> RobotConfig {
        RobotConfig::simulator_default()
    }

    fn frame(seq: u64, t: f64, joints: JointAngles) -> DeviceFrame {
        DeviceFrame {
            seq,
            t_secs: t,
            joints,
            force_n: Vec2::zeros(),
            pressures_pa: [200_000.0; 6],
            command_range_pa: None,
        }
    }

    fn tip_of(f: &DeviceFrame) -> Vec2 {
        robot().arm.forward(f.joints)
    }

    #[allow(clippy::unnecessary_wraps)] // shaped like the argument it stands for
    fn with_tip(f: &DeviceFrame) -> Option<(&DeviceFrame, Vec2)> {
        Some((f, tip_of(f)))
    }

    fn home() -> JointAngles {
        let r = robot();
        r.arm.inverse(r.rest_tip_m, r.elbow, 0.1).expect("home")
    }

    #[test]
    fn force_limit_trips_and_latches_until_reset() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut f = frame(1, 0.0, home());
        s.check_frame(0.0, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect("ok");
        f.seq = 2;
        f.t_secs = 0.001;
        f.force_n = Vec2::new(0.0, 61.0);
        let t = s.check_frame(0.001, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect_err("trip");
        assert_eq!(t.cause, TripCause::ForceLimit);
        assert!(t.detail().contains("61.0 N"));
        // Latched: a good frame does not clear it.
        f.seq = 3;
        f.force_n = Vec2::zeros();
        assert_eq!(
            s.check_frame(0.002, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros()))
                .expect_err("latched")
                .cause,
            TripCause::ForceLimit
        );
        assert_eq!(s.check_timing(0.002, 0.0).expect_err("latched").cause, TripCause::ForceLimit);
        s.reset(0.003);
        f.seq = 4;
        s.check_frame(0.003, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect("clear after reset");
    }

    #[test]
    fn link_loss_after_the_timeout_and_not_before() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        s.check_frame(0.0, with_tip(&frame(1, 0.0, home())), None, Motion::still(Vec2::zeros())).expect("ok");
        let timeout = r.timing.link_timeout_secs;
        s.check_frame(timeout - 0.001, None, None, Motion::still(Vec2::zeros())).expect("still within the timeout");
        // A repeated (stale) frame is no fresh frame.
        s.check_frame(timeout, with_tip(&frame(1, 0.0, home())), None, Motion::still(Vec2::zeros()))
            .expect("stale but within");
        let t = s
            .check_frame(timeout + 0.001, with_tip(&frame(1, 0.0, home())), None, Motion::still(Vec2::zeros()))
            .expect_err("lost");
        assert_eq!(t.cause, TripCause::DeviceLinkLost);
    }

    #[test]
    fn nan_and_out_of_range_sensors_trip_as_sensor_invalid() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut f = frame(1, 0.0, home());
        f.force_n = Vec2::new(f64::NAN, 0.0);
        let t = s.check_frame(0.0, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect_err("nan");
        assert_eq!((t.cause, t.sensor), (TripCause::SensorInvalid, SensorFault::ForceNotFinite));
        let mut s = SafetySupervisor::new(&r, 0.0);
        f.force_n = Vec2::new(250.0, 0.0);
        let t = s.check_frame(0.0, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect_err("range");
        assert_eq!((t.cause, t.sensor), (TripCause::SensorInvalid, SensorFault::ForceOutOfRange));
    }

    #[test]
    fn stuck_encoder_under_a_hand_needs_target_travel_and_a_push() {
        // The active stages: the command stands still, the target moves 4 mm/s and the patient
        // moves the arm after it. Encoders frozen under a 1 N push trip at 100 ms; with only
        // 0.2 N on the handle (nobody holding it: the arm may rest) they never do.
        let r = robot();
        let q = home();
        let run = |push_n: f64| {
            let mut s = SafetySupervisor::new(&r, 0.0);
            for i in 0..500_u32 {
                let t = f64::from(i) * 0.001;
                let mut f = frame(u64::from(i) + 1, t, q);
                f.force_n = Vec2::new(0.0, push_n);
                let motion = Motion { command_m: Vec2::zeros(), target_m: Vec2::new(0.0, 0.004 * t) };
                if let Err(trip) = s.check_frame(t, Some((&f, tip_of(&f))), None, motion) {
                    return Some((t, trip));
                }
            }
            None
        };
        let (at, trip) = run(1.0).expect("frozen under a hand");
        assert!((0.0995..=0.1005).contains(&at), "detected at {at} s");
        assert_eq!((trip.cause, trip.sensor), (TripCause::SensorInvalid, SensorFault::EncoderStuckUnderHand));
        assert!(trip.detail().contains("target moved") && trip.detail().contains("1.0 N"), "{}", trip.detail());
        assert!(run(0.2).is_none());
    }

    #[test]
    fn stuck_encoder_needs_both_silence_and_command_travel() {
        let r = robot();
        let q = home();
        // Still encoders with a still command: fine for ever.
        let mut s = SafetySupervisor::new(&r, 0.0);
        for i in 0..500_u32 {
            let t = f64::from(i) * 0.001;
            s.check_frame(t, with_tip(&frame(u64::from(i) + 1, t, q)), None, Motion::still(Vec2::zeros()))
                .expect("still is fine");
        }
        // Still encoders while the command moves 4 mm/s: trips once 100 ms have passed.
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut tripped_at = None;
        for i in 0..500_u32 {
            let t = f64::from(i) * 0.001;
            if let Err(trip) = s.check_frame(
                t,
                with_tip(&frame(u64::from(i) + 1, t, q)),
                None,
                Motion::still(Vec2::new(0.0, 0.004 * t)),
            ) {
                assert_eq!((trip.cause, trip.sensor), (TripCause::SensorInvalid, SensorFault::EncoderStuck));
                tripped_at = Some(t);
                break;
            }
        }
        let at = tripped_at.expect("stuck encoder detected");
        assert!((0.0995..=0.1005).contains(&at), "detected at {at} s");
    }

    #[test]
    fn overrun_bound_and_runs_of_overruns() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        s.check_timing(1.0, r.timing.overrun_bound_secs * 0.9).expect("under the bound");
        let t = s.check_timing(2.0, r.timing.overrun_bound_secs * 1.1).expect_err("over the bound");
        assert_eq!(t.cause, TripCause::DeadlineOverrun);
        assert!(t.detail().contains("stall"), "{}", t.detail());
        let mut s = SafetySupervisor::new(&r, 0.0);
        let late = r.timing.overrun_threshold_secs * 2.0;
        let n = r.timing.max_consecutive_overruns;
        for i in 1..n {
            s.check_timing(f64::from(i) * 0.001, late).expect("not yet");
        }
        assert_eq!(s.check_timing(f64::from(n) * 0.001, late).expect_err("run").cause, TripCause::DeadlineOverrun);
    }

    #[test]
    fn heartbeat_only_when_required() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        s.check_timing(100.0, 0.0).expect("no console attached");
        s.require_heartbeat(100.0);
        s.heartbeat(100.5);
        s.check_timing(101.4, 0.0).expect("fresh heartbeat");
        assert_eq!(s.check_timing(101.6, 0.0).expect_err("lost").cause, TripCause::HeartbeatLost);
    }

    #[test]
    fn a_pressure_that_leaves_its_valve_model_trips() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let cmd = [200_000.0; 6];
        let mut f = frame(1, 0.0, home());
        s.check_frame(0.0, Some((&f, tip_of(&f))), Some(&cmd), Motion::still(Vec2::zeros())).expect("first");
        f.seq = 2;
        f.t_secs = 0.001;
        f.pressures_pa[0] = 240_000.0;
        let t =
            s.check_frame(0.001, Some((&f, tip_of(&f))), Some(&cmd), Motion::still(Vec2::zeros())).expect_err("valve");
        assert_eq!((t.cause, t.index), (TripCause::PressureLimit, Some(0)));
        assert!(t.detail().contains("shoulder flexor"), "{}", t.detail());
    }

    /// Frames of a device whose valves got a step from 285 to 540 kPa, written by the PC at
    /// tick 1 but applied by the device only from tick `late` on; whether the frames report
    /// the commands applied, and which tick (if any) tripped.
    fn late_step(late: u32, reported: bool, jam_at: Option<u32>) -> Option<(u32, Trip)> {
        let r = robot();
        let a = 0.001 / r.muscles.valve_time_constant_secs;
        let (before, after) = ([285_000.0; 6], [540_000.0; 6]);
        let applied = |k: u32| if k >= late { after } else { before };
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut p = before;
        for k in 0..100 {
            if k > 0 {
                for (p, cmd) in p.iter_mut().zip(applied(k)) {
                    *p += (cmd - *p) * a;
                }
            }
            if jam_at.is_some_and(|j| k >= j) {
                p[0] = 600_000.0;
            }
            let mut f = frame(u64::from(k) + 1, f64::from(k) * 0.001, home());
            f.pressures_pa = p;
            if reported && k > 0 {
                let (x, y) = (applied(k - 1)[0], applied(k)[0]);
                f.command_range_pa = Some([[x.min(y); 6], [x.max(y); 6]]);
            }
            let written = if k >= 1 { after } else { before };
            if let Err(t) = s.check_frame(
                f64::from(k) * 0.001,
                Some((&f, tip_of(&f))),
                Some(&written),
                Motion::still(Vec2::zeros()),
            ) {
                return Some((k, t));
            }
        }
        None
    }

    #[test]
    fn a_late_command_is_no_valve_fault_when_the_device_says_what_it_applied() {
        // On time, nothing trips either way.
        assert!(late_step(1, false, None).is_none() && late_step(1, true, None).is_none());
        // 5 ms late: the model fed with what the PC wrote runs ahead of the valve by
        // 255 kPa × (1 − 0.95⁵) ≈ 58 kPa, over the 30 kPa tolerance: a false valve fault.
        let (_, t) = late_step(6, false, None).expect("a false trip without acknowledgements");
        assert_eq!(t.cause, TripCause::PressureLimit);
        // With the range of commands the device applied, the band follows the valve.
        assert!(late_step(6, true, None).is_none());
        assert!(late_step(40, true, None).is_none());
        // And a valve jammed open still trips at once (600 kPa is 60 kPa over the band's top).
        let (k, t) = late_step(6, true, Some(50)).expect("the jam trips");
        assert_eq!((k, t.cause, t.index), (50, TripCause::PressureLimit, Some(0)));
    }

    #[test]
    fn cause_names_are_the_contract() {
        let names = [
            TripCause::EmergencyStop,
            TripCause::ForceLimit,
            TripCause::VelocityLimit,
            TripCause::WorkspaceLimit,
            TripCause::PressureLimit,
            TripCause::SensorInvalid,
            TripCause::DeviceLinkLost,
            TripCause::DeadlineOverrun,
            TripCause::HeartbeatLost,
        ]
        .map(TripCause::name);
        assert_eq!(
            names,
            [
                "emergency_stop",
                "force_limit",
                "velocity_limit",
                "workspace_limit",
                "pressure_limit",
                "sensor_invalid",
                "device_link_lost",
                "deadline_overrun",
                "heartbeat_lost"
            ]
        );
    }
}
