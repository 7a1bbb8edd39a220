//! The therapy protocol: the path, the stages' stiffness and the command parameters.

use super::{ConfigError, SEED000_PROTOCOL_RON, parse, within};
use crate::control::command::CommandParams;
use crate::control::stage::StageStiffnessTable;
use crate::model::trajectory::Trajectory;
use serde::{Deserialize, Serialize};

/// Load along the path in the resistive stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResistiveLoad {
    /// Viscous resistance along the path, N·s/m.
    pub viscous_ns_per_m: f64,
    /// Elastic resistance along the path, pulling back to the path centre, N/m.
    pub elastic_n_per_m: f64,
}

/// What the therapist sets for an exercise: target, stage stiffness, command creation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// Name shown and stored.
    pub name: String,
    /// The moving target.
    pub trajectory: Trajectory,
    /// Mechanical (open-loop, muscle co-contraction) stiffness, isotropic, N/m.
    pub mech_stiffness_n_per_m: f64,
    /// Control stiffness per stage, N/m.
    pub stage_stiffness: StageStiffnessTable,
    /// Command value creation.
    pub command: CommandParams,
    /// Duration of a bumpless stage change, s.
    pub stage_ramp_secs: f64,
    /// Load of the resistive stage.
    pub resistive: ResistiveLoad,
}

impl Protocol {
    /// Parses and validates a protocol.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field that is wrong.
    pub fn from_ron(text: &str) -> Result<Self, ConfigError> {
        let p: Self = parse("protocol", text)?;
        p.validate()?;
        Ok(p)
    }

    /// The shipped seed-000 tracking protocol.
    ///
    /// # Panics
    /// Never in a released build: the shipped file is checked by a unit test.
    #[must_use]
    #[allow(clippy::missing_panics_doc, clippy::expect_used)]
    pub fn seed000() -> Self {
        Self::from_ron(SEED000_PROTOCOL_RON).expect("the shipped protocol is valid")
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "protocol";
        let t = &self.trajectory;
        within(W, "trajectory.centre_m", t.centre_m.x)?;
        within(W, "trajectory.centre_m", t.centre_m.y)?;
        within(W, "trajectory.amplitude_m", t.amplitude_m)?;
        within(W, "trajectory.omega_rad_per_s", t.omega_rad_per_s)?;
        within(W, "trajectory.direction_rad", t.direction_rad)?;
        within(W, "mech_stiffness_n_per_m", self.mech_stiffness_n_per_m)?;
        for st in crate::control::stage::Stage::ALL {
            let s = self.stage_stiffness.get(st);
            within(W, "stage_stiffness.movement_n_per_m", s.movement_n_per_m)?;
            within(W, "stage_stiffness.cross_n_per_m", s.cross_n_per_m)?;
        }
        within(W, "command.v_max_m_per_s", self.command.v_max_m_per_s)?;
        within(W, "command.dead_band_n", self.command.dead_band_n)?;
        within(W, "command.force_filter_hz", self.command.force_filter_hz)?;
        if let crate::control::command::VelocityLaw::Proportional { virtual_damping_ns_per_m } = self.command.law {
            within(W, "command.law.virtual_damping_ns_per_m", virtual_damping_ns_per_m)?;
        }
        within(W, "stage_ramp_secs", self.stage_ramp_secs)?;
        within(W, "resistive.viscous_ns_per_m", self.resistive.viscous_ns_per_m)?;
        within(W, "resistive.elastic_n_per_m", self.resistive.elastic_n_per_m)?;
        Ok(())
    }
}
