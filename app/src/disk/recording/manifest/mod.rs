//! The manifest as the session file's own types: what a reader needs of a session (the robot,
//! the protocol, the virtual patient, the device, seed, faults, start time and software
//! version), in structs that belong to the file, not to the controller — converted from and to
//! the internal configs here and nowhere else.
//!
//! Why: the internal configs change as Tonus grows. Were the file to serialise them directly,
//! a field added to `RobotConfig` would make every older file unreadable unless someone
//! remembered a serde default. Here the file's structs change only on purpose:
//! - a field added to an internal config is a compile error in the `From<…>` below, which is
//!   where the value for older files (that never had it) is chosen;
//! - a field the file gains later is an `Option` or `#[serde(default)]`, so older files read;
//! - fields a newer Tonus wrote that this one does not know are ignored (no
//!   `deny_unknown_fields`), so newer files read too.
//!
//! The names and shapes are those format 2 wrote (its manifest was the session header in RON),
//! so one set of types reads both formats. The pairing key of a robot config is never written
//! (a session file is shared; the key is a secret).

use control_core::config as cfg;
use control_core::session::SessionHeader;
use serde::{Deserialize, Serialize};

/// A struct of the file whose fields are the internal struct's, one to one (numbers and arrays
/// of numbers): the mirror, and the conversions both ways. A field added to the internal struct
/// is a compile error here; give it its value for older files in `defaults { field: value }`.
macro_rules! mirror {
    ($(#[$doc:meta])* $name:ident = $internal:ty { $($field:ident: $ty:ty),* $(,)? }
     $(defaults { $($new:ident: $value:expr),* $(,)? })?) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            $(#[allow(missing_docs)] pub $field: $ty),*
        }
        impl From<&$internal> for $name {
            fn from(c: &$internal) -> Self {
                Self { $($field: c.$field),* }
            }
        }
        impl From<$name> for $internal {
            fn from(m: $name) -> Self {
                Self { $($field: m.$field,)* $($($new: $value),*)? }
            }
        }
    };
}

/// The manifest of a session file (format 2 and 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version of the file.
    pub format_version: u32,
    /// Version of the software that wrote it.
    pub software_version: String,
    /// Patient pseudonym (never a name).
    pub patient_pseudonym: String,
    /// Device the session ran on (`simulator`, `udp://…`).
    pub device: String,
    /// Robot config in force.
    pub robot: Robot,
    /// Protocol in force.
    pub protocol: Protocol,
    /// Virtual patient (simulator only).
    #[serde(default)]
    pub patient: Option<Patient>,
    /// Random seed (simulator only).
    pub seed: u64,
    /// Stage at the start.
    pub initial_stage: Stage,
    /// Planned duration, s.
    pub duration_secs: f64,
    /// Control period, s.
    pub dt_secs: f64,
    /// Wall-clock start, seconds since 1970 (none for a simulated session without one).
    #[serde(default)]
    pub started_unix_secs: Option<u64>,
    /// Faults injected into the simulator.
    #[serde(default)]
    pub faults: Vec<Fault>,
}

impl From<&SessionHeader> for Manifest {
    fn from(h: &SessionHeader) -> Self {
        Self {
            format_version: h.format_version,
            software_version: h.software_version.clone(),
            patient_pseudonym: h.patient_pseudonym.clone(),
            device: h.device.clone(),
            robot: Robot::from(&h.robot),
            protocol: Protocol::from(&h.protocol),
            patient: h.patient.as_ref().map(Patient::from),
            seed: h.seed,
            initial_stage: h.initial_stage.into(),
            duration_secs: h.duration_secs,
            dt_secs: h.dt_secs,
            started_unix_secs: h.started_unix_secs,
            faults: h.faults.iter().map(|f| Fault { kind: f.kind.into(), at_secs: f.at_secs }).collect(),
        }
    }
}

impl From<Manifest> for SessionHeader {
    fn from(m: Manifest) -> Self {
        Self {
            format_version: m.format_version,
            software_version: m.software_version,
            patient_pseudonym: m.patient_pseudonym,
            device: m.device,
            robot: m.robot.into(),
            protocol: m.protocol.into(),
            patient: m.patient.map(Into::into),
            seed: m.seed,
            initial_stage: m.initial_stage.into(),
            duration_secs: m.duration_secs,
            dt_secs: m.dt_secs,
            started_unix_secs: m.started_unix_secs,
            faults: m
                .faults
                .into_iter()
                .map(|f| control_core::device::Fault { kind: f.kind.into(), at_secs: f.at_secs })
                .collect(),
        }
    }
}

/// A planar vector, `(x: …, y: …)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Xy {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
}

impl From<control_core::Vec2> for Xy {
    fn from(v: control_core::Vec2) -> Self {
        Self { x: v.x, y: v.y }
    }
}

impl From<Xy> for control_core::Vec2 {
    fn from(v: Xy) -> Self {
        Self::new(v.x, v.y)
    }
}

