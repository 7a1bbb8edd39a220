//! What an identification run does, what it found per level and in all, and why it failed.

use crate::config::{PressureMapCoeffs, RobotConfig};
use crate::device::DeviceError;
use crate::model::math::Mat2;
use crate::model::stiffness::StiffnessRange;
use crate::runtime::safety::Trip;

/// What an identification run does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentifyPlan {
    /// Mean-pressure levels per pair (at least 3).
    pub levels: usize,
    /// Lowest mean pressure, Pa: keeps the muscles in tension.
    pub min_mean_pa: f64,
    /// Highest mean pressure, Pa: leaves room for the feedback pressure difference.
    pub max_mean_pa: f64,
    /// Mean pressure of the pairs not being swept, Pa.
    pub base_mean_pa: f64,
    /// Time at each level, s.
    pub level_secs: f64,
    /// Extra time a level may run when, after `level_secs`, the handle has not yet been held
    /// still at enough points (a slow hand, or a loaded machine missing ticks), s.
    pub max_extra_secs: f64,
    /// Time after a pressure change before samples count, s.
    pub settle_secs: f64,
    /// A sample counts when the tip moves slower than this, m/s.
    pub still_speed_m_per_s: f64,
    /// Smallest spread of the still tip positions in any direction (standard deviation), m.
    pub min_excitation_m: f64,
}

impl IdentifyPlan {
    /// The default plan for `robot`: 6 levels from 30 kPa to `P_max − 60 kPa`, others at
    /// 100 kPa, 2.5 s a level (the simulator's probe visits its 8 points in 2 s).
    #[must_use]
    pub fn for_robot(robot: &RobotConfig) -> Self {
        Self {
            levels: 6,
            min_mean_pa: 30_000.0,
            max_mean_pa: robot.muscles.max_pressure_pa - 60_000.0,
            base_mean_pa: 100_000.0,
            level_secs: 2.5,
            max_extra_secs: 10.0,
            settle_secs: 0.3,
            still_speed_m_per_s: 0.0005,
            min_excitation_m: 0.002,
        }
    }

    /// Total run time when every level is excited in time, s.
    #[must_use]
    pub fn duration_secs(&self) -> f64 {
        3.0 * self.levels as f64 * self.level_secs
    }

    /// The mean pressure of level `l`, Pa.
    #[must_use]
    pub fn level_pa(&self, l: usize) -> f64 {
        let span = self.levels.saturating_sub(1).max(1) as f64;
        self.min_mean_pa + (self.max_mean_pa - self.min_mean_pa) * l as f64 / span
    }

    /// Checks the plan against the robot.
    ///
    /// # Errors
    /// [`IdentifyError::Plan`] naming the bad value.
    pub fn validate(&self, robot: &RobotConfig) -> Result<(), IdentifyError> {
        let bad = |what: &str| Err(IdentifyError::Plan(what.to_string()));
        let p_max = robot.muscles.max_pressure_pa;
        if self.levels < 3 {
            return bad("at least 3 pressure levels are needed to fit a, b and c");
        }
        if !(self.min_mean_pa > 0.0 && self.min_mean_pa < self.max_mean_pa && self.max_mean_pa <= p_max) {
            return bad("the mean-pressure range must satisfy 0 < min < max ≤ the muscles' maximum pressure");
        }
        if !(self.base_mean_pa > 0.0 && self.base_mean_pa <= p_max) {
            return bad("the base mean pressure must lie in (0, maximum pressure]");
        }
        if !(self.settle_secs >= 0.0 && self.level_secs > self.settle_secs && self.level_secs.is_finite()) {
            return bad("the time per level must be finite and longer than the settling time");
        }
        if !(self.max_extra_secs >= 0.0 && self.max_extra_secs.is_finite()) {
            return bad("the extra time per level must be finite and not negative");
        }
        if !(self.still_speed_m_per_s > 0.0 && self.min_excitation_m > 0.0) {
            return bad("the stillness and excitation thresholds must be positive");
        }
        Ok(())
    }
}

/// The measurement at one level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelResult {
    /// The pair being swept (0, 1, 2 for pairs 1, 2, 3).
    pub pair: usize,
    /// Measured mean pressure of each pair over the still samples, Pa.
    pub mean_pa: [f64; 3],
    /// Fitted joint stiffness (symmetrised), N·m/rad.
    pub joint_stiffness: Mat2,
    /// Pair stiffnesses `k1, k2, k3` from it, N·m/rad.
    pub pair_stiffness: [f64; 3],
    /// Still samples used.
    pub samples: usize,
    /// Spread of the still tip positions along their weakest direction, m.
    pub excitation_m: f64,
    /// Relative asymmetry of the raw fit, `|K12 − K21| / ‖K‖`: a large one means the handle
    /// force was not balanced by the muscles alone (friction, motion).
    pub asymmetry: f64,
}

/// The result of an identification.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// Every level's measurement, in run order.
    pub levels: Vec<LevelResult>,
    /// Eq. 9 per pair.
    pub pressure_map: [PressureMapCoeffs; 3],
    /// The pair stiffness range over the mean-pressure range.
    pub stiffness_range: [StiffnessRange; 3],
    /// RMS of each pair's eq. 9 fit, Pa.
    pub fit_rms_pa: [f64; 3],
}

/// What ended an identification early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The plan is not usable.
    #[error("identification plan: {0}")]
    Plan(String),
    /// The device failed.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The safety supervisor tripped.
    #[error("safety trip during identification: {}", .0.detail())]
    Trip(Trip),
    /// The handle was not displaced enough at a level.
    #[error(
        "pair {pair} at {mean_kpa:.0} kPa: the handle was held still at too few or too close points \
         ({samples} still samples, spread {spread_mm:.2} mm; need {need_mm:.1} mm in every direction). \
         Displace the handle by about 10 mm around the rest point and hold each point still \
         (the emulator does it with --patient probe)"
    )]
    NotExcited {
        /// Pair (1-based).
        pair: usize,
        /// Level mean pressure, kPa.
        mean_kpa: f64,
        /// Still samples seen.
        samples: usize,
        /// Their spread, mm.
        spread_mm: f64,
        /// Spread needed, mm.
        need_mm: f64,
    },
    /// A fit failed.
    #[error("pair {pair}: {reason}")]
    Fit {
        /// Pair (1-based).
        pair: usize,
        /// Why.
        reason: String,
    },
    /// The caller asked to stop.
    #[error("identification interrupted")]
    Interrupted,
}
