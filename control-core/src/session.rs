//! Sessions: what a run records — the header (manifest), the samples and the events. The file
//! format (MCAP, version [`FORMAT_VERSION`]) is written and read by the app's `recording`
//! module, at the binary's edge: this crate does no IO.

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::kinematics::JointAngles;
use crate::math::Vec2;
use crate::stage::Stage;
use serde::{Deserialize, Serialize};

/// Version of the session file format.
pub const FORMAT_VERSION: u32 = 2;

/// Everything that describes a session except its samples and events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionHeader {
    /// Format version of the file.
    pub format_version: u32,
    /// Version of the software that wrote it.
    pub software_version: String,
    /// Patient pseudonym (never a name).
    pub patient_pseudonym: String,
    /// Device the session ran on (`simulator`, `udp://…`).
    pub device: String,
    /// Robot config in force.
    pub robot: RobotConfig,
    /// Protocol in force.
    pub protocol: Protocol,
    /// Virtual patient (simulator only).
    pub patient: Option<PatientConfig>,
    /// Random seed (simulator only).
    pub seed: u64,
    /// Stage at the start.
    pub initial_stage: Stage,
    /// Planned duration, s.
    pub duration_secs: f64,
    /// Control period, s.
    pub dt_secs: f64,
    /// Wall-clock start, seconds since 1970 (live sessions; a simulated session has none, so
    /// its file depends on its inputs only).
    #[serde(default)]
    pub started_unix_secs: Option<u64>,
    /// Faults injected into the simulator (so a re-run injects them again).
    #[serde(default)]
    pub faults: Vec<crate::device::Fault>,
}

/// Safety state recorded with each sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafetyState {
    /// Running normally.
    #[default]
    Ok,
    /// Tripped into the safe state.
    Tripped,
}

/// One tick of a session.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_secs: f64,
    /// Stage in force (the stage being moved to during a ramp).
    pub stage: Stage,
    /// Safety state.
    pub safety: SafetyState,
    /// Target position, m.
    pub target_m: Vec2,
    /// Command position, m.
    pub command_m: Vec2,
    /// Measured tip position, m.
    pub tip_m: Vec2,
    /// Tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// Joint angles.
    pub joints: JointAngles,
    /// Measured handle force, N.
    pub force_n: Vec2,
    /// Muscle pressures, Pa.
    pub pressures_pa: [f64; 6],
    /// Hybrid-mode weight α (0 where unused).
    pub alpha: f64,
}

/// What happened during a session besides the samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum EventKind {
    /// Session started.
    Started,
    /// Stage change, with the parameters of the new stage.
    StageChange {
        /// Stage left.
        from: Stage,
        /// Stage entered.
        to: Stage,
        /// Control stiffness along the path, N/m.
        movement_n_per_m: f64,
        /// Control stiffness across the path, N/m.
        cross_n_per_m: f64,
        /// Ramp duration, s.
        ramp_secs: f64,
    },
    /// A parameter was edited.
    ParameterEdit {
        /// Which parameter.
        name: String,
        /// New value (SI units).
        value: f64,
    },
    /// A safety trip.
    Trip {
        /// Trip cause (`snake_case` name).
        cause: String,
        /// Details.
        detail: String,
    },
    /// A therapist note.
    Note {
        /// Its text.
        text: String,
    },
    /// Session ended.
    Ended {
        /// Why it ended.
        reason: String,
    },
}

/// An event with its time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time, s.
    pub t_secs: f64,
    /// What happened.
    pub kind: EventKind,
}

/// A whole session in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    /// Header.
    pub header: SessionHeader,
    /// Samples, one per tick.
    pub samples: Vec<Sample>,
    /// Events in time order.
    pub events: Vec<Event>,
}

impl SessionHeader {
    /// Checks the configs and the timing a session file carries.
    ///
    /// # Errors
    /// A description of the first bad value.
    pub fn validate(&self) -> Result<(), String> {
        self.robot.validate().map_err(|e| format!("robot config: {e}"))?;
        self.protocol.validate().map_err(|e| format!("protocol: {e}"))?;
        if let Some(p) = &self.patient {
            p.validate().map_err(|e| format!("patient: {e}"))?;
        }
        if !(self.dt_secs.is_finite()
            && self.dt_secs > 0.0
            && self.duration_secs.is_finite()
            && self.duration_secs >= 0.0)
        {
            return Err(format!("bad timing (dt {} s, duration {} s)", self.dt_secs, self.duration_secs));
        }
        Ok(())
    }
}
