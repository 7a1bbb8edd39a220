//! What a trip is: its cause (a name in files, events and JSON) and, per cause, the numbers
//! behind it with their units. A [`Trip`] is `Copy` and holds numbers only, so tripping
//! allocates nothing in the tick; its text is made afterwards by [`Trip::detail`].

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

/// Which reading a `sensor_invalid` trip is about, with its numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SensorFault {
    /// The force sensor read NaN or infinity.
    ForceNotFinite,
    /// The force sensor read at or beyond its range on one axis.
    ForceOutOfRange {
        /// The larger of the two axis readings, by magnitude, N.
        reading_n: f64,
        /// The sensor's range, N.
        range_n: f64,
    },
    /// An encoder read NaN or infinity.
    EncoderNotFinite,
    /// The encoders did not change while the command moved.
    EncoderStuck {
        /// Loop time since which the encoders read the same, s.
        since_secs: f64,
        /// How far the command moved meanwhile, m.
        command_travel_m: f64,
        /// The travel beyond which frozen encoders are a fault, m.
        travel_limit_m: f64,
    },
    /// The encoders did not change while the target moved and a hand pushed on the handle.
    EncoderStuckUnderHand {
        /// Loop time since which the encoders read the same, s.
        since_secs: f64,
        /// How far the target moved meanwhile, m.
        target_travel_m: f64,
        /// The travel beyond which frozen encoders are a fault, m.
        travel_limit_m: f64,
        /// The handle force at the trip, N.
        hand_force_n: f64,
    },
    /// A pressure sensor read NaN or infinity.
    PressureNotFinite {
        /// Which muscle, in `[1+, 1−, 2+, 2−, 3+, 3−]` order (see [`muscle_name`]).
        muscle: usize,
    },
}

/// What is wrong with a muscle's pressure in a `pressure_limit` trip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PressureFault {
    /// The pressure is outside the supply range `0..=max` by more than the tolerance.
    OutsideSupplyRange {
        /// The supply pressure limit, Pa.
        max_pressure_pa: f64,
    },
    /// The pressure is away from the band the valve model expects.
    OffValveModel {
        /// How far outside the band, Pa.
        off_pa: f64,
    },
}

/// A trip's cause with the numbers behind it, each in its own unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TripKind {
    /// The emergency stop.
    EmergencyStop,
    /// Handle force above the limit.
    ForceLimit {
        /// The handle force, N.
        force_n: f64,
        /// The limit, N.
        limit_n: f64,
    },
    /// Tip speed above the limit.
    VelocityLimit {
        /// The tip speed, m/s.
        speed_m_per_s: f64,
        /// The limit, m/s.
        limit_m_per_s: f64,
    },
    /// Tip outside the workspace.
    WorkspaceLimit {
        /// How far outside, m.
        outside_m: f64,
    },
    /// A muscle pressure out of the supply range or away from its valve model.
    PressureLimit {
        /// Which muscle, in `[1+, 1−, 2+, 2−, 3+, 3−]` order (see [`muscle_name`]).
        muscle: usize,
        /// The measured pressure, Pa.
        pressure_pa: f64,
        /// The tolerance it broke, Pa.
        tolerance_pa: f64,
        /// Which check it broke.
        fault: PressureFault,
    },
    /// A sensor reads NaN, out of range, or is stuck.
    SensorInvalid(SensorFault),
    /// No fresh frame from the device within the link timeout.
    DeviceLinkLost {
        /// Time since the last fresh frame, s.
        silent_secs: f64,
        /// The link timeout, s.
        timeout_secs: f64,
    },
    /// The device's own watchdog put it in its safe state (it heard no valid command in
    /// time): the link is lost from the device's side.
    DeviceSafeState,
    /// The loop ran late.
    DeadlineOverrun {
        /// How late the tick started, s.
        lateness_secs: f64,
        /// The bound for one tick, s.
        bound_secs: f64,
        /// Loop time at which the run of overruns began, s.
        since_secs: f64,
        /// Overruns in a row, this one included.
        in_a_row: u32,
    },
    /// The attached console stopped sending heartbeats.
    HeartbeatLost {
        /// Time since the last heartbeat, s.
        silent_secs: f64,
        /// The heartbeat timeout, s.
        timeout_secs: f64,
    },
}

