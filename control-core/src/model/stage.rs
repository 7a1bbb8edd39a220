//! Exercise stages and their stiffness (seed 000, Table I; SPEC §3.3).
//!
//! | stage | movement direction | cross direction |
//! |---|---|---|
//! | passive | high | high |
//! | active-assistive | low | high |
//! | active | low | low |
//!
//! plus `resistive`, where the robot holds the path in the cross direction and loads motion
//! along it with a therapist-set viscous and elastic resistance, and `force-training`, seed
//! 001's hybrid position/force law (`control::hybrid`): its command comes from the law, its
//! stiffness (the table's `force_training` row) makes the arm follow that command. The commanded control
//! stiffness is `K_cmd = R(φ) diag(k_move, k_cross) R(φ)ᵀ`, φ the direction the target moves.

use crate::model::math::{Mat2, Mat2Ext};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// An exercise stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
pub enum Stage {
    /// The robot moves the arm along the path; stiff in every direction.
    #[default]
    Passive,
    /// The patient drives the movement; the robot keeps them on the path (stiff across it).
    ActiveAssistive,
    /// The patient drives everything; the robot is compliant in every direction.
    Active,
    /// The robot holds the path and resists motion along it.
    Resistive,
    /// Seed 001's hybrid position/force impedance: on the path within `E_max`, the patient
    /// works against a desired force.
    ForceTraining,
    /// Seed 002's evaluation: point-to-point reaches to a target `X_d` away along the path's
    /// direction, the robot an impedance `M_r`, `B_r`, `K_r` along it (its viscosity set for a
    /// damping ratio from the patient's impedance), stiff across it.
    Reach,
}

impl Stage {
    /// All stages, in the order of the stage selector (keys 1–6).
    pub const ALL: [Self; 6] =
        [Self::Passive, Self::ActiveAssistive, Self::Active, Self::Resistive, Self::ForceTraining, Self::Reach];

    /// The stage's name as used on the command line and in files (`active-assistive`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Passive => "passive",
            Self::ActiveAssistive => "active-assistive",
            Self::Active => "active",
            Self::Resistive => "resistive",
            Self::ForceTraining => "force-training",
            Self::Reach => "reach",
        }
    }

    /// A compact code for sample records.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Self::Passive => 0,
            Self::ActiveAssistive => 1,
            Self::Active => 2,
            Self::Resistive => 3,
            Self::ForceTraining => 4,
            Self::Reach => 5,
        }
    }

    /// Inverse of [`Stage::code`].
    #[must_use]
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Passive),
            1 => Some(Self::ActiveAssistive),
            2 => Some(Self::Active),
            3 => Some(Self::Resistive),
            4 => Some(Self::ForceTraining),
            5 => Some(Self::Reach),
            _ => None,
        }
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A stage name that is not one of the known stages.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown stage '{0}' (expected one of: passive, active-assistive, active, resistive, force-training, reach)")]
pub struct UnknownStage(pub String);

impl FromStr for Stage {
    type Err = UnknownStage;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|st| st.name() == s).ok_or_else(|| UnknownStage(s.to_owned()))
    }
}

/// Control stiffness of one stage along and across the path, N/m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectionalStiffness {
    /// Stiffness along the movement direction, N/m.
    pub movement_n_per_m: f64,
    /// Stiffness across the movement direction, N/m.
    pub cross_n_per_m: f64,
}

/// Therapist-set stiffness values per stage ("high" and "low" of Table I are per stage).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageStiffnessTable {
    /// Passive: high / high.
    pub passive: DirectionalStiffness,
    /// Active-assistive: low / high.
    pub active_assistive: DirectionalStiffness,
    /// Active: low / low.
    pub active: DirectionalStiffness,
    /// Resistive: the control stiffness that holds the path (movement is loaded separately).
    pub resistive: DirectionalStiffness,
    /// Force training: the stiffness with which the arm follows the hybrid law's command
    /// (the law itself sets how the patient feels the path). A table written before the stage
    /// existed gets 1000 N/m each way.
    #[serde(default = "DirectionalStiffness::force_training_default")]
    pub force_training: DirectionalStiffness,
    /// Reach: the stiffness with which the arm follows the reach's impedance command (the
    /// impedance itself sets how the patient feels the reach). A table written before the
    /// stage existed gets 1000 N/m each way.
    #[serde(default = "DirectionalStiffness::force_training_default")]
    pub reach: DirectionalStiffness,
}

impl DirectionalStiffness {
    /// The force-training row of a table that has none: 1000 N/m each way (the arm follows
    /// the law's command within 30 mm under a 30 N push).
    #[must_use]
    pub const fn force_training_default() -> Self {
        Self { movement_n_per_m: 1000.0, cross_n_per_m: 1000.0 }
    }
}

