//! The identification probe: a virtual engineer's hand (or a motorised fixture) that holds the
//! handle at points on a small circle around the rest posture, one after the other, for
//! `tonus identify`. It is a stiff spring-damper toward its present set point, so the arm sits
//! where the probe puts it and the force sensor reads what the muscles push back with.
//!
//! The set point moves from point to point along a smoothstep in `move_secs` and then holds
//! for `hold_secs`; a full cycle visits `points` points.

use crate::model::math::{Vec2, Vec2Ext};

/// How the probe moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeConfig {
    /// Centre of the circle (the robot's rest tip), m.
    pub centre_m: Vec2,
    /// Radius of the circle, m.
    pub radius_m: f64,
    /// Points per cycle.
    pub points: u32,
    /// Time spent moving to the next point, s.
    pub move_secs: f64,
    /// Time held still at each point, s.
    pub hold_secs: f64,
    /// Stiffness of the hand toward its set point, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping of the hand, N·s/m.
    pub damping_ns_per_m: f64,
}

impl ProbeConfig {
    /// The probe `tonus identify` expects: 10 mm circle, 8 points, 0.25 s a point, a firm hand.
    #[must_use]
    pub const fn around(centre_m: Vec2) -> Self {
        Self {
            centre_m,
            radius_m: 0.010,
            points: 8,
            move_secs: 0.05,
            hold_secs: 0.2,
            stiffness_n_per_m: 30000.0,
            // About critical with the arm's ~2.3 kg at the tip: still within 0.1 s of a move.
            damping_ns_per_m: 500.0,
        }
    }

    /// Length of one cycle, s.
    #[must_use]
    pub fn cycle_secs(&self) -> f64 {
        f64::from(self.points) * (self.move_secs + self.hold_secs)
    }

    fn point(&self, k: u32) -> Vec2 {
        let angle = std::f64::consts::TAU * f64::from(k % self.points.max(1)) / f64::from(self.points.max(1));
        self.centre_m + Vec2::from_angle(angle) * self.radius_m
    }

    /// The set point at time `t_secs`.
    #[must_use]
    pub fn set_point(&self, t_secs: f64) -> Vec2 {
        let slot = self.move_secs + self.hold_secs;
        if slot <= 0.0 || t_secs < 0.0 {
            return self.point(0);
        }
        let n = (t_secs / slot).floor();
        let k = (n as u64 % u64::from(self.points.max(1))) as u32;
        let into = t_secs - n * slot;
        // The first move starts from the centre, where the arm rests.
        let from = if n < 1.0 { self.centre_m } else { self.point(k + self.points.max(1) - 1) };
        let to = self.point(k);
        if into >= self.move_secs {
            return to;
        }
        let s = into / self.move_secs;
        from + (to - from) * (s * s * (3.0 - 2.0 * s))
    }

    /// The force the probe exerts on the handle at `tip_m` moving at `velocity_m_per_s`, N.
    #[must_use]
    pub fn force_n(&self, t_secs: f64, tip_m: Vec2, velocity_m_per_s: Vec2) -> Vec2 {
        (self.set_point(t_secs) - tip_m) * self.stiffness_n_per_m - velocity_m_per_s * self.damping_ns_per_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visits_the_circle_and_holds() {
        let p = ProbeConfig::around(Vec2::new(0.35, 0.16));
        // Held at point 0 (angle 0) during the hold of the first slot.
        let a = p.set_point(0.1);
        assert!((a - Vec2::new(0.36, 0.16)).norm() < 1e-12, "{a:?}");
        // Second slot held at 45°.
        let b = p.set_point(0.25 + 0.1);
        let expected = Vec2::new(0.35 + 0.01 * 0.5_f64.sqrt(), 0.16 + 0.01 * 0.5_f64.sqrt());
        assert!((b - expected).norm() < 1e-12, "{b:?}");
        // Halfway through a move, the smoothstep is at one half.
        let mid = p.set_point(0.25 + 0.025);
        let half = (Vec2::new(0.36, 0.16) + expected) * 0.5;
        assert!((mid - half).norm() < 1e-12);
        // After a full cycle it is back at point 0.
        assert!((p.set_point(p.cycle_secs() + 0.1) - a).norm() < 1e-12);
    }

    #[test]
    fn pulls_toward_its_set_point() {
        let p = ProbeConfig::around(Vec2::zeros());
        let f = p.force_n(0.1, Vec2::zeros(), Vec2::zeros());
        // 10 mm short of (0.01, 0) with 30 000 N/m: 300 N toward +x.
        assert!((f.x - 300.0).abs() < 1e-9 && f.y.abs() < 1e-9);
    }
}