impl TripKind {
    /// The cause, whose name goes into files, events and JSON.
    #[must_use]
    pub const fn cause(&self) -> TripCause {
        match self {
            Self::EmergencyStop => TripCause::EmergencyStop,
            Self::ForceLimit { .. } => TripCause::ForceLimit,
            Self::VelocityLimit { .. } => TripCause::VelocityLimit,
            Self::WorkspaceLimit { .. } => TripCause::WorkspaceLimit,
            Self::PressureLimit { .. } => TripCause::PressureLimit,
            Self::SensorInvalid(_) => TripCause::SensorInvalid,
            Self::DeviceLinkLost { .. } | Self::DeviceSafeState => TripCause::DeviceLinkLost,
            Self::DeadlineOverrun { .. } => TripCause::DeadlineOverrun,
            Self::HeartbeatLost { .. } => TripCause::HeartbeatLost,
        }
    }
}

/// A trip: when, and what with its numbers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trip {
    /// Loop time of the trip, s.
    pub at_secs: f64,
    /// The cause and its numbers.
    pub kind: TripKind,
}

impl Trip {
    /// A trip of `kind` at loop time `at_secs`.
    #[must_use]
    pub const fn new(at_secs: f64, kind: TripKind) -> Self {
        Self { at_secs, kind }
    }

    /// The cause (`force_limit`, …).
    #[must_use]
    pub const fn cause(&self) -> TripCause {
        self.kind.cause()
    }

    /// What happened, in words with the numbers (made outside the tick: it allocates).
    #[must_use]
    pub fn detail(&self) -> String {
        self.to_string()
    }
}

impl fmt::Display for Trip {
    /// The detail: what happened, in words with the numbers.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            TripKind::EmergencyStop => {
                write!(f, "pressed at {:.3} s; the muscles were vented to the safe pressure", self.at_secs)
            }
            TripKind::ForceLimit { force_n, limit_n } => {
                write!(f, "handle force {force_n:.1} N above the {limit_n:.1} N limit")
            }
            TripKind::VelocityLimit { speed_m_per_s, limit_m_per_s } => {
                write!(f, "tip speed {speed_m_per_s:.3} m/s above the {limit_m_per_s:.3} m/s limit")
            }
            TripKind::WorkspaceLimit { outside_m } => write!(f, "tip {:.1} mm outside the workspace", outside_m * 1e3),
            TripKind::PressureLimit { muscle, pressure_pa, tolerance_pa, fault } => {
                write_pressure(f, muscle, pressure_pa, tolerance_pa, fault)
            }
            TripKind::SensorInvalid(fault) => write_sensor(f, self.at_secs, fault),
            TripKind::DeviceLinkLost { silent_secs, timeout_secs } => write!(
                f,
                "no fresh frame from the device for {:.1} ms (timeout {:.1} ms)",
                silent_secs * 1e3,
                timeout_secs * 1e3
            ),
            TripKind::DeviceSafeState => f.write_str(
                "the device's own watchdog put it in its safe state: it heard no valid command in time (the PC or \
                 the network stalled)",
            ),
            TripKind::DeadlineOverrun { lateness_secs, bound_secs, since_secs, in_a_row } => write!(
                f,
                "stall: the loop started a tick {:.1} ms late at {since_secs:.3} s (bound {:.1} ms); overruns in a row: {in_a_row}",
                lateness_secs * 1e3,
                bound_secs * 1e3,
            ),
            TripKind::HeartbeatLost { silent_secs, timeout_secs } => write!(
                f,
                "no heartbeat from the console for {:.0} ms (timeout {:.0} ms)",
                silent_secs * 1e3,
                timeout_secs * 1e3
            ),
        }
    }
}

fn write_pressure(
    f: &mut fmt::Formatter<'_>,
    muscle: usize,
    pressure_pa: f64,
    tolerance_pa: f64,
    fault: PressureFault,
) -> fmt::Result {
    let (name, kpa, tol_kpa) = (muscle_name(muscle), pressure_pa / 1e3, tolerance_pa / 1e3);
    match fault {
        PressureFault::OutsideSupplyRange { max_pressure_pa } => write!(
            f,
            "muscle {name} pressure {kpa:.0} kPa is outside the supply range 0 to {:.0} kPa (tolerance {tol_kpa:.0} kPa)",
            max_pressure_pa / 1e3
        ),
        PressureFault::OffValveModel { off_pa } => write!(
            f,
            "muscle {name} pressure {kpa:.0} kPa is {:.0} kPa from what its valve should deliver (tolerance {tol_kpa:.0} kPa)",
            off_pa / 1e3
        ),
    }
}

