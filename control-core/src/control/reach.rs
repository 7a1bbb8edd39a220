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

use crate::config::Reach;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AdaptiveDamping, DampingLaw};
    use crate::model::math::Vec2;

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
        assert!(weak.check_feasible().expect_err("infeasible").to_string().contains("infeasible"));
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
        assert!(weak.check_feasible(0.0).expect_err("infeasible").to_string().contains("infeasible"));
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
