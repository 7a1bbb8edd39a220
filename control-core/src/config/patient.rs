//! The virtual patients of the simulator.

use super::{ConfigError, PATIENT_HEALTHY_RON, PATIENT_IMPAIRED_RON, PATIENT_NONE_RON, check, parse, within};
use crate::model::math::compact;
use serde::{Deserialize, Serialize};

/// A virtual patient: limb impedance, voluntary tracking, noise and pathology.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatientConfig {
    /// `none`, `healthy`, `impaired` or a custom name.
    pub name: String,
    /// Effective endpoint mass of the limb at the handle, kg.
    pub limb_mass_kg: f64,
    /// Passive endpoint damping of the limb, N·s/m.
    pub passive_damping_ns_per_m: f64,
    /// Does the patient track the target at all?
    pub voluntary: bool,
    /// Endpoint stiffness of the arm around the intended position, acting on the felt
    /// (proprioceptive, reflex-delayed) hand position, N/m.
    pub arm_stiffness_n_per_m: f64,
    /// Endpoint damping of the voluntary arm controller, N·s/m.
    pub arm_damping_ns_per_m: f64,
    /// Visuomotor delay range, s: each seed draws one value from it.
    pub visual_delay_secs: [f64; 2],
    /// Proprioceptive (reflex) delay, s.
    pub proprio_delay_secs: f64,
    /// Gain of the slow visual correction that removes residual error, 1/s.
    pub visual_correction_per_s: f64,
    /// Largest voluntary force, N.
    pub max_force_n: f64,
    /// Motor noise: constant part, N (standard deviation).
    pub noise_base_n: f64,
    /// Motor noise: part proportional to the voluntary force (signal-dependent).
    pub noise_signal_ratio: f64,
    /// Bandwidth of the motor noise, Hz.
    pub noise_bandwidth_hz: f64,
    /// Tremor force amplitude, N.
    pub tremor_amplitude_n: f64,
    /// Tremor frequency, Hz.
    pub tremor_frequency_hz: f64,
    /// Spastic velocity-dependent resistance, N·s/m, above `spastic_threshold_m_per_s`.
    pub spastic_damping_ns_per_m: f64,
    /// Speed above which the spastic resistance acts, m/s.
    pub spastic_threshold_m_per_s: f64,
    /// How the patient spreads their effort over the movement and cross directions in each
    /// stage, as they were instructed by the therapist (see `sim::patient`).
    pub focus: PatientFocus,
    /// Force training: the share of the desired force shown on the screen that the patient
    /// puts into their push, on top of following the path (0: they ignore it). A patient
    /// written before the stage existed gets 1.
    #[serde(default = "one")]
    pub force_following: f64,
    /// The arm's own impedance when the patient is told to hold a posture and not to react
    /// (the impedance assessment, seed 002). A patient written before the assessment existed
    /// gets [`HoldArm::typical`].
    #[serde(default = "HoldArm::typical")]
    pub hold: HoldArm,
    /// The reach stage: how long the patient takes over a point-to-point reach, s (a
    /// minimum-jerk movement of the arm's equilibrium; healthy adults take some 0.5–0.8 s
    /// for a 5 cm reach). A patient written before the stage existed gets 0.6 s.
    #[serde(default = "PatientConfig::default_reach_time_secs")]
    pub reach_time_secs: f64,
}

/// A joint-space impedance of the human arm, symmetric: shoulder, elbow and their coupling.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointImpedance {
    /// Shoulder.
    pub shoulder: f64,
    /// Elbow.
    pub elbow: f64,
    /// Shoulder–elbow coupling (the two-joint muscles).
    pub coupling: f64,
}

impl JointImpedance {
    /// `[[shoulder, coupling], [coupling, elbow]]`.
    #[must_use]
    pub fn matrix(&self) -> crate::model::math::Mat2 {
        crate::model::math::Mat2::new(self.shoulder, self.coupling, self.coupling, self.elbow)
    }
}

