//! The protocol as the file keeps it: the stages' stiffness, the reach and its damping, the
//! command's laws and the trajectory.

use super::force::ForceTraining;
use super::kinds::Xy;
use control_core::config as cfg;
use serde::{Deserialize, Serialize};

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

impl Directional {
    /// The force-training row of a file written before the stage.
    fn force_training_default() -> Self {
        Self::from(&control_core::model::stage::DirectionalStiffness::force_training_default())
    }
}
