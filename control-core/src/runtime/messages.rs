//! What goes over the control loop's channels: the commands in, and the telemetry, events and
//! final report out. The loop itself is in `control_loop`.

use crate::config::{CommandParams, ForceProfile, HybridParams};
use crate::device::LinkStats;
use crate::model::math::Mat2;
use crate::model::stage::{DirectionalStiffness, Stage};
use crate::runtime::safety::Trip;
use crate::runtime::sample::Sample;
use serde::Serialize;

/// Commands to the control loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RuntimeCommand {
    /// Change stage (bumpless).
    SetStage(Stage),
    /// Latch an emergency stop.
    EmergencyStop,
    /// Clear a latched trip.
    Reset,
    /// From now on a console must send heartbeats.
    RequireHeartbeat,
    /// A console heartbeat.
    Heartbeat,
    /// Set the mechanical stiffness, N/m.
    SetMechStiffness(f64),
    /// Set one stage's control stiffness along and across the path.
    SetStageStiffness(Stage, DirectionalStiffness),
    /// Set the command creation parameters (`v_max`, dead band, law, force filter).
    SetCommandParams(CommandParams),
    /// Set force training's desired force and hybrid law (its circle applies to the next
    /// session only: a new circle would move the target in a step). Refused — nothing changes,
    /// no event — when the desired force is over the cap or a value is out of its range.
    SetForceLaw {
        /// The desired force profile.
        desired_force: ForceProfile,
        /// The hybrid law's parameters.
        hybrid: HybridParams,
    },
    /// Set adaptive damping in the active and resistive stages (live). Refused — nothing
    /// changes, no event — when its law is infeasible for the patient's impedance.
    SetAdaptiveDamping(crate::config::AdaptiveDamping),
    /// Add the impedance assessment's pulses to the target, or stop them (`None`); see
    /// `Controller::set_perturbation`.
    SetPerturbation(Option<crate::model::impedance::perturbation::PerturbationPlan>),
    /// Pause the exercise: the target stops, the command holds still.
    Pause,
    /// Resume a paused exercise.
    Resume,
    /// End the loop.
    Stop,
}

/// A parameter that can be edited while the loop runs (for events and the session record).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    /// Mechanical stiffness, N/m.
    MechStiffness,
    /// A stage's control stiffness along the path, N/m.
    MovementStiffness(Stage),
    /// A stage's control stiffness across the path, N/m.
    CrossStiffness(Stage),
    /// Largest command speed, m/s.
    VMax,
    /// Force dead band, N.
    DeadBand,
    /// One number of force training's desired force or hybrid law.
    ForceLaw(ForceLawParam),
    /// One number of adaptive damping.
    AdaptiveDamping(AdaptiveParam),
}

/// The numbers of adaptive damping, as recorded: the law is `law.zeta` (a fixed ζ), or
/// `law.graded` (1: on) or `law.off` (0), and the robot's and the patient's impedance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdaptiveParam {
    /// A fixed ζ.
    Zeta,
    /// The graded ζ turned on (value 1).
    Graded,
    /// Adaptive damping turned off (value 0).
    Off,
    /// `M_r`, kg.
    RobotMass,
    /// `M_e`, kg.
    HumanMass,
    /// `B_e`, N·s/m.
    HumanDamping,
    /// `K_e`, N/m.
    HumanStiffness,
}

impl AdaptiveParam {
    /// The name after `adaptive_damping.` in the session, as in the protocol file.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Zeta => "law.zeta",
            Self::Graded => "law.graded",
            Self::Off => "law.off",
            Self::RobotMass => "robot_mass_kg",
            Self::HumanMass => "human.mass_kg",
            Self::HumanDamping => "human.damping_ns_per_m",
            Self::HumanStiffness => "human.stiffness_n_per_m",
        }
    }
}

/// The numbers of force training's desired force and hybrid law that can be edited live.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceLawParam {
    /// The rotating desired force's size, N.
    DesiredForceAmplitude,
    /// A constant desired force's x component, N.
    DesiredForceX,
    /// A constant desired force's y component, N.
    DesiredForceY,
    /// Virtual mass M, kg.
    Mass,
    /// Position-mode damping D1, N·s/m.
    D1,
    /// Force-mode damping D2, N·s/m.
    D2,
    /// Position-mode stiffness K, N/m.
    K,
    /// Allowed error `E_max` along x, m.
    EMaxX,
    /// Allowed error `E_max` along y, m.
    EMaxY,
    /// Lower limit of α.
    AlphaMin,
    /// Upper limit of α.
    AlphaMax,
    /// Force threshold of `F_d∥`, N.
    ForceThreshold,
    /// Speed limit of the command relative to the path, m/s.
    SpeedLimit,
}

impl ForceLawParam {
    /// Every number with its value in `desired_force` and `hybrid` (a profile's numbers that
    /// it does not have read 0).
    #[must_use]
    pub fn values(desired_force: ForceProfile, hybrid: &HybridParams) -> [(Self, f64); 13] {
        let (amplitude, x, y) = match desired_force {
            ForceProfile::Rotating { amplitude_n } => (amplitude_n, 0.0, 0.0),
            ForceProfile::Constant { x_n, y_n } => (0.0, x_n, y_n),
        };
        [
            (Self::DesiredForceAmplitude, amplitude),
            (Self::DesiredForceX, x),
            (Self::DesiredForceY, y),
            (Self::Mass, hybrid.mass_kg),
            (Self::D1, hybrid.d1_ns_per_m),
            (Self::D2, hybrid.d2_ns_per_m),
            (Self::K, hybrid.k_n_per_m),
            (Self::EMaxX, hybrid.e_max_m.x),
            (Self::EMaxY, hybrid.e_max_m.y),
            (Self::AlphaMin, hybrid.alpha_min),
            (Self::AlphaMax, hybrid.alpha_max),
            (Self::ForceThreshold, hybrid.force_threshold_n),
            (Self::SpeedLimit, hybrid.speed_limit_m_per_s),
        ]
    }

