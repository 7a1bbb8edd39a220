//! Target trajectories the patient follows (seed 000, eq. 14–15).

use crate::model::math::{Vec2, Vec2Ext};
use serde::{Deserialize, Serialize};

/// A target oscillating along a straight line: `p(t) = c + A sin(ω t) u`, `u = (cos φ, sin φ)`.
///
/// The seed-000 experiment is `c = (0.350, 0.160)` m, `A = 0.040` m, `ω = 0.1` rad/s, φ = π/2
/// (movement along y, cross direction along x).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory {
    /// Centre of the path, m.
    #[serde(with = "crate::model::math::serde_vec2")]
    pub centre_m: Vec2,
    /// Amplitude along the path, m.
    pub amplitude_m: f64,
    /// Angular frequency, rad/s.
    pub omega_rad_per_s: f64,
    /// Movement direction φ from the x axis, rad.
    pub direction_rad: f64,
}

/// Target position and velocity at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TargetState {
    /// Position, m.
    pub position_m: Vec2,
    /// Velocity, m/s.
    pub velocity_m_per_s: Vec2,
}

impl Trajectory {
    /// The seed-000 tracking target.
    #[must_use]
    pub const fn seed000() -> Self {
        Self {
            centre_m: Vec2::new(0.350, 0.160),
            amplitude_m: 0.040,
            omega_rad_per_s: 0.1,
            direction_rad: std::f64::consts::FRAC_PI_2,
        }
    }

    /// Unit vector of the movement direction.
    #[must_use]
    pub fn movement_dir(&self) -> Vec2 {
        Vec2::from_angle(self.direction_rad)
    }

    /// Unit vector of the cross direction (movement turned by +90°).
    #[must_use]
    pub fn cross_dir(&self) -> Vec2 {
        self.movement_dir().perp_ccw()
    }

    /// Target at time `t_secs`.
    #[must_use]
    pub fn at(&self, t_secs: f64) -> TargetState {
        self.at_along(t_secs, self.movement_dir())
    }

    /// Target at time `t_secs`, with the movement direction `u` already computed.
    #[must_use]
    pub fn at_along(&self, t_secs: f64, u: Vec2) -> TargetState {
        let (s, c) = (self.omega_rad_per_s * t_secs).sin_cos();
        TargetState {
            position_m: self.centre_m + u * (self.amplitude_m * s),
            velocity_m_per_s: u * (self.amplitude_m * self.omega_rad_per_s * c),
        }
    }

    /// The two ends of the path, m.
    #[must_use]
    pub fn endpoints(&self) -> [Vec2; 2] {
        let u = self.movement_dir() * self.amplitude_m;
        [self.centre_m - u, self.centre_m + u]
    }
}

/// A target going round a circle: `p(t) = c + R (cos ωt, sin ωt)` — the desired path of seed
/// 001's simulation (radius 150 mm at ω = π/3 rad/s), used by the force-training stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CirclePath {
    /// Centre of the circle, m.
    #[serde(with = "crate::model::math::serde_vec2")]
    pub centre_m: Vec2,
    /// Radius, m.
    pub radius_m: f64,
    /// Angular frequency ω (positive: counter-clockwise), rad/s.
    pub omega_rad_per_s: f64,
}

impl CirclePath {
    /// Target at time `t_secs`.
    #[must_use]
    pub fn at(&self, t_secs: f64) -> TargetState {
        let angle = self.omega_rad_per_s * t_secs;
        let speed = self.radius_m * self.omega_rad_per_s;
        TargetState { position_m: self.point(angle), velocity_m_per_s: Vec2::from_angle(angle).perp_ccw() * speed }
    }

    /// The point of the circle at `angle_rad` from its centre's +x direction.
    #[must_use]
    pub fn point(&self, angle_rad: f64) -> Vec2 {
        self.centre_m + Vec2::from_angle(angle_rad) * self.radius_m
    }

    /// The target's speed, m/s.
    #[must_use]
    pub fn speed_m_per_s(&self) -> f64 {
        (self.radius_m * self.omega_rad_per_s).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed000_target_values() {
        let tr = Trajectory::seed000();
        // t = 5π s: sin(0.5π) = 1 → p = (350, 200) mm, velocity 0.
        let s = tr.at(5.0 * std::f64::consts::PI);
        assert!((s.position_m.x - 0.350).abs() < 1e-12 && (s.position_m.y - 0.200).abs() < 1e-12);
        assert!(s.velocity_m_per_s.norm() < 1e-12);
        // t = 0: p = (350, 160) mm moving at 4 mm/s along +y.
        let s = tr.at(0.0);
        assert!((s.velocity_m_per_s.y - 0.004).abs() < 1e-12);
    }

    #[test]
    fn circle_values() {
        // R = 150 mm, ω = π/3: at t = 1.5 s the angle is π/2 → (c.x, c.y + 0.15), moving at
        // 0.15·π/3 = 0.157 m/s toward −x.
        let c = CirclePath {
            centre_m: Vec2::new(0.35, 0.175),
            radius_m: 0.15,
            omega_rad_per_s: std::f64::consts::FRAC_PI_3,
        };
        let s = c.at(1.5);
        assert!((s.position_m - Vec2::new(0.35, 0.325)).norm() < 1e-12);
        assert!((s.velocity_m_per_s - Vec2::new(-0.05 * std::f64::consts::PI, 0.0)).norm() < 1e-12);
        assert!((c.speed_m_per_s() - 0.05 * std::f64::consts::PI).abs() < 1e-12);
    }
}