/// The robot config (`RobotConfig`), its pairing key left out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Robot {
    pub name: String,
    pub rate_hz: f64,
    pub arm: Arm,
    pub elbow: ElbowBranch,
    pub singularity_margin: f64,
    pub rest_tip_m: Xy,
    pub joint_limits_rad: [(f64, f64); 2],
    pub links: Links,
    pub muscles: Muscles,
    pub pressure_map: [PressureMap; 3],
    pub torque_gain_pa_per_nm: [f64; 3],
    pub stiffness_range: [StiffnessRange; 3],
    pub sensors: Sensors,
    pub feedback: Feedback,
    pub timing: Timing,
    pub safety: Safety,
}

impl From<&cfg::RobotConfig> for Robot {
    fn from(c: &cfg::RobotConfig) -> Self {
        Self {
            name: c.name.clone(),
            rate_hz: c.rate_hz,
            arm: Arm::from(&c.arm),
            elbow: c.elbow.into(),
            singularity_margin: c.singularity_margin,
            rest_tip_m: c.rest_tip_m.into(),
            joint_limits_rad: c.joint_limits_rad,
            links: Links::from(&c.links),
            muscles: Muscles::from(&c.muscles),
            pressure_map: c.pressure_map.each_ref().map(PressureMap::from),
            torque_gain_pa_per_nm: c.torque_gain_pa_per_nm,
            stiffness_range: c.stiffness_range.each_ref().map(StiffnessRange::from),
            sensors: Sensors::from(&c.sensors),
            feedback: Feedback::from(&c.feedback),
            timing: Timing::from(&c.timing),
            safety: Safety::from(&c.safety),
        }
    }
}

impl From<Robot> for cfg::RobotConfig {
    fn from(m: Robot) -> Self {
        Self {
            name: m.name,
            rate_hz: m.rate_hz,
            arm: m.arm.into(),
            elbow: m.elbow.into(),
            singularity_margin: m.singularity_margin,
            rest_tip_m: m.rest_tip_m.into(),
            joint_limits_rad: m.joint_limits_rad,
            links: m.links.into(),
            muscles: m.muscles.into(),
            pressure_map: m.pressure_map.map(Into::into),
            torque_gain_pa_per_nm: m.torque_gain_pa_per_nm,
            stiffness_range: m.stiffness_range.map(Into::into),
            sensors: m.sensors.into(),
            feedback: m.feedback.into(),
            timing: m.timing.into(),
            safety: m.safety.into(),
            pairing_key: None,
        }
    }
}

mirror!(
    /// Link lengths.
    Arm = control_core::model::kinematics::ArmGeometry { l1_m: f64, l2_m: f64 }
);
mirror!(
    /// Link masses, centres, inertias and friction.
    Links = cfg::LinkDynamics {
        m1_kg: f64, m2_kg: f64, lc1_m: f64, lc2_m: f64, i1_kg_m2: f64, i2_kg_m2: f64,
        handle_mass_kg: f64, viscous_nms_per_rad: f64, coulomb_nm: f64,
    }
);
mirror!(
    /// The pneumatic muscles.
    Muscles = cfg::MuscleConfig {
        max_force_n: f64, max_shortening: f64, max_pressure_pa: f64, rest_length_m: f64,
        rest_contraction: f64, valve_time_constant_secs: f64, pulley_radius_m: [f64; 3],
        hysteresis_ratio: f64,
    }
);
mirror!(
    /// One joint's pressure map coefficients.
    PressureMap = cfg::PressureMapCoeffs { a: f64, b: f64, c: f64 }
);
mirror!(
    /// One joint's stiffness range.
    StiffnessRange = control_core::model::stiffness::StiffnessRange { min_nm_per_rad: f64, max_nm_per_rad: f64 }
);
mirror!(
    /// The force and position sensors.
    Sensors = cfg::SensorConfig {
        force_range_n: f64, force_noise_n: f64, force_resolution_n: f64, tip_resolution_m: f64,
    }
);
mirror!(
    /// The feedback controller.
    Feedback = cfg::FeedbackConfig { damping_ratio: f64, nominal_mass_kg: f64, velocity_filter_hz: f64 }
);
mirror!(
    /// Loop timing limits.
    Timing = cfg::TimingConfig {
        link_timeout_secs: f64, overrun_threshold_secs: f64, max_consecutive_overruns: u32,
        overrun_bound_secs: f64, heartbeat_timeout_secs: f64, spin_secs: f64,
    }
);
mirror!(
    /// The workspace box.
    Workspace = cfg::Workspace { x_min_m: f64, x_max_m: f64, y_min_m: f64, y_max_m: f64 }
);

