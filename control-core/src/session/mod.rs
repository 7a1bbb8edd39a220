//! Sessions: what a run records — the header (manifest), the samples and the events. The file
//! format (MCAP, version [`FORMAT_VERSION`]; version 2 still read) is written and read by the
//! app's `recording` module, at the binary's edge: this crate does no IO.

pub mod metrics;
pub mod movement;
pub mod plan;
pub mod runner;

use crate::config::{ConfigError, PatientConfig, Protocol, RobotConfig};
use crate::model::math::compact;
use crate::model::stage::Stage;
use serde::{Deserialize, Serialize};

pub use crate::runtime::sample::{SAMPLE_VALUES, SafetyState, Sample};

/// Version of the session file format.
pub const FORMAT_VERSION: u32 = 3;

/// Longest session, s (a day).
pub const MAX_SESSION_SECS: f64 = 86_400.0;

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
    /// An impedance assessment (seed 002): the patient's endpoint impedance estimated from the
    /// perturbation pulses between `from_secs` and `to_secs` at a held posture. Matrices by
    /// rows, a row per force component.
    Assessment {
        /// The posture held, m.
        posture_m: [f64; 2],
        /// Start of the samples fitted, s.
        from_secs: f64,
        /// End of the samples fitted, s.
        to_secs: f64,
        /// `M_e`, kg.
        mass_kg: [[f64; 2]; 2],
        /// `B_e`, N·s/m.
        damping_ns_per_m: [[f64; 2]; 2],
        /// `K_e`, N/m.
        stiffness_n_per_m: [[f64; 2]; 2],
        /// Coefficient of determination of the fit.
        r_squared: f64,
        /// RMS of the force residual, N.
        residual_rms_n: f64,
    },
    /// The robot began bringing the hand to the stage's path (a change of stage, plan block
    /// or path put it away from the hand, or the session started away from it): a
    /// minimum-jerk path no faster than the protocol's approach speed, the stage's clock
    /// holding until it ends.
    ApproachStarted {
        /// The stage whose path is approached.
        stage: Stage,
        /// Where the command was, m.
        from_m: [f64; 2],
        /// The stage's path, m.
        to_m: [f64; 2],
        /// How long it takes (pauses not counted), s.
        duration_secs: f64,
    },
    /// The approach ended: the stage's own course starts (`completed`), or a change or a trip
    /// cut it short.
    ApproachEnded {
        /// The stage whose path was approached.
        stage: Stage,
        /// Where the command was at its end, m.
        at_m: [f64; 2],
        /// How long it ran (pauses not counted), s.
        elapsed_secs: f64,
        /// Whether it reached the path.
        completed: bool,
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

impl Event {
    /// The event of an approach starting or ending.
    #[must_use]
    pub fn of_approach(change: crate::control::approach::ApproachChange) -> Self {
        use crate::control::approach::ApproachChange as C;
        match change {
            C::Started { t_secs, approach: a } => Self {
                t_secs,
                kind: EventKind::ApproachStarted {
                    stage: a.stage,
                    from_m: [a.from_m.x, a.from_m.y],
                    to_m: [a.to_m.x, a.to_m.y],
                    duration_secs: a.duration_secs,
                },
            },
            C::Ended { t_secs, approach: a, completed } => {
                let (at, _) = a.state();
                Self {
                    t_secs,
                    kind: EventKind::ApproachEnded {
                        stage: a.stage,
                        at_m: [at.x, at.y],
                        elapsed_secs: a.elapsed_secs,
                        completed,
                    },
                }
            }
        }
    }
}

/// What is wrong with the configs or the timing a session file carries.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum HeaderError {
    /// The robot config.
    #[error("robot config: {0}")]
    Robot(ConfigError),
    /// The protocol.
    #[error("protocol: {0}")]
    Protocol(ConfigError),
    /// The patient.
    #[error("patient: {0}")]
    Patient(ConfigError),
    /// The period is not the robot's, or the duration is out of range. Shown compact: a
    /// crafted 1e300 would otherwise print as 301 digits.
    #[error(
        "bad timing (dt {} s, duration {} s; the robot runs at {} Hz)",
        compact(*dt_secs),
        compact(*duration_secs),
        compact(*rate_hz)
    )]
    Timing {
        /// The period, s.
        dt_secs: f64,
        /// The duration, s.
        duration_secs: f64,
        /// The robot's rate, Hz.
        rate_hz: f64,
    },
}

impl SessionHeader {
    /// Checks the configs and the timing a session file carries.
    ///
    /// # Errors
    /// A description of the first bad value.
    pub fn validate(&self) -> Result<(), HeaderError> {
        self.robot.validate().map_err(HeaderError::Robot)?;
        self.protocol.validate().map_err(HeaderError::Protocol)?;
        if let Some(p) = &self.patient {
            p.validate().map_err(HeaderError::Patient)?;
        }
        // The period is the robot's: one tick per 1/rate_hz (a made-up 1e-12 s would make a
        // reader plan 10^12 frames a second).
        if !(self.dt_secs.is_finite()
            && self.dt_secs > 0.0
            && (self.dt_secs * self.robot.rate_hz - 1.0).abs() <= 1e-9
            && self.duration_secs.is_finite()
            && (0.0..=MAX_SESSION_SECS).contains(&self.duration_secs))
        {
            return Err(HeaderError::Timing {
                dt_secs: self.dt_secs,
                duration_secs: self.duration_secs,
                rate_hz: self.robot.rate_hz,
            });
        }
        Ok(())
    }
}