/// How a patient's arm holds a posture: a two-link arm from a shoulder in the robot's frame
/// (the patient sits across the table from the robot, the right arm reaching towards it, the
/// elbow to the patient's right), with joint stiffness and damping from co-contraction. Its
/// endpoint impedance at a hand posture is `K = J⁻ᵀ K_q J⁻¹`, `B = J⁻ᵀ B_q J⁻¹` — an ellipse
/// that turns and stretches with the posture, as measured human hands do (Mussa-Ivaldi, Hogan
/// and Bizzi 1985, seed 002 ref. 3; Tsuji et al. 1995, ref. 5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HoldArm {
    /// The shoulder, in the robot's frame, m.
    #[serde(with = "crate::model::math::serde_vec2")]
    pub shoulder_m: crate::model::math::Vec2,
    /// Upper arm, m.
    pub upper_arm_m: f64,
    /// Forearm and hand to the handle, m.
    pub forearm_m: f64,
    /// Joint stiffness, N·m/rad.
    pub joint_stiffness_nm_per_rad: JointImpedance,
    /// Joint damping, N·m·s/rad.
    pub joint_damping_nms_per_rad: JointImpedance,
}

impl HoldArm {
    /// A typical adult arm holding a posture: 0.30 m and 0.33 m links (anthropometric means),
    /// the shoulder 0.60 m across the table from the robot's base line; joint stiffness
    /// 30/25/10 N·m/rad and damping 1.2/1.0/0.4 N·m·s/rad (shoulder/elbow/coupling), within
    /// the ranges Mussa-Ivaldi et al. and Tsuji et al. report for maintained postures (hand
    /// stiffness of a few hundred N/m, damping of 5–30 N·s/m).
    #[must_use]
    pub const fn typical() -> Self {
        Self {
            shoulder_m: crate::model::math::Vec2::new(0.35, 0.60),
            upper_arm_m: 0.30,
            forearm_m: 0.33,
            joint_stiffness_nm_per_rad: JointImpedance { shoulder: 30.0, elbow: 25.0, coupling: 10.0 },
            joint_damping_nms_per_rad: JointImpedance { shoulder: 1.2, elbow: 1.0, coupling: 0.4 },
        }
    }

    /// The endpoint stiffness and damping with the hand at `hand_m` (robot frame); `None` when
    /// the arm cannot reach it (or only stretched out, where `J` is singular).
    #[must_use]
    pub fn endpoint(
        &self,
        hand_m: crate::model::math::Vec2,
    ) -> Option<(crate::model::math::Mat2, crate::model::math::Mat2)> {
        let arm = crate::model::kinematics::ArmGeometry { l1_m: self.upper_arm_m, l2_m: self.forearm_m };
        let q = arm.inverse(hand_m - self.shoulder_m, crate::model::kinematics::ElbowBranch::Positive, 0.02).ok()?;
        let j_inv = arm.jacobian(q).try_inverse()?;
        let k = j_inv.transpose() * self.joint_stiffness_nm_per_rad.matrix() * j_inv;
        let b = j_inv.transpose() * self.joint_damping_nms_per_rad.matrix() * j_inv;
        Some((k, b))
    }
}

const fn one() -> f64 {
    1.0
}

/// Effort of a voluntary patient along and across the path, as a multiple of their arm
/// stiffness, damping and visual correction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EffortSplit {
    /// Along the movement direction.
    pub movement: f64,
    /// Across it.
    pub cross: f64,
}

/// Per-stage effort split of a voluntary patient.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatientFocus {
    /// Passive: the robot leads, the patient goes along with it.
    pub passive: EffortSplit,
    /// Active-assistive: the robot holds the path, the patient concentrates on moving along it.
    pub active_assistive: EffortSplit,
    /// Active: the patient controls both directions.
    pub active: EffortSplit,
    /// Resistive: the robot holds the path, the patient works against the load along it.
    pub resistive: EffortSplit,
    /// Force training: the path is a circle, so along and across it turn with the target; the
    /// split is meant to be the same both ways. A patient written before the stage existed
    /// gets 1 each way.
    #[serde(default = "EffortSplit::full")]
    pub force_training: EffortSplit,
    /// Reach: the patient moves to the target along the reach; the robot holds the line
    /// across. A patient written before the stage existed gets 1 each way.
    #[serde(default = "EffortSplit::full")]
    pub reach: EffortSplit,
}

impl EffortSplit {
    /// Full effort both ways.
    #[must_use]
    pub const fn full() -> Self {
        Self { movement: 1.0, cross: 1.0 }
    }
}

