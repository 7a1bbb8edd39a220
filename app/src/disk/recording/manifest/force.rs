//! Force training as the file keeps it.

use super::kinds::Xy;
use control_core::config as cfg;
use serde::{Deserialize, Serialize};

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
    pub(super) fn seed001() -> Self {
        Self::from(&cfg::ForceTraining::seed001())
    }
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