/// The safety limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Safety {
    pub force_limit_n: f64,
    pub velocity_limit_m_per_s: f64,
    pub workspace: Workspace,
    pub pressure_tracking_tolerance_pa: f64,
    pub stuck_encoder_secs: f64,
    pub stuck_command_travel_m: f64,
    /// Files of format 2 from before this limit existed have none: the value Tonus used then.
    #[serde(default = "stuck_hand_force_n_before_it_was_recorded")]
    pub stuck_hand_force_n: f64,
    pub safe_pressure_pa: f64,
}

/// The stuck-hand force limit of the files written before it was a setting.
const fn stuck_hand_force_n_before_it_was_recorded() -> f64 {
    0.5
}

impl From<&cfg::SafetyConfig> for Safety {
    fn from(c: &cfg::SafetyConfig) -> Self {
        Self {
            force_limit_n: c.force_limit_n,
            velocity_limit_m_per_s: c.velocity_limit_m_per_s,
            workspace: Workspace::from(&c.workspace),
            pressure_tracking_tolerance_pa: c.pressure_tracking_tolerance_pa,
            stuck_encoder_secs: c.stuck_encoder_secs,
            stuck_command_travel_m: c.stuck_command_travel_m,
            stuck_hand_force_n: c.stuck_hand_force_n,
            safe_pressure_pa: c.safe_pressure_pa,
        }
    }
}

impl From<Safety> for cfg::SafetyConfig {
    fn from(m: Safety) -> Self {
        Self {
            force_limit_n: m.force_limit_n,
            velocity_limit_m_per_s: m.velocity_limit_m_per_s,
            workspace: m.workspace.into(),
            pressure_tracking_tolerance_pa: m.pressure_tracking_tolerance_pa,
            stuck_encoder_secs: m.stuck_encoder_secs,
            stuck_command_travel_m: m.stuck_command_travel_m,
            stuck_hand_force_n: m.stuck_hand_force_n,
            safe_pressure_pa: m.safe_pressure_pa,
        }
    }
}

/// The protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Protocol {
    pub name: String,
    pub trajectory: Trajectory,
    pub mech_stiffness_n_per_m: f64,
    pub stage_stiffness: StageStiffness,
    pub command: Command,
    pub stage_ramp_secs: f64,
    pub resistive: Resistive,
    /// Absent from files written before the force-training stage: seed 001's then.
    #[serde(default = "ForceTraining::seed001")]
    pub force_training: ForceTraining,
    /// Absent from files written before the reach stage: the standard reach then.
    #[serde(default = "Reach::standard")]
    pub reach: Reach,
    /// Absent from files written before adaptive damping: off then.
    #[serde(default = "AdaptiveDamping::off")]
    pub adaptive_damping: AdaptiveDamping,
    /// Absent from files written before the approach: the default speed then (unused, as
    /// those files ran without one: see `no_approach`).
    /// (Plain values with serde defaults, not `Option`s: a manifest written from the internal
    /// header, as format 2 wrote it, has them as values.)
    #[serde(default = "default_approach_speed")]
    pub approach_speed_m_per_s: f64,
    /// Absent from files written before the approach, which ran without one: true then, so a
    /// rerun gives what they recorded.
    #[serde(default = "ran_without_an_approach")]
    pub no_approach: bool,
}

/// A file written before the approach: the default speed (unused: it ran without one).
const fn default_approach_speed() -> f64 {
    control_core::config::DEFAULT_APPROACH_SPEED_M_PER_S
}

/// A file written before the approach ran without one.
const fn ran_without_an_approach() -> bool {
    true
}

/// Adaptive damping in the active and resistive stages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct AdaptiveDamping {
    pub law: Option<ReachDamping>,
    pub robot_mass_kg: f64,
    pub human: Human,
}

impl AdaptiveDamping {
    fn off() -> Self {
        Self::from(&control_core::config::AdaptiveDamping::off())
    }
}

impl From<&control_core::config::AdaptiveDamping> for AdaptiveDamping {
    fn from(c: &control_core::config::AdaptiveDamping) -> Self {
        Self { law: c.law.map(ReachDamping::from), robot_mass_kg: c.robot_mass_kg, human: Human::from(&c.human) }
    }
}

impl From<AdaptiveDamping> for control_core::config::AdaptiveDamping {
    fn from(m: AdaptiveDamping) -> Self {
        Self { law: m.law.map(Into::into), robot_mass_kg: m.robot_mass_kg, human: m.human.into() }
    }
}

impl From<control_core::config::DampingLaw> for ReachDamping {
    fn from(l: control_core::config::DampingLaw) -> Self {
        use control_core::config::DampingLaw as L;
        match l {
            L::Fixed { zeta } => Self::Fixed { zeta },
            L::Graded => Self::Graded,
        }
    }
}

impl From<ReachDamping> for control_core::config::DampingLaw {
    fn from(m: ReachDamping) -> Self {
        match m {
            ReachDamping::Fixed { zeta } => Self::Fixed { zeta },
            ReachDamping::Graded => Self::Graded,
        }
    }
}