    /// The name after `force_training.` in the session, as in the protocol file.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::DesiredForceAmplitude => "desired_force.amplitude_n",
            Self::DesiredForceX => "desired_force.x_n",
            Self::DesiredForceY => "desired_force.y_n",
            Self::Mass => "hybrid.mass_kg",
            Self::D1 => "hybrid.d1_ns_per_m",
            Self::D2 => "hybrid.d2_ns_per_m",
            Self::K => "hybrid.k_n_per_m",
            Self::EMaxX => "hybrid.e_max_x_m",
            Self::EMaxY => "hybrid.e_max_y_m",
            Self::AlphaMin => "hybrid.alpha_min",
            Self::AlphaMax => "hybrid.alpha_max",
            Self::ForceThreshold => "hybrid.force_threshold_n",
            Self::SpeedLimit => "hybrid.speed_limit_m_per_s",
        }
    }
}

impl Param {
    /// The name recorded in the session (`mech_stiffness_n_per_m`,
    /// `active_assistive.movement_n_per_m`, `v_max_m_per_s`, `dead_band_n`, …).
    #[must_use]
    pub fn name(self) -> String {
        match self {
            Self::MechStiffness => "mech_stiffness_n_per_m".into(),
            Self::MovementStiffness(s) => format!("{}.movement_n_per_m", s.name().replace('-', "_")),
            Self::CrossStiffness(s) => format!("{}.cross_n_per_m", s.name().replace('-', "_")),
            Self::VMax => "v_max_m_per_s".into(),
            Self::DeadBand => "dead_band_n".into(),
            Self::ForceLaw(p) => format!("force_training.{}", p.name()),
            Self::AdaptiveDamping(p) => format!("adaptive_damping.{}", p.name()),
        }
    }
}

/// What the loop reports besides samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoopEvent {
    /// A stage change was applied at this time.
    StageChanged {
        /// Loop time, s.
        at_secs: f64,
        /// Stage entered.
        stage: Stage,
    },
    /// The supervisor tripped.
    Tripped(Trip),
    /// A trip was reset.
    Reset {
        /// Loop time, s.
        at_secs: f64,
    },
    /// A parameter took a new value.
    ParameterChanged {
        /// Loop time, s.
        at_secs: f64,
        /// Which.
        param: Param,
        /// New value, SI units.
        value: f64,
    },
    /// The exercise was paused.
    Paused {
        /// Loop time, s.
        at_secs: f64,
    },
    /// The exercise was resumed.
    Resumed {
        /// Loop time, s.
        at_secs: f64,
    },
    /// An approach to the stage's path started or ended.
    Approach(crate::control::approach::ApproachChange),
}

/// A telemetry message (one per tick, dropped when the consumer is behind).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Telemetry {
    /// The tick's sample.
    pub sample: Sample,
    /// Lateness of the tick, s.
    pub lateness_secs: f64,
    /// The loop clock's reading at the tick (`Clock::now_secs`), s: a consumer holding a copy
    /// of the clock measures its lag from it.
    pub clock_secs: f64,
    /// Control stiffness in force, N/m.
    pub control_stiffness_n_per_m: Mat2,
    /// Mechanical stiffness in force, N/m.
    pub mech_stiffness_n_per_m: f64,
    /// Blend of a stage change in progress (1 when none).
    pub stage_blend: f64,
    /// The approach under way, if one is (the stage's target waits meanwhile).
    pub approach: Option<crate::control::approach::Approach>,
    /// Whether the exercise is paused.
    pub paused: bool,
    /// The latched trip, if any.
    pub trip: Option<Trip>,
    /// Periods skipped after stalls so far.
    pub missed_periods: u64,
    /// Overruns so far.
    pub overruns: u64,
    /// Loop events dropped so far because their consumer was behind (a full channel).
    pub dropped_events: u64,
    /// Samples dropped so far because the recorder was behind.
    pub dropped_samples: u64,
}

/// Summary of a run of the loop.
#[derive(Clone, Debug, Serialize)]
pub struct LoopReport {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Period error percentiles and maximum, µs.
    pub period_error_p50_us: f64,
    /// 99th percentile, µs.
    pub period_error_p99_us: f64,
    /// 99.99th percentile, µs.
    pub period_error_p9999_us: f64,
    /// Maximum, µs.
    pub period_error_max_us: f64,
    /// Ticks that started later than the overrun threshold.
    pub overruns: u64,
    /// Periods skipped after stalls.
    pub missed_periods: u64,
    /// Telemetry messages dropped because the consumer was behind.
    pub dropped_telemetry: u64,
    /// Samples dropped because the recorder was behind.
    pub dropped_samples: u64,
    /// Loop events (parameter changes, trips, pauses, stage changes) dropped because their
    /// consumer was behind: the loop never waits, so a full channel loses the event, counted.
    pub dropped_events: u64,
    /// Link accounting of the device.
    #[serde(skip)]
    pub link: LinkStats,
    /// The trip that is latched at the end, if any.
    #[serde(skip)]
    pub trip: Option<Trip>,
}
