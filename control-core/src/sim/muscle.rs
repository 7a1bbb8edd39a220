//! McKibben pneumatic muscles on pulleys, with proportional valves (SPEC §4).
//!
//! Force follows the Tondu–Lopez static model normalised to the rated force:
//! `F(P, ε) = F_max (P/P_max) ((1−ε)² − (1−ε_max)²) / (1 − (1−ε_max)²)`, zero at the maximum
//! shortening `ε_max` (34 %) and never negative. Each pair pulls on pulleys: pair 1 on the
//! shoulder, pair 2 on the elbow, pair 3 (bi-articular) on both. The flexor's contraction is
//! `ε0 + r Δφ / L0`, the extensor's `ε0 − r Δφ / L0`, with `φ = (θ1, θ2, θ1 + θ2)`. Valves are a
//! first-order lag toward the commanded pressure, limited to `[0, P_max]`.

use crate::config::MuscleConfig;
use crate::control::pressure::pair_angles;
use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;

/// Velocity scale of the smoothed braid friction, rad/s.
const HYSTERESIS_SMOOTHING_RAD_PER_S: f64 = 0.01;

/// Force of one muscle at pressure `p_pa` and contraction `eps`, N.
#[must_use]
pub fn muscle_force(cfg: &MuscleConfig, p_pa: f64, eps: f64) -> f64 {
    let b0 = (1.0 - cfg.max_shortening).powi(2);
    // Contraction limited to 0..ε_max: no more than the rated force when stretched past its
    // rest length, nothing once fully shortened.
    let eps = eps.clamp(0.0, cfg.max_shortening);
    let shape = ((1.0 - eps).powi(2) - b0) / (1.0 - b0);
    (cfg.max_force_n * (p_pa / cfg.max_pressure_pa) * shape).max(0.0)
}

/// The six muscles and their valves.
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleBank {
    cfg: MuscleConfig,
    rest_angles: [f64; 3],
    pressures_pa: [f64; 6],
    commanded_pa: [f64; 6],
    jammed_open: [bool; 6],
}

impl MuscleBank {
    /// Muscles at rest at posture `rest`, all at pressure `initial_pa`.
    #[must_use]
    pub fn new(cfg: MuscleConfig, rest: JointAngles, initial_pa: [f64; 6]) -> Self {
        Self {
            cfg,
            rest_angles: pair_angles(rest),
            pressures_pa: initial_pa,
            commanded_pa: initial_pa,
            jammed_open: [false; 6],
        }
    }

    /// Sets the valve commands, Pa (limited to `[0, P_max]`; non-finite values are ignored).
    pub fn command(&mut self, pressures_pa: [f64; 6]) {
        for (c, p) in self.commanded_pa.iter_mut().zip(pressures_pa) {
            if p.is_finite() {
                *c = p.clamp(0.0, self.cfg.max_pressure_pa);
            }
        }
    }

    /// Jams valve `index` fully open (fault injection): the muscle fills toward the supply
    /// pressure whatever the command.
    pub fn jam_valve_open(&mut self, index: usize) {
        if let Some(j) = self.jammed_open.get_mut(index) {
            *j = true;
        }
    }

    /// Advances the valves by `dt_secs`.
    pub fn step(&mut self, dt_secs: f64) {
        let a = (dt_secs / self.cfg.valve_time_constant_secs).min(1.0);
        for i in 0..6 {
            let goal = if self.jammed_open[i] { self.cfg.max_pressure_pa } else { self.commanded_pa[i] };
            self.pressures_pa[i] += (goal - self.pressures_pa[i]) * a;
        }
    }

    /// Present pressures `[1+, 1−, 2+, 2−, 3+, 3−]`, Pa.
    #[must_use]
    pub const fn pressures_pa(&self) -> [f64; 6] {
        self.pressures_pa
    }