/// The reach stage's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Reach {
    pub distance_m: f64,
    pub trial_secs: f64,
    pub robot_mass_kg: f64,
    pub robot_stiffness_n_per_m: f64,
    pub damping: ReachDamping,
    pub human: Human,
}

/// The reach's damping law.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum ReachDamping {
    Fixed { zeta: f64 },
    Graded,
}

mirror!(
    /// The patient's impedance along the reach.
    Human = control_core::config::HumanImpedance { mass_kg: f64, damping_ns_per_m: f64, stiffness_n_per_m: f64 }
);

impl Reach {
    fn standard() -> Self {
        Self::from(&control_core::config::Reach::standard())
    }
}

impl From<&control_core::config::Reach> for Reach {
    fn from(c: &control_core::config::Reach) -> Self {
        Self {
            distance_m: c.distance_m,
            trial_secs: c.trial_secs,
            robot_mass_kg: c.robot_mass_kg,
            robot_stiffness_n_per_m: c.robot_stiffness_n_per_m,
            damping: c.damping.into(),
            human: Human::from(&c.human),
        }
    }
}

impl From<Reach> for control_core::config::Reach {
    fn from(m: Reach) -> Self {
        Self {
            distance_m: m.distance_m,
            trial_secs: m.trial_secs,
            robot_mass_kg: m.robot_mass_kg,
            robot_stiffness_n_per_m: m.robot_stiffness_n_per_m,
            damping: m.damping.into(),
            human: m.human.into(),
        }
    }
}

impl From<&cfg::Protocol> for Protocol {
    fn from(c: &cfg::Protocol) -> Self {
        let t = &c.trajectory;
        let s = &c.stage_stiffness;
        Self {
            name: c.name.clone(),
            trajectory: Trajectory {
                centre_m: t.centre_m.into(),
                amplitude_m: t.amplitude_m,
                omega_rad_per_s: t.omega_rad_per_s,
                direction_rad: t.direction_rad,
            },
            mech_stiffness_n_per_m: c.mech_stiffness_n_per_m,
            stage_stiffness: StageStiffness {
                passive: Directional::from(&s.passive),
                active_assistive: Directional::from(&s.active_assistive),
                active: Directional::from(&s.active),
                resistive: Directional::from(&s.resistive),
                force_training: Directional::from(&s.force_training),
                reach: Directional::from(&s.reach),
            },
            command: Command {
                v_max_m_per_s: c.command.v_max_m_per_s,
                dead_band_n: c.command.dead_band_n,
                law: c.command.law.into(),
                force_filter_hz: c.command.force_filter_hz,
            },
            stage_ramp_secs: c.stage_ramp_secs,
            resistive: Resistive::from(&c.resistive),
            force_training: ForceTraining::from(&c.force_training),
            reach: Reach::from(&c.reach),
            adaptive_damping: AdaptiveDamping::from(&c.adaptive_damping),
            approach_speed_m_per_s: c.approach_speed_m_per_s,
            no_approach: c.no_approach,
        }
    }
}

impl From<Protocol> for cfg::Protocol {
    fn from(m: Protocol) -> Self {
        let (t, s) = (m.trajectory, m.stage_stiffness);
        Self {
            name: m.name,
            trajectory: control_core::model::trajectory::Trajectory {
                centre_m: t.centre_m.into(),
                amplitude_m: t.amplitude_m,
                omega_rad_per_s: t.omega_rad_per_s,
                direction_rad: t.direction_rad,
            },
            mech_stiffness_n_per_m: m.mech_stiffness_n_per_m,
            stage_stiffness: control_core::model::stage::StageStiffnessTable {
                passive: s.passive.into(),
                active_assistive: s.active_assistive.into(),
                active: s.active.into(),
                resistive: s.resistive.into(),
                force_training: s.force_training.into(),
                reach: s.reach.into(),
            },
            command: control_core::config::CommandParams {
                v_max_m_per_s: m.command.v_max_m_per_s,
                dead_band_n: m.command.dead_band_n,
                law: m.command.law.into(),
                force_filter_hz: m.command.force_filter_hz,
            },
            stage_ramp_secs: m.stage_ramp_secs,
            resistive: m.resistive.into(),
            force_training: m.force_training.into(),
            reach: m.reach.into(),
            adaptive_damping: m.adaptive_damping.into(),
            approach_speed_m_per_s: m.approach_speed_m_per_s,
            no_approach: m.no_approach,
        }
    }
}

/// The force-training stage's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct ForceTraining {
    pub path: Circle,
    pub desired_force: ForceProfile,
    pub hybrid: Hybrid,
    pub converged_error_m: f64,
}

/// A circular path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Circle {
    pub centre_m: Xy,
    pub radius_m: f64,
    pub omega_rad_per_s: f64,
}

/// The desired force's profile.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum ForceProfile {
    Rotating { amplitude_n: f64 },
    Constant { x_n: f64, y_n: f64 },
}