impl StageStiffnessTable {
    /// The values for one stage.
    #[must_use]
    pub const fn get(&self, stage: Stage) -> DirectionalStiffness {
        match stage {
            Stage::Passive => self.passive,
            Stage::ActiveAssistive => self.active_assistive,
            Stage::Active => self.active,
            Stage::Resistive => self.resistive,
            Stage::ForceTraining => self.force_training,
            Stage::Reach => self.reach,
        }
    }

    /// Mutable access to one stage's values.
    pub const fn get_mut(&mut self, stage: Stage) -> &mut DirectionalStiffness {
        match stage {
            Stage::Passive => &mut self.passive,
            Stage::ActiveAssistive => &mut self.active_assistive,
            Stage::Active => &mut self.active,
            Stage::Resistive => &mut self.resistive,
            Stage::ForceTraining => &mut self.force_training,
            Stage::Reach => &mut self.reach,
        }
    }
}

/// `K_cmd = R(φ) diag(k_move, k_cross) R(φ)ᵀ` for movement direction `movement_angle_rad`.
#[must_use]
pub fn stage_stiffness_matrix(s: DirectionalStiffness, movement_angle_rad: f64) -> Mat2 {
    Mat2::oriented(movement_angle_rad, s.movement_n_per_m, s.cross_n_per_m)
}

/// A bumpless transition: a blend weight that rises smoothly from 0 to 1 over `ramp_secs`.
///
/// The weight follows the smoothstep `3s² − 2s³` so both it and its rate start and end at zero:
/// stiffness and command never step, and the force they produce changes at a bounded rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageRamp {
    elapsed_secs: f64,
    ramp_secs: f64,
}

impl StageRamp {
    /// A ramp that is already finished (weight 1).
    #[must_use]
    pub const fn finished() -> Self {
        Self { elapsed_secs: 1.0, ramp_secs: 0.0 }
    }

    /// Starts a new ramp lasting `ramp_secs` (≤ 0 means an immediate switch).
    #[must_use]
    pub const fn start(ramp_secs: f64) -> Self {
        Self { elapsed_secs: 0.0, ramp_secs }
    }

    /// Advances the ramp by `dt_secs` and returns the new weight.
    pub fn advance(&mut self, dt_secs: f64) -> f64 {
        self.elapsed_secs += dt_secs;
        self.weight()
    }

    /// Current blend weight in [0, 1].
    #[must_use]
    pub fn weight(&self) -> f64 {
        Self::weight_at(self.elapsed_secs, self.ramp_secs)
    }

    /// The weight of a ramp of `ramp_secs`, `elapsed_secs` after its start.
    #[must_use]
    pub fn weight_at(elapsed_secs: f64, ramp_secs: f64) -> f64 {
        if ramp_secs <= 0.0 {
            return 1.0;
        }
        let s = (elapsed_secs / ramp_secs).clamp(0.0, 1.0);
        s * s * (3.0 - 2.0 * s)
    }

    /// True once the weight has reached 1.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.ramp_secs <= 0.0 || self.elapsed_secs >= self.ramp_secs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_refused() {
        for s in Stage::ALL {
            assert_eq!(s.name().parse::<Stage>(), Ok(s));
            assert_eq!(Stage::from_code(s.code()), Some(s));
        }
        assert!("sideways".parse::<Stage>().is_err());
    }

    #[test]
    fn movement_along_y_puts_low_stiffness_on_y() {
        // Target moving along y (φ = π/2), active-assistive: low 50 along y, high 400 along x.
        let k = stage_stiffness_matrix(
            DirectionalStiffness { movement_n_per_m: 50.0, cross_n_per_m: 400.0 },
            std::f64::consts::FRAC_PI_2,
        );
        assert!((k.m11 - 400.0).abs() < 1e-9 && (k.m22 - 50.0).abs() < 1e-9 && k.m12.abs() < 1e-9);
    }

    #[test]
    fn ramp_is_smooth_and_monotone() {
        let mut r = StageRamp::start(1.0);
        let mut last = 0.0;
        let mut max_step: f64 = 0.0;
        for _ in 0..1000 {
            let w = r.advance(0.001);
            assert!(w >= last);
            max_step = max_step.max(w - last);
            last = w;
        }
        assert!((last - 1.0).abs() < 1e-12 && r.is_done());
        // The steepest step of smoothstep over 1 s at 1 kHz is 1.5 × 1/1000.
        assert!(max_step <= 1.5e-3 + 1e-9);
        assert!((StageRamp::start(0.0).weight() - 1.0).abs() < f64::EPSILON);
    }
}
