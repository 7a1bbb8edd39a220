//! The virtual patient as the file keeps it.

use super::kinds::Xy;
use control_core::config as cfg;
use serde::{Deserialize, Serialize};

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