/// The hybrid law's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Hybrid {
    pub mass_kg: f64,
    pub d1_ns_per_m: f64,
    pub d2_ns_per_m: f64,
    pub k_n_per_m: f64,
    pub e_max_m: Xy,
    pub alpha_min: f64,
    pub alpha_max: f64,
    pub force_threshold_n: f64,
    pub speed_limit_m_per_s: f64,
}

impl ForceTraining {
    /// Seed 001's: what a file written before the force-training stage gets.
    fn seed001() -> Self {
        Self::from(&cfg::ForceTraining::seed001())
    }
}

impl Directional {
    /// The force-training row of a file written before the stage.
    fn force_training_default() -> Self {
        Self::from(&control_core::model::stage::DirectionalStiffness::force_training_default())
    }
}

impl Effort {
    /// The force-training effort of a patient written before the stage: full both ways.
    fn full() -> Self {
        Self::from(&cfg::EffortSplit::full())
    }
}

/// The force following of a patient written before the force-training stage.
const fn full_force_following() -> f64 {
    1.0
}

impl From<&cfg::ForceTraining> for ForceTraining {
    fn from(c: &cfg::ForceTraining) -> Self {
        let (p, h) = (&c.path, &c.hybrid);
        Self {
            path: Circle { centre_m: p.centre_m.into(), radius_m: p.radius_m, omega_rad_per_s: p.omega_rad_per_s },
            desired_force: match c.desired_force {
                cfg::ForceProfile::Rotating { amplitude_n } => ForceProfile::Rotating { amplitude_n },
                cfg::ForceProfile::Constant { x_n, y_n } => ForceProfile::Constant { x_n, y_n },
            },
            hybrid: Hybrid {
                mass_kg: h.mass_kg,
                d1_ns_per_m: h.d1_ns_per_m,
                d2_ns_per_m: h.d2_ns_per_m,
                k_n_per_m: h.k_n_per_m,
                e_max_m: h.e_max_m.into(),
                alpha_min: h.alpha_min,
                alpha_max: h.alpha_max,
                force_threshold_n: h.force_threshold_n,
                speed_limit_m_per_s: h.speed_limit_m_per_s,
            },
            converged_error_m: c.converged_error_m,
        }
    }
}

impl From<ForceTraining> for cfg::ForceTraining {
    fn from(m: ForceTraining) -> Self {
        let (p, h) = (m.path, m.hybrid);
        Self {
            path: control_core::model::trajectory::CirclePath {
                centre_m: p.centre_m.into(),
                radius_m: p.radius_m,
                omega_rad_per_s: p.omega_rad_per_s,
            },
            desired_force: match m.desired_force {
                ForceProfile::Rotating { amplitude_n } => cfg::ForceProfile::Rotating { amplitude_n },
                ForceProfile::Constant { x_n, y_n } => cfg::ForceProfile::Constant { x_n, y_n },
            },
            hybrid: control_core::config::HybridParams {
                mass_kg: h.mass_kg,
                d1_ns_per_m: h.d1_ns_per_m,
                d2_ns_per_m: h.d2_ns_per_m,
                k_n_per_m: h.k_n_per_m,
                e_max_m: h.e_max_m.into(),
                alpha_min: h.alpha_min,
                alpha_max: h.alpha_max,
                force_threshold_n: h.force_threshold_n,
                speed_limit_m_per_s: h.speed_limit_m_per_s,
            },
            converged_error_m: m.converged_error_m,
        }
    }
}

/// The target's path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Trajectory {
    pub centre_m: Xy,
    pub amplitude_m: f64,
    pub omega_rad_per_s: f64,
    pub direction_rad: f64,
}

/// The control stiffness of each stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct StageStiffness {
    pub passive: Directional,
    pub active_assistive: Directional,
    pub active: Directional,
    pub resistive: Directional,
    /// Absent from files written before the force-training stage.
    #[serde(default = "Directional::force_training_default")]
    pub force_training: Directional,
    /// Absent from files written before the reach stage.
    #[serde(default = "Directional::force_training_default")]
    pub reach: Directional,
}

mirror!(
    /// Stiffness along and across the path.
    Directional = control_core::model::stage::DirectionalStiffness { movement_n_per_m: f64, cross_n_per_m: f64 }
);
mirror!(
    /// The resistive stage's load.
    Resistive = cfg::ResistiveLoad { viscous_ns_per_m: f64, elastic_n_per_m: f64 }
);

/// Command value creation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Command {
    pub v_max_m_per_s: f64,
    pub dead_band_n: f64,
    pub law: VelocityLaw,
    pub force_filter_hz: f64,
}

/// The command velocity law.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum VelocityLaw {
    UnitVector,
    Proportional { virtual_damping_ns_per_m: f64 },
}

