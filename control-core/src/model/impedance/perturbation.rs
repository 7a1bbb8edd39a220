//! The assessment's perturbation (seed 002, Fig. 2): at a held posture, short pulses in eight
//! directions, each out and back — `A sin⁴(π s/T)` (smooth to the acceleration, so the robot
//! can follow it and the estimate sees no force step), a pause between them so the arm
//! settles. The plan gives the offset the robot adds to the held target at any time; it is
//! `Copy` and computes without allocating (it runs in the control tick).

use crate::model::math::Vec2;
use std::f64::consts::{FRAC_PI_4, PI};

/// Directions of the pulses.
pub const DIRECTIONS: u32 = 8;

/// How long before a pulse its fit window opens, s.
pub const WINDOW_LEAD_SECS: f64 = 0.1;

/// A perturbation plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerturbationPlan {
    /// When the first pulse starts (after the arm settled at the posture), s.
    pub start_secs: f64,
    /// Peak offset of the robot's target, m.
    pub amplitude_m: f64,
    /// Length of one pulse, s.
    pub pulse_secs: f64,
    /// From one pulse's start to the next's, s.
    pub period_secs: f64,
    /// How many times the eight directions are gone through.
    pub rounds: u32,
}

impl PerturbationPlan {
    /// 14 mm of target offset (the stiff passive stage takes the hand about as far), 200 ms
    /// pulses 600 ms apart, eight rounds (64 pulses, 40 s), from 1 s. Against the healthy
    /// virtual patient's 0.3 N of slow motor noise, which the hand's displacement picks up
    /// and least squares then partly reads as stiffness, 8 mm in five rounds leaves the
    /// stiffness up to 8.6% off over 36 runs, 10 mm in eight 5.6%, this 3.7% (the guide's impedance chapter).
    #[must_use]
    pub const fn standard() -> Self {
        Self { start_secs: 1.0, amplitude_m: 0.014, pulse_secs: 0.2, period_secs: 0.6, rounds: 8 }
    }

    /// Number of pulses.
    #[must_use]
    pub const fn pulses(&self) -> u32 {
        DIRECTIONS * self.rounds
    }

    /// When the last pulse has ended and the arm has settled, s.
    #[must_use]
    pub fn end_secs(&self) -> f64 {
        self.start_secs + f64::from(self.pulses()) * self.period_secs + 0.5
    }

    /// The fit window `t_secs` is in: pulse `k`'s number `k + 1` from [`WINDOW_LEAD_SECS`]
    /// before it starts (the baseline before the push) to as long again as the pulse after it
    /// ends (the settling), at most one period; 0 outside every window.
    #[must_use]
    pub fn window(&self, t_secs: f64) -> u32 {
        if self.period_secs <= 0.0 {
            return 0;
        }
        let since = t_secs - self.start_secs + WINDOW_LEAD_SECS;
        if since < 0.0 {
            return 0;
        }
        let k = (since / self.period_secs).floor();
        if k >= f64::from(self.pulses()) {
            return 0;
        }
        let s = since - k * self.period_secs;
        if s <= (WINDOW_LEAD_SECS + 2.0 * self.pulse_secs).min(self.period_secs) { k as u32 + 1 } else { 0 }
    }

    /// The unit direction of pulse `k` (0°, 45°, … in turn).
    #[must_use]
    pub fn direction(k: u32) -> Vec2 {
        let a = f64::from(k % DIRECTIONS) * FRAC_PI_4;
        Vec2::new(a.cos(), a.sin())
    }

    /// The target offset and its velocity at `t_secs`.
    #[must_use]
    pub fn offset(&self, t_secs: f64) -> (Vec2, Vec2) {
        let since = t_secs - self.start_secs;
        if since < 0.0 || self.period_secs <= 0.0 {
            return (Vec2::zeros(), Vec2::zeros());
        }
        let k = (since / self.period_secs).floor();
        if k >= f64::from(self.pulses()) {
            return (Vec2::zeros(), Vec2::zeros());
        }
        let s = since - k * self.period_secs;
        if s > self.pulse_secs {
            return (Vec2::zeros(), Vec2::zeros());
        }
        let c = PI / self.pulse_secs;
        let (sn, cs) = (c * s).sin_cos();
        let dir = Self::direction(k as u32);
        (dir * (self.amplitude_m * sn.powi(4)), dir * (4.0 * self.amplitude_m * c * sn.powi(3) * cs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_go_out_and_back_in_eight_directions() {
        let p = PerturbationPlan::standard();
        assert_eq!(p.pulses(), 64);
        // Before the start, between pulses and after the last: nothing.
        assert_eq!(p.offset(0.5).0, Vec2::zeros());
        assert_eq!(p.offset(1.0 + 0.3).0, Vec2::zeros());
        assert_eq!(p.offset(p.end_secs()).0, Vec2::zeros());
        // The first pulse's peak (s = T/2): 14 mm along +x, at rest.
        let (x, v) = p.offset(1.1);
        assert!((x - Vec2::new(0.014, 0.0)).norm() < 1e-15 && v.norm() < 1e-12);
        // The third pulse points along +y; the fifth along −x.
        assert!((p.offset(1.0 + 2.0 * 0.6 + 0.1).0 - Vec2::new(0.0, 0.014)).norm() < 1e-12);
        assert!((p.offset(1.0 + 4.0 * 0.6 + 0.1).0 - Vec2::new(-0.014, 0.0)).norm() < 1e-12);
        // Windows: pulse 1 from 0.9 s to 1.4 s, none from 1.4 s to the next's 1.5 s, pulse 2 then.
        assert_eq!((p.window(0.85), p.window(0.95), p.window(1.39), p.window(1.45), p.window(1.55)), (0, 1, 1, 0, 2));
        assert_eq!(p.window(1.0 + 63.0 * 0.6 + 0.2), 64);
        assert_eq!(p.window(1.0 + 64.0 * 0.6 - 0.05), 0);
        // The velocity is the offset's derivative.
        let (t, h) = (1.05, 1e-6);
        let numeric = (p.offset(t + h).0 - p.offset(t - h).0) / (2.0 * h);
        assert!((numeric - p.offset(t).1).norm() < 1e-6);
    }
}
