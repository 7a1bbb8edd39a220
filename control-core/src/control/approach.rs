//! The approach: when a change of stage, of a plan block or of the path puts the stage's
//! target away from the command (or a session starts away from its stage's path), the command
//! is brought there on a minimum-jerk path (Flash & Hogan 1985) at a bounded speed before the
//! stage's own movement starts. The stage's clock holds meanwhile (as in a pause), so its path
//! then starts from where the approach ended, with no jump.
//!
//! A minimum-jerk path over a distance `D` in a time `T` peaks at `15/8 · D/T` halfway; the
//! approach takes `T = max(15/8 · D/v, ramp)`, so it never moves faster than the approach speed
//! `v` and lasts at least the stage ramp, over which the stiffness blends from the stage left
//! to the stage entered. Its acceleration peaks at `(10/√3) · D/T²` (5.77 D/T²).
//!
//! The handle force this asks of the arm: the hand lags the command by about `v·2ζ/ω` (the
//! damping's share at speed `v`) plus `m·a/k` (the inertia's): for the seed-000 robot at
//! 400–1000 N/m, 50 mm/s and the 2.5 kg of the arm and limb, some millimetres, a few newtons of
//! control force (measured on the virtual patients: at most 4.8 N once the stage left has
//! faded out, see `control-core/tests/approach.rs`). The bound the tests hold every approach
//! to is [`APPROACH_FORCE_LIMIT_N`].
//!
//! The approach starts at the hand, not at the command: a stage's own law may hold the command
//! well away from the hand (force training's offset against the patient's push, the
//! active-assistive command along the path at 20 N/m), and a rising stiffness on that gap would
//! pull the hand across it. The force the gap made fades out over the stage ramp instead.

use crate::model::math::Vec2;
use crate::model::stage::Stage;

/// Closer than this, the stage's target counts as where the command is: no approach, m. The
/// seed-000 tracking error of a healthy arm is some millimetres; the encoders resolve 0.1 mm.
pub const APPROACH_MIN_DISTANCE_M: f64 = 0.002;

/// The largest handle force an approach may take, N: what the tests hold every approach to, on
/// the healthy and the impaired virtual patients, once what the stage left (a patient's push
/// against force training's desired force) has faded out over the ramp. 15 N is a quarter of
/// the safety force limit of 60 N and half the 30 N force training itself asks the patient to
/// push with: a firm guiding hand, well clear of anything that trips, and three times what the
/// approach was measured to take (4.8 N at most, the impaired patient).
pub const APPROACH_FORCE_LIMIT_N: f64 = 15.0;

/// An approach under way: from where the command was to where the stage's path is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Approach {
    /// The stage whose path it approaches.
    pub stage: Stage,
    /// Where it started, m.
    pub from_m: Vec2,
    /// Where it ends: the stage's target, m.
    pub to_m: Vec2,
    /// How long it takes (paused time not counted), s.
    pub duration_secs: f64,
    /// Time run so far (paused time not counted), s.
    pub elapsed_secs: f64,
}

impl Approach {
    /// An approach from `from_m` to `to_m` at no more than `speed_m_per_s`, lasting at least
    /// `min_secs` (the stage ramp).
    #[must_use]
    pub fn plan(stage: Stage, from_m: Vec2, to_m: Vec2, speed_m_per_s: f64, min_secs: f64) -> Self {
        let d = (to_m - from_m).norm();
        let at_speed = if speed_m_per_s > 0.0 { 1.875 * d / speed_m_per_s } else { 0.0 };
        // At least one control period, so the end is reached in a tick and not at once.
        let duration_secs = at_speed.max(min_secs).max(1e-3);
        Self { stage, from_m, to_m, duration_secs, elapsed_secs: 0.0 }
    }

    /// The distance covered, m.
    #[must_use]
    pub fn distance_m(&self) -> f64 {
        (self.to_m - self.from_m).norm()
    }

    /// Share of the time run, 0 to 1.
    #[must_use]
    pub fn progress(&self) -> f64 {
        if self.duration_secs > 0.0 { (self.elapsed_secs / self.duration_secs).clamp(0.0, 1.0) } else { 1.0 }
    }

    /// Whether it has ended.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.elapsed_secs >= self.duration_secs
    }

    /// The point and velocity of the path now: `from + (to − from)·s(τ)`, `s = 10τ³ − 15τ⁴ + 6τ⁵`.
    #[must_use]
    pub fn state(&self) -> (Vec2, Vec2) {
        let tau = self.progress();
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * 6.0f64.mul_add(t2, 15.0f64.mul_add(-tau, 10.0));
        let ds = if self.duration_secs > 0.0 { 30.0 * t2 * (t2 - 2.0 * tau + 1.0) / self.duration_secs } else { 0.0 };
        let span = self.to_m - self.from_m;
        (self.from_m + span * s, span * ds)
    }

    /// Runs `dt_secs` on.
    pub fn advance(&mut self, dt_secs: f64) {
        self.elapsed_secs = (self.elapsed_secs + dt_secs).min(self.duration_secs);
    }
}

/// An approach starting or ending, for the session's events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ApproachChange {
    /// An approach began at `t_secs` (the controller's time).
    Started {
        /// When, s.
        t_secs: f64,
        /// The approach.
        approach: Approach,
    },
    /// An approach ended at `t_secs`: `completed` when it reached its end, false when a
    /// change or a trip cut it short.
    Ended {
        /// When, s.
        t_secs: f64,
        /// The approach as it stood.
        approach: Approach,
        /// Whether it reached its end.
        completed: bool,
    },
}

impl ApproachChange {
    /// The same change at `t_secs` (the loop's time of the tick it happened in, where the
    /// controller's is the device's).
    #[must_use]
    pub const fn at(self, t: f64) -> Self {
        match self {
            Self::Started { approach, .. } => Self::Started { t_secs: t, approach },
            Self::Ended { approach, completed, .. } => Self::Ended { t_secs: t, approach, completed },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_jerk_peaks_at_the_approach_speed_and_ends_at_rest() {
        // 150 mm at 50 mm/s: T = 1.875 · 0.15 / 0.05 = 5.625 s; the peak speed, halfway, is
        // 30/16 · D/T = 0.05 m/s exactly.
        let mut a = Approach::plan(Stage::ForceTraining, Vec2::new(0.35, 0.16), Vec2::new(0.5, 0.16), 0.05, 1.0);
        assert!((a.duration_secs - 5.625).abs() < 1e-12);
        let mut peak: f64 = 0.0;
        let mut last = a.state().0;
        while !a.is_done() {
            a.advance(0.001);
            let (p, v) = a.state();
            peak = peak.max(v.norm());
            // Never a step: at 50 mm/s a tick moves at most 50 µm.
            assert!((p - last).norm() <= 0.05 * 0.001 + 1e-9);
            last = p;
        }
        assert!((peak - 0.05).abs() < 1e-6, "{peak}");
        let (p, v) = a.state();
        assert!((p - Vec2::new(0.5, 0.16)).norm() < 1e-12 && v.norm() < 1e-12);
    }

    #[test]
    fn a_short_approach_lasts_the_ramp() {
        // 10 mm at 50 mm/s would take 0.375 s; the ramp of 1 s is longer.
        let a = Approach::plan(Stage::Passive, Vec2::zeros(), Vec2::new(0.01, 0.0), 0.05, 1.0);
        assert!((a.duration_secs - 1.0).abs() < 1e-12);
        // Halfway on a minimum-jerk path is halfway in space.
        let half = Approach { elapsed_secs: 0.5, ..a };
        assert!((half.state().0.x - 0.005).abs() < 1e-12);
    }
}