impl From<control_core::config::VelocityLaw> for VelocityLaw {
    fn from(l: control_core::config::VelocityLaw) -> Self {
        use control_core::config::VelocityLaw as L;
        match l {
            L::UnitVector => Self::UnitVector,
            L::Proportional { virtual_damping_ns_per_m } => Self::Proportional { virtual_damping_ns_per_m },
        }
    }
}

impl From<VelocityLaw> for control_core::config::VelocityLaw {
    fn from(l: VelocityLaw) -> Self {
        match l {
            VelocityLaw::UnitVector => Self::UnitVector,
            VelocityLaw::Proportional { virtual_damping_ns_per_m } => Self::Proportional { virtual_damping_ns_per_m },
        }
    }
}

/// The virtual patient.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Patient {
    pub name: String,
    pub limb_mass_kg: f64,
    pub passive_damping_ns_per_m: f64,
    pub voluntary: bool,
    pub arm_stiffness_n_per_m: f64,
    pub arm_damping_ns_per_m: f64,
    pub visual_delay_secs: [f64; 2],
    pub proprio_delay_secs: f64,
    pub visual_correction_per_s: f64,
    pub max_force_n: f64,
    pub noise_base_n: f64,
    pub noise_signal_ratio: f64,
    pub noise_bandwidth_hz: f64,
    pub tremor_amplitude_n: f64,
    pub tremor_frequency_hz: f64,
    pub spastic_damping_ns_per_m: f64,
    pub spastic_threshold_m_per_s: f64,
    pub focus: Focus,
    /// Absent from files written before the force-training stage (1 then).
    #[serde(default = "full_force_following")]
    pub force_following: f64,
    /// Absent from files written before the impedance assessment (the typical arm then).
    #[serde(default = "HoldArm::typical")]
    pub hold: HoldArm,
    /// Absent from files written before the reach stage (0.6 s then).
    #[serde(default = "cfg::PatientConfig::default_reach_time_secs")]
    pub reach_time_secs: f64,
}

mirror!(
    /// A joint-space impedance of the arm.
    JointImpedance = cfg::JointImpedance { shoulder: f64, elbow: f64, coupling: f64 }
);

/// How the patient's arm holds a posture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct HoldArm {
    pub shoulder_m: Xy,
    pub upper_arm_m: f64,
    pub forearm_m: f64,
    pub joint_stiffness_nm_per_rad: JointImpedance,
    pub joint_damping_nms_per_rad: JointImpedance,
}

impl HoldArm {
    fn typical() -> Self {
        Self::from(&cfg::HoldArm::typical())
    }
}

impl From<&cfg::HoldArm> for HoldArm {
    fn from(c: &cfg::HoldArm) -> Self {
        Self {
            shoulder_m: c.shoulder_m.into(),
            upper_arm_m: c.upper_arm_m,
            forearm_m: c.forearm_m,
            joint_stiffness_nm_per_rad: JointImpedance::from(&c.joint_stiffness_nm_per_rad),
            joint_damping_nms_per_rad: JointImpedance::from(&c.joint_damping_nms_per_rad),
        }
    }
}

impl From<HoldArm> for cfg::HoldArm {
    fn from(m: HoldArm) -> Self {
        Self {
            shoulder_m: m.shoulder_m.into(),
            upper_arm_m: m.upper_arm_m,
            forearm_m: m.forearm_m,
            joint_stiffness_nm_per_rad: m.joint_stiffness_nm_per_rad.into(),
            joint_damping_nms_per_rad: m.joint_damping_nms_per_rad.into(),
        }
    }
}

/// The patient's effort along and across the path in each stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Focus {
    pub passive: Effort,
    pub active_assistive: Effort,
    pub active: Effort,
    pub resistive: Effort,
    /// Absent from files written before the force-training stage (1 each way then).
    #[serde(default = "Effort::full")]
    pub force_training: Effort,
    /// Absent from files written before the reach stage (1 each way then).
    #[serde(default = "Effort::full")]
    pub reach: Effort,
}

mirror!(
    /// Effort along and across the path.
    Effort = cfg::EffortSplit { movement: f64, cross: f64 }
);

impl From<&cfg::PatientConfig> for Patient {
    fn from(c: &cfg::PatientConfig) -> Self {
        let f = &c.focus;
        Self {
            name: c.name.clone(),
            limb_mass_kg: c.limb_mass_kg,
            passive_damping_ns_per_m: c.passive_damping_ns_per_m,
            voluntary: c.voluntary,
            arm_stiffness_n_per_m: c.arm_stiffness_n_per_m,
            arm_damping_ns_per_m: c.arm_damping_ns_per_m,
            visual_delay_secs: c.visual_delay_secs,
            proprio_delay_secs: c.proprio_delay_secs,
            visual_correction_per_s: c.visual_correction_per_s,
            max_force_n: c.max_force_n,
            noise_base_n: c.noise_base_n,
            noise_signal_ratio: c.noise_signal_ratio,
            noise_bandwidth_hz: c.noise_bandwidth_hz,
            tremor_amplitude_n: c.tremor_amplitude_n,
            tremor_frequency_hz: c.tremor_frequency_hz,
            spastic_damping_ns_per_m: c.spastic_damping_ns_per_m,
            spastic_threshold_m_per_s: c.spastic_threshold_m_per_s,
            focus: Focus {
                passive: Effort::from(&f.passive),
                active_assistive: Effort::from(&f.active_assistive),
                active: Effort::from(&f.active),
                resistive: Effort::from(&f.resistive),
                force_training: Effort::from(&f.force_training),
                reach: Effort::from(&f.reach),
            },
            force_following: c.force_following,
            hold: HoldArm::from(&c.hold),
            reach_time_secs: c.reach_time_secs,
        }
    }
}

