//! The safety supervisor (SPEC §5): checked every tick, independent of any GUI, latched.
//!
//! A trip moves the robot to its safe state (every muscle at the configured low pressure),
//! is recorded with its cause, time and numbers, and stays until an explicit reset. The trip
//! record ([`trip`]) is `Copy` and holds numbers only, so tripping allocates nothing in the
//! tick; its text is made afterwards by [`Trip::detail`]. The checks come in families, one file
//! each: `timing` (overruns, heartbeat), `sensors` (sanity, force limit, frozen encoders),
//! `motion` (workspace, tip speed) and `pressures` (supply range, valve model).

mod motion;
mod pressures;
mod sensors;
mod timing;
pub mod trip;

pub use trip::{PressureFault, SensorFault, Trip, TripCause, TripKind, muscle_name};

use crate::config::{RobotConfig, SafetyConfig, TimingConfig};
use crate::control::filter::LagGain;
use crate::device::DeviceFrame;
use crate::model::math::Vec2;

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

/// Slack for comparing loop times that are sums of periods, s.
const TIME_EPSILON_SECS: f64 = 1e-9;

/// The supervisor.
#[derive(Clone, Debug)]
pub struct SafetySupervisor {
    limits: SafetyConfig,
    timing: TimingConfig,
    force_range_n: f64,
    max_pressure_pa: f64,
    /// The valve model's step gain (a first-order lag at the valves' time constant).
    valve_gain: LagGain,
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
    /// A frame said the device follows the commands (not in its own safe state) since the
    /// start or the last reset: a safe state after that is the device's watchdog.
    device_followed: bool,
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
            valve_gain: LagGain::new(1.0 / robot.muscles.valve_time_constant_secs),
            tripped: None,
            last_fresh_secs: now_secs,
            last_frame: None,
            last_tip_m: None,
            expected_pa: None,
            frozen: None,
            consecutive_overruns: 0,
            first_overrun_secs: now_secs,
            heartbeat: None,
            device_followed: false,
        }
    }

    /// The latched trip, if any.
    #[must_use]
    pub const fn tripped(&self) -> Option<Trip> {
        self.tripped
    }

    /// The longest silence of the device the supervisor allows, s.
    #[must_use]
    pub const fn link_timeout_secs(&self) -> f64 {
        self.timing.link_timeout_secs
    }

    /// The safe state's pressure for every muscle, Pa.
    #[must_use]
    pub const fn safe_pressures_pa(&self) -> [f64; 6] {
        [self.limits.safe_pressure_pa; 6]
    }

    /// Latches `t` unless a trip is latched already; the latched trip.
    fn trip(&mut self, t: Trip) -> Trip {
        *self.tripped.get_or_insert(t)
    }

    /// Latches an emergency stop.
    pub fn emergency_stop(&mut self, now_secs: f64) -> Trip {
        self.trip(Trip::new(now_secs, TripKind::EmergencyStop))
    }

    /// Clears a latched trip (an explicit reset). The checks start afresh at `now_secs`.
    pub fn reset(&mut self, now_secs: f64) {
        self.tripped = None;
        self.last_fresh_secs = now_secs;
        self.last_tip_m = None;
        self.expected_pa = None;
        self.frozen = None;
        self.consecutive_overruns = 0;
        self.device_followed = false;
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
                let timeout_secs = self.timing.link_timeout_secs;
                return Err(
                    self.trip(Trip::new(now_secs, TripKind::DeviceLinkLost { silent_secs: silent, timeout_secs }))
                );
            }
            return Ok(());
        };
        let dt_device = self.last_frame.map_or(0.0, |l| f.t_secs - l.t_secs);
        let previous_fresh_secs = self.last_fresh_secs;
        self.last_fresh_secs = now_secs;
        let previous = self.last_frame.replace(f);
        // The device left the commands by itself: nothing it measures is under control.
        if f.device_safe_state && self.device_followed {
            return Err(self.trip(Trip::new(now_secs, TripKind::DeviceSafeState)));
        }
        self.device_followed |= !f.device_safe_state;
        // Sensor sanity first: nothing else means anything with a broken sensor.
        self.check_sensors(now_secs, &f)?;
        self.check_stuck_encoder(now_secs, previous_fresh_secs, &f, previous.as_ref(), motion)?;
        self.check_motion(now_secs, &f, tip)?;
        self.check_pressures(now_secs, &f, commanded_pa, dt_device)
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
            device_safe_state: false,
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
        assert_eq!(t.cause(), TripCause::ForceLimit);
        assert!(t.detail().contains("61.0 N"));
        // Latched: a good frame does not clear it.
        f.seq = 3;
        f.force_n = Vec2::zeros();
        assert_eq!(
            s.check_frame(0.002, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros()))
                .expect_err("latched")
                .cause(),
            TripCause::ForceLimit
        );
        assert_eq!(s.check_timing(0.002, 0.0).expect_err("latched").cause(), TripCause::ForceLimit);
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
        assert_eq!(t.cause(), TripCause::DeviceLinkLost);
    }

    #[test]
    fn the_device_s_own_safe_state_after_it_followed_trips_as_link_lost_naming_it() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let still = Motion::still(Vec2::zeros());
        // At the start the device is in its safe state until the first command reaches it.
        let mut f = frame(1, 0.0, home());
        f.device_safe_state = true;
        s.check_frame(0.0, with_tip(&f), None, still).expect("not yet following: no trip");
        let mut f = frame(2, 0.001, home());
        s.check_frame(0.001, with_tip(&f), None, still).expect("following");
        // Then its watchdog sends it to its safe state: the trip names that.
        f.seq = 3;
        f.device_safe_state = true;
        let t = s.check_frame(0.002, with_tip(&f), None, still).expect_err("the device left the commands");
        assert_eq!((t.cause(), t.kind), (TripCause::DeviceLinkLost, TripKind::DeviceSafeState));
        assert!(t.detail().contains("the device's own watchdog put it in its safe state"), "{}", t.detail());
        // After a reset the device is in its safe state again until the commands reach it.
        s.reset(0.003);
        f.seq = 4;
        s.check_frame(0.003, with_tip(&f), None, still).expect("not following since the reset");
    }

    #[test]
    fn nan_and_out_of_range_sensors_trip_as_sensor_invalid() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut f = frame(1, 0.0, home());
        f.force_n = Vec2::new(f64::NAN, 0.0);
        let t = s.check_frame(0.0, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect_err("nan");
        assert_eq!(t.kind, TripKind::SensorInvalid(SensorFault::ForceNotFinite));
        assert_eq!(t.cause(), TripCause::SensorInvalid);
        let mut s = SafetySupervisor::new(&r, 0.0);
        f.force_n = Vec2::new(250.0, 0.0);
        let t = s.check_frame(0.0, Some((&f, tip_of(&f))), None, Motion::still(Vec2::zeros())).expect_err("range");
        assert_eq!(
            t.kind,
            TripKind::SensorInvalid(SensorFault::ForceOutOfRange {
                reading_n: 250.0,
                range_n: r.sensors.force_range_n
            })
        );
        assert_eq!(t.cause(), TripCause::SensorInvalid);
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
        assert!(matches!(trip.kind, TripKind::SensorInvalid(SensorFault::EncoderStuckUnderHand { .. })), "{trip:?}");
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
                assert!(matches!(trip.kind, TripKind::SensorInvalid(SensorFault::EncoderStuck { .. })), "{trip:?}");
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
        assert_eq!(t.cause(), TripCause::DeadlineOverrun);
        assert!(t.detail().contains("stall"), "{}", t.detail());
        let mut s = SafetySupervisor::new(&r, 0.0);
        let late = r.timing.overrun_threshold_secs * 2.0;
        let n = r.timing.max_consecutive_overruns;
        for i in 1..n {
            s.check_timing(f64::from(i) * 0.001, late).expect("not yet");
        }
        assert_eq!(s.check_timing(f64::from(n) * 0.001, late).expect_err("run").cause(), TripCause::DeadlineOverrun);
    }

    #[test]
    fn heartbeat_only_when_required() {
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        s.check_timing(100.0, 0.0).expect("no console attached");
        s.require_heartbeat(100.0);
        s.heartbeat(100.5);
        s.check_timing(101.4, 0.0).expect("fresh heartbeat");
        assert_eq!(s.check_timing(101.6, 0.0).expect_err("lost").cause(), TripCause::HeartbeatLost);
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
        assert!(matches!(t.kind, TripKind::PressureLimit { muscle: 0, .. }), "{t:?}");
        assert!(t.detail().contains("shoulder flexor"), "{}", t.detail());
    }

    #[test]
    fn a_pressure_beyond_the_supply_range_says_so() {
        // 640 kPa in the elbow flexor: 40 kPa over the 600 kPa supply, beyond the 30 kPa
        // tolerance, on the very first frame (before any valve model exists).
        let r = robot();
        let mut s = SafetySupervisor::new(&r, 0.0);
        let mut f = frame(1, 0.0, home());
        f.pressures_pa[2] = 640_000.0;
        let t = s.check_frame(0.0, with_tip(&f), None, Motion::still(Vec2::zeros())).expect_err("supply");
        assert_eq!(t.cause(), TripCause::PressureLimit);
        assert_eq!(
            t.kind,
            TripKind::PressureLimit {
                muscle: 2,
                pressure_pa: 640_000.0,
                tolerance_pa: 30_000.0,
                fault: PressureFault::OutsideSupplyRange { max_pressure_pa: 600_000.0 },
            }
        );
        assert_eq!(
            t.detail(),
            "muscle elbow flexor pressure 640 kPa is outside the supply range 0 to 600 kPa (tolerance 30 kPa)"
        );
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
        assert_eq!(t.cause(), TripCause::PressureLimit);
        // With the range of commands the device applied, the band follows the valve.
        assert!(late_step(6, true, None).is_none());
        assert!(late_step(40, true, None).is_none());
        // And a valve jammed open still trips at once (600 kPa is 60 kPa over the band's top).
        let (k, t) = late_step(6, true, Some(50)).expect("the jam trips");
        assert_eq!(k, 50);
        assert!(matches!(t.kind, TripKind::PressureLimit { muscle: 0, .. }), "{t:?}");
    }
}
