//! The reach stage (seed 002 §IV-B; SPEC §3.8): point-to-point reaches of `X_d` along the
//! path's direction, in trials. The target stands at the goal for `trial_secs`, then at the
//! start for as long (the way back is a movement too, not a trial); the start and the goal lie
//! `X_d/2` either side of the path's centre.
//!
//! Along the reach the robot is seed 002's impedance (eq. 3), `M_r ẍ + B_r ẋ + K_r (x − x_0) =
//! F`, `F` the handle force along the reach and `x_0` the start, integrated as an admittance into
//! the command that the arm follows stiffly; the command is set off by `−F/K_f` (`K_f` the
//! stiffness the arm follows it with), as force training's is, so that the hand, not the
//! command, moves as the impedance says. Across the reach the command holds the line.
//!
//! `B_r` is eq. 4's for the damping ratio of the [`DampingLaw`] — fixed (seed 002's cases 1 and
//! 2, ζ = 0.65 and 1.0) or graded with the hand's progress (case 3, `ζ = 0.65 + 0.35 X_e/X_d`)
//! — from the patient's impedance along the reach ([`HumanImpedance`]: an assessment's, or the
//! table's), worked out every tick: `B_r = max(2ζ √((M_e + M_r)(K_e + K_r)) − B_e, 0)`. The
//! settings are validated so that the smallest ζ the law gives is feasible; the `max` only keeps
//! a patient whose damping was underestimated from being fed energy.
//!
//! Everything here is `Copy` arithmetic: it runs in the control tick.

use crate::model::impedance::damping::{DampingInputs, graded_zeta, robot_damping_ns_per_m};
use crate::model::math::Vec2;
use serde::{Deserialize, Serialize};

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
    /// The reason, from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self, zeta: f64, mr_kg: f64, kr_n_per_m: f64) -> Result<(), String> {
        let inputs = DampingInputs {
            me_kg: self.mass_kg,
            be_ns_per_m: self.damping_ns_per_m,
            ke_n_per_m: self.stiffness_n_per_m,
            mr_kg,
            kr_n_per_m,
        };
        robot_damping_ns_per_m(zeta, &inputs).map(|_| ()).map_err(|e| e.to_string())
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
    /// The reason, from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self) -> Result<(), String> {
        self.human.check_feasible(self.damping.zeta_min(), self.robot_mass_kg, self.robot_stiffness_n_per_m)
    }
}

/// The admittance along the reach: the command's offset from the start and its velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReachAdmittance {
    /// Position along the reach from the start, m.
    pub along_m: f64,
    /// Velocity along it, m/s.
    pub velocity_m_per_s: f64,
    /// The robot damping of the last step, N·s/m.
    pub damping_ns_per_m: f64,
    /// The damping ratio of the last step.
    pub zeta: f64,
}