impl From<Patient> for cfg::PatientConfig {
    fn from(m: Patient) -> Self {
        let f = m.focus;
        Self {
            name: m.name,
            limb_mass_kg: m.limb_mass_kg,
            passive_damping_ns_per_m: m.passive_damping_ns_per_m,
            voluntary: m.voluntary,
            arm_stiffness_n_per_m: m.arm_stiffness_n_per_m,
            arm_damping_ns_per_m: m.arm_damping_ns_per_m,
            visual_delay_secs: m.visual_delay_secs,
            proprio_delay_secs: m.proprio_delay_secs,
            visual_correction_per_s: m.visual_correction_per_s,
            max_force_n: m.max_force_n,
            noise_base_n: m.noise_base_n,
            noise_signal_ratio: m.noise_signal_ratio,
            noise_bandwidth_hz: m.noise_bandwidth_hz,
            tremor_amplitude_n: m.tremor_amplitude_n,
            tremor_frequency_hz: m.tremor_frequency_hz,
            spastic_damping_ns_per_m: m.spastic_damping_ns_per_m,
            spastic_threshold_m_per_s: m.spastic_threshold_m_per_s,
            focus: cfg::PatientFocus {
                passive: f.passive.into(),
                active_assistive: f.active_assistive.into(),
                active: f.active.into(),
                resistive: f.resistive.into(),
                force_training: f.force_training.into(),
                reach: f.reach.into(),
            },
            force_following: m.force_following,
            hold: m.hold.into(),
            reach_time_secs: m.reach_time_secs,
        }
    }
}

/// Which way the elbow bends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum ElbowBranch {
    Positive,
    Negative,
}

impl From<control_core::model::kinematics::ElbowBranch> for ElbowBranch {
    fn from(b: control_core::model::kinematics::ElbowBranch) -> Self {
        use control_core::model::kinematics::ElbowBranch as B;
        match b {
            B::Positive => Self::Positive,
            B::Negative => Self::Negative,
        }
    }
}

impl From<ElbowBranch> for control_core::model::kinematics::ElbowBranch {
    fn from(b: ElbowBranch) -> Self {
        match b {
            ElbowBranch::Positive => Self::Positive,
            ElbowBranch::Negative => Self::Negative,
        }
    }
}

/// A therapy stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum Stage {
    Passive,
    ActiveAssistive,
    Active,
    Resistive,
    ForceTraining,
    Reach,
}

impl From<control_core::Stage> for Stage {
    fn from(s: control_core::Stage) -> Self {
        use control_core::Stage as S;
        match s {
            S::Passive => Self::Passive,
            S::ActiveAssistive => Self::ActiveAssistive,
            S::Active => Self::Active,
            S::Resistive => Self::Resistive,
            S::ForceTraining => Self::ForceTraining,
            S::Reach => Self::Reach,
        }
    }
}

impl From<Stage> for control_core::Stage {
    fn from(s: Stage) -> Self {
        match s {
            Stage::Passive => Self::Passive,
            Stage::ActiveAssistive => Self::ActiveAssistive,
            Stage::Active => Self::Active,
            Stage::Resistive => Self::Resistive,
            Stage::ForceTraining => Self::ForceTraining,
            Stage::Reach => Self::Reach,
        }
    }
}

/// A fault injected into the simulator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Which fault.
    pub kind: FaultKind,
    /// When, s.
    pub at_secs: f64,
}

/// The kinds of fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum FaultKind {
    ForceSpike,
    SensorNan,
    EncoderStuck,
    ValveStuck,
    LinkDrop,
}

impl From<control_core::device::FaultKind> for FaultKind {
    fn from(k: control_core::device::FaultKind) -> Self {
        use control_core::device::FaultKind as K;
        match k {
            K::ForceSpike => Self::ForceSpike,
            K::SensorNan => Self::SensorNan,
            K::EncoderStuck => Self::EncoderStuck,
            K::ValveStuck => Self::ValveStuck,
            K::LinkDrop => Self::LinkDrop,
        }
    }
}

