//! The control laws' settings as the protocol file holds them, with their checks: seed 001's
//! hybrid law, and seed 002's reach and adaptive damping with the patient's impedance they
//! start from. The laws themselves are in `control::hybrid` and `control::reach`.

use super::ConfigError;
use crate::model::impedance::damping::{DampingError, DampingInputs, graded_zeta, robot_damping_ns_per_m};
use crate::model::math::Vec2;
use serde::{Deserialize, Serialize};

/// The hybrid law's virtual impedance and its weighting, per axis where it says so.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HybridParams {
    /// Virtual mass M, kg.
    pub mass_kg: f64,
    /// Position-mode damping D1, N·s/m.
    pub d1_ns_per_m: f64,
    /// Force-mode damping D2, N·s/m.
    pub d2_ns_per_m: f64,
    /// Position-mode stiffness K, N/m.
    pub k_n_per_m: f64,
    /// The allowed position error per axis, `E_max`, m.
    #[serde(with = "crate::model::math::serde_vec2")]
    pub e_max_m: Vec2,
    /// Lower limit of α (`0 < α_min < α_max`).
    pub alpha_min: f64,
    /// Upper limit of α (`α_max < 1`).
    pub alpha_max: f64,
    /// Below this patient force, N, it has no direction: `F_d∥` is zero.
    pub force_threshold_n: f64,
    /// The largest speed of the command relative to the path's point, `|ṙ − ṙ_d|`, m/s: the
    /// seed's D2 = 10 N·s/m turns a 30 N force error into 3 m/s, which no arm beside a patient
    /// may do; the supervisor's speed limit stays out of reach.
    pub speed_limit_m_per_s: f64,
}

impl HybridParams {
    /// Seed 001's simulation: M = D1 = D2 = 10, K = 100 on every axis **in the seed's units**,
    /// which measure r in cm (its simulation starts at r = (10, 0, −80) cm; its links are given
    /// in cm): 10 N·s²/cm, 10 N·s/cm, 100 N/cm, i.e. M = 1000 kg, D1 = D2 = 1000 N·s/m,
    /// K = 10 000 N/m in SI. The same numbers read as SI (a 10 N·s/m force damper) turn the
    /// 30 N desired force into 3 m/s: on the simulator the arm reaches the supervisor's speed
    /// limit 46 ms into the stage. The time behaviour is the seed's either way (√(K/M) = 3.2
    /// rad/s, M/D2 = 1 s). `E_max` 100 mm, α in [0.05, 0.95], 0.5 N force threshold, 0.2 m/s
    /// speed limit: the seed gives no values for these four.
    #[must_use]
    pub const fn seed001() -> Self {
        Self {
            mass_kg: 1000.0,
            d1_ns_per_m: 1000.0,
            d2_ns_per_m: 1000.0,
            k_n_per_m: 10_000.0,
            e_max_m: Vec2::new(0.1, 0.1),
            alpha_min: 0.05,
            alpha_max: 0.95,
            force_threshold_n: 0.5,
            speed_limit_m_per_s: 0.2,
        }
    }
}

impl Default for HybridParams {
    fn default() -> Self {
        Self::seed001()
    }
}

/// How the damping ratio of patient and robot together is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum DampingLaw {
    /// A fixed ratio (seed 002: 0.65 in case 1, 1.0 in case 2).
    Fixed {
        /// ζ.
        zeta: f64,
    },
    /// Seed 002's case 3: `ζ = 0.65 + 0.35 X_e/X_d`, `X_e/X_d` the hand's progress along the
    /// movement under way, limited to `[0, 1]`.
    Graded,
}

impl DampingLaw {
    /// ζ at progress `xe_m` of a movement of `xd_m`.
    #[must_use]
    pub fn zeta(self, xe_m: f64, xd_m: f64) -> f64 {
        match self {
            Self::Fixed { zeta } => zeta,
            Self::Graded => graded_zeta(xe_m, xd_m),
        }
    }

    /// The smallest ζ the law gives.
    #[must_use]
    pub const fn zeta_min(self) -> f64 {
        match self {
            Self::Fixed { zeta } => zeta,
            Self::Graded => 0.65,
        }
    }