    /// Joint torques the muscles produce at posture `q` moving at `dq` (rad/s), N·m.
    #[must_use]
    pub fn joint_torque(&self, q: JointAngles, dq: Vec2) -> Vec2 {
        let phi = pair_angles(q);
        let dphi = [dq.x, dq.y, dq.x + dq.y];
        let mut pair = [0.0; 3];
        for i in 0..3 {
            let r = self.cfg.pulley_radius_m[i];
            let d = r * (phi[i] - self.rest_angles[i]) / self.cfg.rest_length_m;
            let eps0 = self.cfg.rest_contraction;
            let f_flex = muscle_force(&self.cfg, self.pressures_pa[2 * i], eps0 + d);
            let f_ext = muscle_force(&self.cfg, self.pressures_pa[2 * i + 1], eps0 - d);
            let friction = if self.cfg.hysteresis_ratio > 0.0 {
                let rated = self.cfg.max_force_n / self.cfg.max_pressure_pa;
                let f = self.cfg.hysteresis_ratio * rated * (self.pressures_pa[2 * i] + self.pressures_pa[2 * i + 1]);
                f * crate::sim::arm::smooth_sign(dphi[i] / HYSTERESIS_SMOOTHING_RAD_PER_S)
            } else {
                0.0
            };
            pair[i] = r * (f_flex - f_ext - friction);
        }
        Vec2::new(pair[0] + pair[2], pair[1] + pair[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RobotConfig;

    #[test]
    fn rated_force_and_zero_at_max_shortening() {
        let cfg = RobotConfig::simulator_default().muscles;
        assert!((muscle_force(&cfg, cfg.max_pressure_pa, 0.0) - 400.0).abs() < 1e-9);
        assert!(muscle_force(&cfg, cfg.max_pressure_pa, 0.34).abs() < 1e-9);
        assert!(muscle_force(&cfg, cfg.max_pressure_pa, 0.5).abs() < f64::EPSILON);
    }

    #[test]
    fn pair_stiffness_matches_the_analytic_model_and_the_identified_map() {
        // At rest the pair stiffness is k = β P+ with
        // β = (r²/L0)·(F_max/P_max)·4(1−ε0)/(1−(1−ε_max)²). Measure k = −dτ/dφ of the
        // modelled shoulder pair at 200 kPa by finite differences and compare.
        let robot = RobotConfig::simulator_default();
        let rest = robot.arm.inverse(robot.rest_tip_m, robot.elbow, 0.1).expect("rest");
        let p = 200_000.0;
        let bank = MuscleBank::new(robot.muscles, rest, [p; 6]);
        let h = 1e-5;
        let plus = bank.joint_torque(JointAngles::new(rest.theta1_rad + h, rest.theta2_rad), Vec2::zeros());
        let minus = bank.joint_torque(JointAngles::new(rest.theta1_rad - h, rest.theta2_rad), Vec2::zeros());
        // Moving θ1 stretches pairs 1 and 3: τ1 stiffness is k1 + k3 = 2 p / b.
        let k_measured = -(plus.x - minus.x) / (2.0 * h);
        let m = robot.muscles;
        let r = m.pulley_radius_m[0];
        let beta = r * r / m.rest_length_m * (m.max_force_n / m.max_pressure_pa) * 4.0 * (1.0 - m.rest_contraction)
            / (1.0 - (1.0 - m.max_shortening).powi(2));
        let k_expected = 2.0 * p * beta;
        assert!((k_measured - k_expected).abs() / k_expected < 1e-3, "{k_measured} vs {k_expected}");
        // 2.6610e-5 N·m/rad per Pa, worked by hand in the shipped config's comment.
        assert!((beta - 2.6610e-5).abs() < 1e-8, "{beta}");
        // The identified map of the shipped config agrees within 2 % of the pair's range.
        let k_identified = crate::procedures::identify::stiffness_at(&robot.pressure_map[0], p);
        assert!((k_identified - p * beta).abs() < 0.02 * 540_000.0 * beta, "{k_identified} vs {}", p * beta);
    }

    #[test]
    fn valves_lag_with_their_time_constant() {
        let robot = RobotConfig::simulator_default();
        let rest = robot.arm.inverse(robot.rest_tip_m, robot.elbow, 0.1).expect("rest");
        let mut bank = MuscleBank::new(robot.muscles, rest, [0.0; 6]);
        bank.command([100_000.0; 6]);
        for _ in 0..20 {
            bank.step(0.001);
        }
        // After one time constant (20 ms), a discrete first-order lag reaches 1 − (1 − 0.05)^20 ≈ 64 %.
        let p = bank.pressures_pa()[0];
        assert!((p - 100_000.0 * (1.0 - 0.95_f64.powi(20))).abs() < 1.0, "{p}");
    }
}
