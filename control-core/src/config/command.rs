//! The command's parameters: how the patient's force at the handle becomes a commanded
//! velocity (seed 000, eq. 12, with Tonus's dead band and proportional variant). They are a
//! section of the protocol file; `control::command` builds the command from them.

use crate::model::math::Vec2;
use serde::{Deserialize, Serialize};

/// How the patient's force becomes a commanded velocity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum VelocityLaw {
    /// Seed eq. 12: `v = v_max F/|F|` outside the dead band.
    UnitVector,
    /// `v = (F − dead band) / B_virtual`, capped at `v_max`.
    Proportional {
        /// Virtual damping B, N·s/m.
        virtual_damping_ns_per_m: f64,
    },
}

/// Parameters of command value creation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandParams {
    /// Largest commanded speed, m/s.
    pub v_max_m_per_s: f64,
    /// Forces below this magnitude command no motion, N.
    pub dead_band_n: f64,
    /// Force-to-velocity law.
    pub law: VelocityLaw,
    /// Cut-off of the low-pass filter on the handle force before the law, Hz.
    pub force_filter_hz: f64,
}

impl CommandParams {
    /// `v_cmd` for the patient force `force_n` (eq. 12 with the dead band, or the proportional
    /// variant).
    #[must_use]
    pub fn velocity(&self, force_n: Vec2) -> Vec2 {
        let f = force_n.norm();
        // NaN forces command nothing, like forces inside the dead band.
        if f.is_nan() || f <= self.dead_band_n {
            return Vec2::zeros();
        }
        let dir = force_n * (1.0 / f);
        match self.law {
            VelocityLaw::UnitVector => dir * self.v_max_m_per_s,
            VelocityLaw::Proportional { virtual_damping_ns_per_m } => {
                let speed = ((f - self.dead_band_n) / virtual_damping_ns_per_m).min(self.v_max_m_per_s);
                dir * speed
            }
        }
    }
}