    /// The law's name in files and reports: `zeta_0.65`, `zeta_1`, `graded`.
    #[must_use]
    pub fn name(self) -> String {
        match self {
            Self::Fixed { zeta } => format!("zeta_{zeta}"),
            Self::Graded => "graded".into(),
        }
    }
}

/// The patient's impedance along the reach.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HumanImpedance {
    /// `M_e`, kg.
    pub mass_kg: f64,
    /// `B_e`, N·s/m.
    pub damping_ns_per_m: f64,
    /// `K_e`, N/m.
    pub stiffness_n_per_m: f64,
}

impl HumanImpedance {
    /// The healthy virtual patient's reaching arm, round figures: its limb's 1.5 kg, its arm
    /// damping and passive damping (20 + 5 N·s/m) and arm stiffness (300 N/m).
    #[must_use]
    pub const fn healthy_arm() -> Self {
        Self { mass_kg: 1.5, damping_ns_per_m: 25.0, stiffness_n_per_m: 300.0 }
    }

    /// Eq. 4's robot damping at `zeta` with the robot's `mr_kg` and `kr_n_per_m`, at least 0,
    /// N·s/m (plain arithmetic: it runs in the tick).
    #[must_use]
    pub fn robot_damping_ns_per_m(&self, zeta: f64, mr_kg: f64, kr_n_per_m: f64) -> f64 {
        let critical = 2.0 * ((self.mass_kg + mr_kg) * (self.stiffness_n_per_m + kr_n_per_m)).sqrt();
        zeta.mul_add(critical, -self.damping_ns_per_m).max(0.0)
    }

    /// Checks that eq. 4 gives a robot damping for `zeta` with the robot's `mr_kg` and
    /// `kr_n_per_m`.
    ///
    /// # Errors
    /// Why not, from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self, zeta: f64, mr_kg: f64, kr_n_per_m: f64) -> Result<(), DampingError> {
        let inputs = DampingInputs {
            me_kg: self.mass_kg,
            be_ns_per_m: self.damping_ns_per_m,
            ke_n_per_m: self.stiffness_n_per_m,
            mr_kg,
            kr_n_per_m,
        };
        robot_damping_ns_per_m(zeta, &inputs).map(|_| ())
    }
}

/// The reach stage's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reach {
    /// `X_d`, the distance from the start to the goal, m.
    pub distance_m: f64,
    /// How long the target stands at the goal, and then at the start, s.
    pub trial_secs: f64,
    /// `M_r`, kg.
    pub robot_mass_kg: f64,
    /// `K_r`, toward the start, N/m.
    pub robot_stiffness_n_per_m: f64,
    /// The damping ratio's law.
    pub damping: DampingLaw,
    /// The patient's impedance along the reach, which `B_r` is set for.
    pub human: HumanImpedance,
}

impl Default for Reach {
    fn default() -> Self {
        Self::standard()
    }
}

/// Where a reach target stands and which way the hand goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachPhase {
    /// The target now, m.
    pub target_m: Vec2,
    /// Where the movement under way starts, m.
    pub origin_m: Vec2,
    /// Whether it is a trial (start to goal) or the way back.
    pub outward: bool,
}

impl Reach {
    /// The standard reach: 50 mm, 3 s a target, `M_r` = 2.0 kg as in seed 002, `K_r` = 100 N/m
    /// (seed 002's 500 N/m was set against a leg of 1500–3000 N/m; against an arm of some
    /// 300 N/m it would hold the hand back more than the arm pulls), graded ζ, the healthy
    /// virtual patient's arm.
    #[must_use]
    pub const fn standard() -> Self {
        Self {
            distance_m: 0.05,
            trial_secs: 3.0,
            robot_mass_kg: 2.0,
            robot_stiffness_n_per_m: 100.0,
            damping: DampingLaw::Graded,
            human: HumanImpedance::healthy_arm(),
        }
    }

    /// The start and the goal for a path centred at `centre_m` along the unit vector `u`.
    #[must_use]
    pub fn ends(&self, centre_m: Vec2, u: Vec2) -> (Vec2, Vec2) {
        let half = u * (0.5 * self.distance_m);
        (centre_m - half, centre_m + half)
    }