fn write_sensor(f: &mut fmt::Formatter<'_>, at_secs: f64, fault: SensorFault) -> fmt::Result {
    match fault {
        SensorFault::ForceNotFinite => f.write_str("force sensor reads NaN"),
        SensorFault::ForceOutOfRange { reading_n, range_n } => {
            write!(f, "force sensor reads {reading_n:.1} N, at or beyond its {range_n:.0} N range")
        }
        SensorFault::EncoderNotFinite => f.write_str("encoder reads NaN"),
        SensorFault::EncoderStuck { since_secs, command_travel_m, .. } => write!(
            f,
            "encoders unchanged for {:.0} ms while the command moved {:.2} mm",
            (at_secs - since_secs) * 1e3,
            command_travel_m * 1e3
        ),
        SensorFault::EncoderStuckUnderHand { since_secs, target_travel_m, hand_force_n, .. } => write!(
            f,
            "encoders unchanged for {:.0} ms while the target moved {:.2} mm and the hand pushed {hand_force_n:.1} N",
            (at_secs - since_secs) * 1e3,
            target_travel_m * 1e3
        ),
        SensorFault::PressureNotFinite { muscle } => write!(f, "pressure sensor {} reads NaN", muscle_name(muscle)),
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[expect(clippy::too_many_lines, reason = "one case per kind of trip, read top to bottom")]
    fn every_kind_says_what_happened_with_its_numbers() {
        let at = |kind| Trip::new(2.5, kind).detail();
        assert_eq!(at(TripKind::EmergencyStop), "pressed at 2.500 s; the muscles were vented to the safe pressure");
        assert_eq!(
            at(TripKind::ForceLimit { force_n: 61.25, limit_n: 60.0 }),
            "handle force 61.2 N above the 60.0 N limit"
        );
        assert_eq!(
            at(TripKind::VelocityLimit { speed_m_per_s: 0.75, limit_m_per_s: 0.5 }),
            "tip speed 0.750 m/s above the 0.500 m/s limit"
        );
        assert_eq!(at(TripKind::WorkspaceLimit { outside_m: 0.0042 }), "tip 4.2 mm outside the workspace");
        assert_eq!(
            at(TripKind::PressureLimit {
                muscle: 0,
                pressure_pa: 240_000.0,
                tolerance_pa: 30_000.0,
                fault: PressureFault::OffValveModel { off_pa: 40_000.0 },
            }),
            "muscle shoulder flexor pressure 240 kPa is 40 kPa from what its valve should deliver (tolerance 30 kPa)"
        );
        assert_eq!(
            at(TripKind::PressureLimit {
                muscle: 5,
                pressure_pa: -50_000.0,
                tolerance_pa: 30_000.0,
                fault: PressureFault::OutsideSupplyRange { max_pressure_pa: 600_000.0 },
            }),
            "muscle bi-articular extensor pressure -50 kPa is outside the supply range 0 to 600 kPa (tolerance 30 kPa)"
        );
        let sensor = |fault| at(TripKind::SensorInvalid(fault));
        assert_eq!(sensor(SensorFault::ForceNotFinite), "force sensor reads NaN");
        assert_eq!(
            sensor(SensorFault::ForceOutOfRange { reading_n: 250.0, range_n: 200.0 }),
            "force sensor reads 250.0 N, at or beyond its 200 N range"
        );
        assert_eq!(sensor(SensorFault::EncoderNotFinite), "encoder reads NaN");
        assert_eq!(
            sensor(SensorFault::EncoderStuck { since_secs: 2.4, command_travel_m: 0.0004, travel_limit_m: 0.0002 }),
            "encoders unchanged for 100 ms while the command moved 0.40 mm"
        );
        assert_eq!(
            sensor(SensorFault::EncoderStuckUnderHand {
                since_secs: 2.4,
                target_travel_m: 0.0004,
                travel_limit_m: 0.0002,
                hand_force_n: 1.0,
            }),
            "encoders unchanged for 100 ms while the target moved 0.40 mm and the hand pushed 1.0 N"
        );
        assert_eq!(sensor(SensorFault::PressureNotFinite { muscle: 3 }), "pressure sensor elbow extensor reads NaN");
        assert_eq!(
            at(TripKind::DeviceLinkLost { silent_secs: 0.0505, timeout_secs: 0.05 }),
            "no fresh frame from the device for 50.5 ms (timeout 50.0 ms)"
        );
        assert_eq!(
            at(TripKind::DeadlineOverrun { lateness_secs: 0.005, bound_secs: 0.002, since_secs: 2.495, in_a_row: 1 }),
            "stall: the loop started a tick 5.0 ms late at 2.495 s (bound 2.0 ms); overruns in a row: 1"
        );
        assert_eq!(
            at(TripKind::HeartbeatLost { silent_secs: 1.2, timeout_secs: 1.0 }),
            "no heartbeat from the console for 1200 ms (timeout 1000 ms)"
        );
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
