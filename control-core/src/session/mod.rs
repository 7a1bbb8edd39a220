//! Sessions: what a run records — the header (manifest), the samples and the events. The file
//! format (MCAP, version [`FORMAT_VERSION`]; version 2 still read) is written and read by the
//! app's `recording` module, at the binary's edge: this crate does no IO.

pub mod metrics;
pub mod movement;
pub mod plan;
pub mod runner;

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::control::stage::Stage;
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use serde::{Deserialize, Serialize};

/// Version of the session file format.
pub const FORMAT_VERSION: u32 = 3;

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
    /// Hybrid-mode weight α per axis, x and y (1 position priority, 0 force priority; 0 where
    /// unused).
    pub alpha: Vec2,
    /// Force training: the modified force reference `F_d′` of the hybrid law, N (0 where
    /// unused).
    pub force_reference_n: Vec2,
    /// Force training: the desired force `F_d`, N (0 where unused).
    pub desired_force_n: Vec2,
}

/// How many numbers [`Sample::values`] has.
pub const SAMPLE_VALUES: usize = 24;

impl Sample {
    /// The names, with units, of [`Sample::values`] in order (the CSV header uses them).
    pub const VALUE_NAMES: [&'static str; SAMPLE_VALUES] = [
        "target_x_m",
        "target_y_m",
        "command_x_m",
        "command_y_m",
        "tip_x_m",
        "tip_y_m",
        "tip_vx_m_per_s",
        "tip_vy_m_per_s",
        "theta1_rad",
        "theta2_rad",
        "force_x_n",
        "force_y_n",
        "p1_flexor_pa",
        "p1_extensor_pa",
        "p2_flexor_pa",
        "p2_extensor_pa",
        "p3_flexor_pa",
        "p3_extensor_pa",
        "alpha_x",
        "alpha_y",
        "force_reference_x_n",
        "force_reference_y_n",
        "desired_force_x_n",
        "desired_force_y_n",
    ];

    /// Every number of the sample but time: target, command, tip, tip velocity (x, y each),
    /// joint angles, force, the six pressures, α (x, y), `F_d′` (x, y), `F_d` (x, y).
    #[must_use]
    pub fn values(&self) -> [f64; SAMPLE_VALUES] {
        let p = self.pressures_pa;
        [
            self.target_m.x,
            self.target_m.y,
            self.command_m.x,
            self.command_m.y,
            self.tip_m.x,
            self.tip_m.y,
            self.tip_velocity_m_per_s.x,
            self.tip_velocity_m_per_s.y,
            self.joints.theta1_rad,
            self.joints.theta2_rad,
            self.force_n.x,
            self.force_n.y,
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            self.alpha.x,
            self.alpha.y,
            self.force_reference_n.x,
            self.force_reference_n.y,
            self.desired_force_n.x,
            self.desired_force_n.y,
        ]
    }

    /// A sample from its time, stage, safety state and [`Sample::values`].
    #[must_use]
    pub const fn from_values(t_secs: f64, stage: Stage, safety: SafetyState, v: [f64; SAMPLE_VALUES]) -> Self {
        Self {
            t_secs,
            stage,
            safety,
            target_m: Vec2::new(v[0], v[1]),
            command_m: Vec2::new(v[2], v[3]),
            tip_m: Vec2::new(v[4], v[5]),
            tip_velocity_m_per_s: Vec2::new(v[6], v[7]),
            joints: JointAngles::new(v[8], v[9]),
            force_n: Vec2::new(v[10], v[11]),
            pressures_pa: [v[12], v[13], v[14], v[15], v[16], v[17]],
            alpha: Vec2::new(v[18], v[19]),
            force_reference_n: Vec2::new(v[20], v[21]),
            desired_force_n: Vec2::new(v[22], v[23]),
        }
    }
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
        // The period is the robot's: one tick per 1/rate_hz (a made-up 1e-12 s would make a
        // reader plan 10^12 frames a second).
        if !(self.dt_secs.is_finite()
            && self.dt_secs > 0.0
            && (self.dt_secs * self.robot.rate_hz - 1.0).abs() <= 1e-9
            && self.duration_secs.is_finite()
            && (0.0..=crate::session::runner::MAX_SESSION_SECS).contains(&self.duration_secs))
        {
            // Compact: a crafted 1e300 would otherwise print as 301 digits.
            let c = crate::config::ranges::compact;
            return Err(format!(
                "bad timing (dt {} s, duration {} s; the robot runs at {} Hz)",
                c(self.dt_secs),
                c(self.duration_secs),
                c(self.robot.rate_hz)
            ));
        }
        Ok(())
    }
}