    /// The phase at `t_secs` into the stage: trials first, each followed by the way back.
    #[must_use]
    pub fn phase(&self, t_secs: f64, centre_m: Vec2, u: Vec2) -> ReachPhase {
        let (start, goal) = self.ends(centre_m, u);
        let k = if self.trial_secs > 0.0 { (t_secs.max(0.0) / self.trial_secs).floor() } else { 0.0 };
        let outward = k.rem_euclid(2.0) < 0.5;
        if outward {
            ReachPhase { target_m: goal, origin_m: start, outward }
        } else {
            ReachPhase { target_m: start, origin_m: goal, outward }
        }
    }

    /// `2√((M_e + M_r)(K_e + K_r))`, the critical damping of patient and robot, N·s/m.
    #[must_use]
    pub fn critical_damping_ns_per_m(&self) -> f64 {
        let h = self.human;
        2.0 * ((h.mass_kg + self.robot_mass_kg) * (h.stiffness_n_per_m + self.robot_stiffness_n_per_m)).sqrt()
    }

    /// `B_r` at ζ (eq. 4, at least 0), N·s/m.
    #[must_use]
    pub fn robot_damping_ns_per_m(&self, zeta: f64) -> f64 {
        self.human.robot_damping_ns_per_m(zeta, self.robot_mass_kg, self.robot_stiffness_n_per_m)
    }

    /// Checks that eq. 4 gives a robot damping for the law's smallest ζ.
    ///
    /// # Errors
    /// Why not, from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self) -> Result<(), DampingError> {
        self.human.check_feasible(self.damping.zeta_min(), self.robot_mass_kg, self.robot_stiffness_n_per_m)
    }
}

/// Adaptive damping in the active and resistive stages (seed 002's law on the tracking task):
/// the robot's viscosity along the movement direction is eq. 4's `B_r` for the damping ratio of
/// the law, from the patient's impedance along the path. In the resistive stage it is the
/// load's viscosity (`K_r` the load's elasticity); in the active stage the movement along the
/// path follows `v = (F − dead band)/B_r` (capped at `v_max`, `K_r` = 0: the command follows the
/// hand) whatever the velocity law, across it the law as set. The graded ratio takes the
/// hand's progress over the target's half-cycle under way (`X_d` twice the amplitude).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveDamping {
    /// The law, or `None`: off (the stages as set).
    pub law: Option<DampingLaw>,
    /// `M_r`, the robot's inertia the ratio counts, kg.
    pub robot_mass_kg: f64,
    /// The patient's impedance along the path.
    pub human: HumanImpedance,
}

impl Default for AdaptiveDamping {
    fn default() -> Self {
        Self::off()
    }
}

impl AdaptiveDamping {
    /// Off, with seed 002's `M_r` and the healthy virtual arm ready for when it is turned on.
    #[must_use]
    pub const fn off() -> Self {
        Self { law: None, robot_mass_kg: 2.0, human: HumanImpedance::healthy_arm() }
    }

    /// `B_r` at `zeta` with the robot stiffness `kr_n_per_m` along the path (at least 0), N·s/m.
    #[must_use]
    pub fn robot_damping_ns_per_m(&self, zeta: f64, kr_n_per_m: f64) -> f64 {
        self.human.robot_damping_ns_per_m(zeta, self.robot_mass_kg, kr_n_per_m)
    }

    /// Checks that the law's smallest ζ is feasible with the robot stiffness `kr_n_per_m`.
    ///
    /// # Errors
    /// [`LawError::AdaptiveDamping`], from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self, kr_n_per_m: f64) -> Result<(), LawError> {
        let Some(law) = self.law else { return Ok(()) };
        self.human.check_feasible(law.zeta_min(), self.robot_mass_kg, kr_n_per_m).map_err(LawError::AdaptiveDamping)
    }
}

/// Why a control law's settings cannot be applied.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LawError {
    /// Adaptive damping asks for a ratio eq. 4 cannot give.
    #[error("adaptive damping: {0}")]
    AdaptiveDamping(DampingError),
    /// A force-training value out of its range.
    #[error(transparent)]
    Invalid(#[from] ConfigError),
    /// Force training's desired force above its cap.
    #[error(
        "the desired force reaches {peak_n:.1} N, above the force-training cap of {cap_n:.1} N (2/3 of the safety \
         force limit of {force_limit_n} N)"
    )]
    ForceCap {
        /// The desired force's peak, N.
        peak_n: f64,
        /// The cap, N.
        cap_n: f64,
        /// The safety force limit, N.
        force_limit_n: f64,
    },
}
