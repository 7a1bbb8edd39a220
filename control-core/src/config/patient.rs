//! The virtual patients of the simulator.

use super::{ConfigError, PATIENT_HEALTHY_RON, PATIENT_IMPAIRED_RON, PATIENT_NONE_RON, check, parse, within};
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
    pub const fn get(&self, stage: crate::control::stage::Stage) -> EffortSplit {
        match stage {
            crate::control::stage::Stage::Passive => self.passive,
            crate::control::stage::Stage::ActiveAssistive => self.active_assistive,
            crate::control::stage::Stage::Active => self.active,
            crate::control::stage::Stage::Resistive => self.resistive,
            crate::control::stage::Stage::ForceTraining => self.force_training,
        }
    }
}

impl PatientConfig {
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
        ] {
            within(W, f, v)?;
        }
        within(W, "noise_bandwidth_hz", self.noise_bandwidth_hz)?;
        for st in crate::control::stage::Stage::ALL {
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