impl PatientFocus {
    /// The split for one stage.
    #[must_use]
    pub const fn get(&self, stage: crate::model::stage::Stage) -> EffortSplit {
        match stage {
            crate::model::stage::Stage::Passive => self.passive,
            crate::model::stage::Stage::ActiveAssistive => self.active_assistive,
            crate::model::stage::Stage::Active => self.active,
            crate::model::stage::Stage::Resistive => self.resistive,
            crate::model::stage::Stage::ForceTraining => self.force_training,
            crate::model::stage::Stage::Reach => self.reach,
        }
    }
}

impl PatientConfig {
    /// The reach time of a patient file that gives none, s.
    #[must_use]
    pub const fn default_reach_time_secs() -> f64 {
        0.6
    }

    /// Parses and validates a patient.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field that is wrong.
    pub fn from_ron(text: &str) -> Result<Self, ConfigError> {
        let p: Self = parse("patient", text)?;
        p.validate()?;
        Ok(p)
    }

    /// One of the shipped patients by name (`none`, `healthy`, `impaired`).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for an unknown name.
    pub fn builtin(name: &str) -> Result<Self, ConfigError> {
        let text = match name {
            "none" => PATIENT_NONE_RON,
            "healthy" => PATIENT_HEALTHY_RON,
            "impaired" => PATIENT_IMPAIRED_RON,
            other => {
                return Err(ConfigError::Invalid {
                    what: "patient",
                    field: "name",
                    reason: format!("'{other}' is not a virtual patient (expected one of: none, healthy, impaired)"),
                });
            }
        };
        Self::from_ron(text)
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "patient";
        for (f, v) in [
            ("limb_mass_kg", self.limb_mass_kg),
            ("passive_damping_ns_per_m", self.passive_damping_ns_per_m),
            ("arm_stiffness_n_per_m", self.arm_stiffness_n_per_m),
            ("arm_damping_ns_per_m", self.arm_damping_ns_per_m),
            ("proprio_delay_secs", self.proprio_delay_secs),
            ("visual_correction_per_s", self.visual_correction_per_s),
            ("max_force_n", self.max_force_n),
            ("noise_base_n", self.noise_base_n),
            ("noise_signal_ratio", self.noise_signal_ratio),
            ("tremor_amplitude_n", self.tremor_amplitude_n),
            ("tremor_frequency_hz", self.tremor_frequency_hz),
            ("spastic_damping_ns_per_m", self.spastic_damping_ns_per_m),
            ("spastic_threshold_m_per_s", self.spastic_threshold_m_per_s),
            ("force_following", self.force_following),
            ("hold.upper_arm_m", self.hold.upper_arm_m),
            ("hold.forearm_m", self.hold.forearm_m),
            ("hold.shoulder_m", self.hold.shoulder_m.x),
            ("hold.shoulder_m", self.hold.shoulder_m.y),
        ] {
            within(W, f, v)?;
        }
        for j in [self.hold.joint_stiffness_nm_per_rad, self.hold.joint_damping_nms_per_rad] {
            let name = if j == self.hold.joint_stiffness_nm_per_rad {
                "hold.joint_stiffness_nm_per_rad"
            } else {
                "hold.joint_damping_nms_per_rad"
            };
            for v in [j.shoulder, j.elbow, j.coupling] {
                within(W, name, v)?;
            }
            check(
                W,
                name,
                j.shoulder >= 0.0 && j.elbow >= 0.0 && j.shoulder * j.elbow >= j.coupling * j.coupling,
                || {
                    format!(
                        "must be positive semi-definite (shoulder, elbow ≥ 0, coupling² ≤ shoulder·elbow), got shoulder \
                         {}, elbow {}, coupling {}",
                        compact(j.shoulder),
                        compact(j.elbow),
                        compact(j.coupling)
                    )
                },
            )?;
        }
        within(W, "noise_bandwidth_hz", self.noise_bandwidth_hz)?;
        within(W, "reach_time_secs", self.reach_time_secs)?;
        for st in crate::model::stage::Stage::ALL {
            let f = self.focus.get(st);
            within(W, "focus.movement", f.movement)?;
            within(W, "focus.cross", f.cross)?;
        }
        let [lo, hi] = self.visual_delay_secs;
        within(W, "visual_delay_secs", lo)?;
        within(W, "visual_delay_secs", hi)?;
        check(W, "visual_delay_secs", lo <= hi, || format!("needs low ≤ high, got [{lo}, {hi}]"))?;
        Ok(())
    }
}