impl From<FaultKind> for control_core::device::FaultKind {
    fn from(k: FaultKind) -> Self {
        match k {
            FaultKind::ForceSpike => Self::ForceSpike,
            FaultKind::SensorNan => Self::SensorNan,
            FaultKind::EncoderStuck => Self::EncoderStuck,
            FaultKind::ValveStuck => Self::ValveStuck,
            FaultKind::LinkDrop => Self::LinkDrop,
        }
    }
}

/// The manifest of `header` as the file's RON.
///
/// # Errors
/// When RON cannot write it (it always can: plain data).
pub fn to_ron(header: &SessionHeader) -> Result<String, ron::Error> {
    ron::ser::to_string_pretty(&Manifest::from(header), ron::ser::PrettyConfig::default())
}

/// The session header of a manifest's RON (format 2 or 3), checked.
///
/// # Errors
/// A description of what does not parse or is out of range.
pub fn from_ron(text: &str) -> Result<SessionHeader, String> {
    let m: Manifest = ron::from_str(text).map_err(|e| e.to_string())?;
    let h = SessionHeader::from(m);
    h.validate()?;
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> SessionHeader {
        let mut h = control_core::session::runner::SessionSetup {
            robot: cfg::RobotConfig::simulator_default(),
            protocol: cfg::Protocol::seed000(),
            patient: cfg::PatientConfig::builtin("impaired").expect("patient"),
            stage: control_core::Stage::Resistive,
            duration_secs: 3.0,
            seed: 11,
            patient_pseudonym: "P-m".into(),
            faults: vec!["valve-stuck@1.5".parse().expect("fault")],
        }
        .header();
        h.started_unix_secs = Some(1_797_000_000);
        h
    }

    #[test]
    fn a_header_round_trips_through_the_files_types() {
        let h = header();
        assert_eq!(from_ron(&to_ron(&h).expect("ron")).expect("back"), h);
    }

    #[test]
    fn a_period_that_is_not_the_robots_is_refused() {
        // Found by the review: dt 1e-12 s passed and made the C3D export plan 10^12 frames a
        // second, aborting on memory.
        let text = to_ron(&header()).expect("ron").replacen("dt_secs: 0.001", "dt_secs: 0.000000000001", 1);
        let e = from_ron(&text).expect_err("dt 1e-12");
        assert!(e.contains("bad timing") && e.contains("1000 Hz"), "{e}");
    }

    #[test]
    fn a_huge_number_in_a_manifest_is_named_in_few_characters() {
        // Issue 23: messages printed 300-digit numbers.
        let text = to_ron(&header()).expect("ron").replacen("duration_secs: 3.0", "duration_secs: 1e300", 1);
        let e = from_ron(&text).expect_err("a duration of 1e300 s");
        assert!(e.contains("duration 1e300 s") && e.len() < 120, "{e}");
    }

    #[test]
    fn the_pairing_key_is_never_written() {
        let mut h = header();
        h.robot.pairing_key = Some(cfg::PairingKey::from_hex(&"ab".repeat(32)).expect("key"));
        let text = to_ron(&h).expect("ron");
        assert!(!text.contains("pairing") && !text.contains("abab"), "{text}");
        assert_eq!(from_ron(&text).expect("back").robot.pairing_key, None);
    }

    /// The manifest as the internal header writes it: what format 2 wrote.
    fn as_format_2_wrote_it(h: &SessionHeader) -> String {
        ron::ser::to_string_pretty(h, ron::ser::PrettyConfig::default()).expect("ron")
    }

    #[test]
    fn the_manifest_of_format_2_reads_with_the_same_types() {
        let h = header();
        assert_eq!(from_ron(&as_format_2_wrote_it(&h)).expect("format 2"), h);
    }

    #[test]
    fn a_field_added_by_a_newer_tonus_or_missing_in_an_older_file_reads() {
        let h = header();
        let text = to_ron(&h).expect("ron");
        // A newer Tonus added a field to the robot config and one to the manifest: this one
        // reads the file, without them.
        let newer = text
            .replacen("rate_hz:", "valve_model: Some((order: 2, delay_secs: 0.004)),\n    rate_hz:", 1)
            .replacen("seed:", "plan_id: 17,\n    seed:", 1);
        assert_ne!(newer, text);
        assert_eq!(from_ron(&newer).expect("a newer file"), h);
        // An older file, written before the stuck-hand limit and the start time and faults were
        // recorded: read with the values Tonus used then.
        let older: String = text
            .lines()
            .filter(|l| !l.contains("stuck_hand_force_n") && !l.contains("started_unix_secs"))
            .collect::<Vec<_>>()
            .join("\n");
        let older = older.replace(
            // `faults: [ … ],` to its comma.
            &text[text.find("faults:").expect("faults")..=text.rfind("],").expect("end") + 1],
            "",
        );
        let back = from_ron(&older).expect("an older file");
        assert!((back.robot.safety.stuck_hand_force_n - 0.5).abs() < f64::EPSILON);
        assert_eq!(back.started_unix_secs, None);
        assert!(back.faults.is_empty());
    }
}