impl ReachAdmittance {
    /// One step (semi-implicit Euler) under the handle force `force_along_n` along the reach,
    /// with the hand `hand_progress_m` into the movement under way; a step longer than
    /// [`crate::control::hybrid::MAX_SUBSTEP_SECS`] (after a stall) in substeps no longer
    /// than that, as the hybrid law's.
    pub fn step(&mut self, r: &Reach, force_along_n: f64, hand_progress_m: f64, dt_secs: f64) {
        let zeta = r.damping.zeta(hand_progress_m, r.distance_m);
        let b = r.robot_damping_ns_per_m(zeta);
        let (n, h) = crate::control::hybrid::substeps(dt_secs);
        let mut k = 0.0;
        while k < n {
            let spring = r.robot_stiffness_n_per_m * self.along_m;
            let accel = (force_along_n - b * self.velocity_m_per_s - spring) / r.robot_mass_kg;
            self.velocity_m_per_s += accel * h;
            self.along_m += self.velocity_m_per_s * h;
            k += 1.0;
        }
        self.damping_ns_per_m = b;
        self.zeta = zeta;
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
    /// The reason, from [`robot_damping_ns_per_m`].
    pub fn check_feasible(&self, kr_n_per_m: f64) -> Result<(), String> {
        let Some(law) = self.law else { return Ok(()) };
        self.human
            .check_feasible(law.zeta_min(), self.robot_mass_kg, kr_n_per_m)
            .map_err(|e| format!("adaptive damping: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_alternate_between_the_goal_and_the_start() {
        let r = Reach::standard();
        let (c, u) = (Vec2::new(0.35, 0.16), Vec2::new(1.0, 0.0));
        let (start, goal) = r.ends(c, u);
        assert!((start - Vec2::new(0.325, 0.16)).norm() < 1e-12 && (goal - Vec2::new(0.375, 0.16)).norm() < 1e-12);
        let p = r.phase(0.0, c, u);
        assert!(p.outward && p.target_m == goal && p.origin_m == start);
        let back = r.phase(4.0, c, u);
        assert!(!back.outward && back.target_m == start && back.origin_m == goal);
        assert!(r.phase(6.5, c, u).outward);
    }

    #[test]
    fn robot_damping_for_the_ratio_worked() {
        // Standard: M = 1.5 + 2.0 = 3.5 kg, K = 300 + 100 = 400 N/m: critical 2√1400 = 74.833 N·s/m.
        let r = Reach::standard();
        assert!((r.critical_damping_ns_per_m() - 74.833_147_7).abs() < 1e-6);
        // ζ = 0.65: 48.642 − 25 = 23.642; ζ = 1: 49.833.
        assert!((r.robot_damping_ns_per_m(0.65) - 23.641_546).abs() < 1e-5);
        assert!((r.robot_damping_ns_per_m(1.0) - 49.833_148).abs() < 1e-5);
        // A ζ the patient's own damping exceeds: no negative damping.
        assert!(r.robot_damping_ns_per_m(0.2).abs() < f64::MIN_POSITIVE);
        assert!(r.check_feasible().is_ok());
        let weak = Reach { damping: DampingLaw::Fixed { zeta: 0.2 }, ..r };
        assert!(weak.check_feasible().expect_err("infeasible").contains("infeasible"));
    }

    #[test]
    fn adaptive_damping_worked() {
        // Healthy arm (1.5 kg, 25 N·s/m, 300 N/m), M_r 2.0 kg. K_r = 0 (active): critical
        // 2√(3.5·300) = 64.807 N·s/m; ζ = 1 → 39.807. K_r = 100 (resistive): 2√1400 = 74.833 →
        // ζ = 0.65: 23.642.
        let a = AdaptiveDamping { law: Some(DampingLaw::Fixed { zeta: 1.0 }), ..AdaptiveDamping::off() };
        assert!((a.robot_damping_ns_per_m(1.0, 0.0) - 39.807_406).abs() < 1e-5);
        assert!((a.robot_damping_ns_per_m(0.65, 100.0) - 23.641_546).abs() < 1e-5);
        assert!(a.check_feasible(0.0).is_ok() && AdaptiveDamping::off().check_feasible(0.0).is_ok());
        // ζ = 0.3 with K_r = 0 needs 19.44 − 25 < 0: refused.
        let weak = AdaptiveDamping { law: Some(DampingLaw::Fixed { zeta: 0.3 }), ..a };
        assert!(weak.check_feasible(0.0).expect_err("infeasible").contains("infeasible"));
    }

    #[test]
    fn the_admittance_settles_where_the_spring_balances_the_push() {
        // 10 N against K_r = 100 N/m: 0.1 m, at rest, whatever the law.
        for law in [DampingLaw::Fixed { zeta: 0.65 }, DampingLaw::Fixed { zeta: 1.0 }, DampingLaw::Graded] {
            let r = Reach { damping: law, ..Reach::standard() };
            let mut a = ReachAdmittance::default();
            for _ in 0..20_000 {
                a.step(&r, 10.0, a.along_m, 0.001);
            }
            assert!((a.along_m - 0.1).abs() < 1e-6 && a.velocity_m_per_s.abs() < 1e-6, "{law:?}: {a:?}");
        }
    }
}
