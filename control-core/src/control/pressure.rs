//! The pressure map (seed 000, eq. 9) and the pressure controller of Fig. 4.
//!
//! Open loop: the commanded mechanical stiffness gives each pair's muscle stiffness `k_i^cmd`
//! (eq. 8) and its mean pressure `P+_i = a_i k_i² + b_i k_i + c_i` (eq. 9).
//! Feedback: the Cartesian control force maps to joint torques by `Jᵀ`, the joint torques are
//! split over the three pairs (minimum-norm split of `τ1 = u1 + u3`, `τ2 = u2 + u3`) and each
//! pair torque becomes a pressure difference with gain `k_w`. Tonus adds an equilibrium
//! feed-forward `u_ff,i = k_i (φ_cmd,i − φ_rest,i)` so the muscles' own spring acts around the
//! command rather than around the rest posture (without it a stiffer arm would pull harder
//! toward the middle of the path). Each muscle gets `P+_i ± ΔP_i`, limited to `[0, P_max]`.

use crate::config::{PressureMapCoeffs, RobotConfig};
use crate::model::kinematics::{ArmGeometry, JointAngles};
use crate::model::math::{Mat2, Vec2};
use crate::model::stiffness::{MuscleStiffness, StiffnessRange};

/// Mean pressure of one pair for stiffness `k` (eq. 9), Pa, before limits.
#[must_use]
pub fn mean_pressure(c: &PressureMapCoeffs, k_nm_per_rad: f64) -> f64 {
    c.a * k_nm_per_rad * k_nm_per_rad + c.b * k_nm_per_rad + c.c
}

/// Pair coordinates `φ = (θ1, θ2, θ1 + θ2)`.
#[must_use]
pub fn pair_angles(q: JointAngles) -> [f64; 3] {
    [q.theta1_rad, q.theta2_rad, q.theta1_rad + q.theta2_rad]
}

/// Minimum-norm split of joint torques over the pairs: `u = Bᵀ(BBᵀ)⁻¹τ` with
/// `B = [[1, 0, 1], [0, 1, 1]]`, i.e. `u1 = (2τ1 − τ2)/3`, `u2 = (2τ2 − τ1)/3`, `u3 = (τ1 + τ2)/3`.
#[must_use]
pub fn split_torque(tau_nm: Vec2) -> [f64; 3] {
    let (t1, t2) = (tau_nm.x, tau_nm.y);
    [(2.0 * t1 - t2) / 3.0, (2.0 * t2 - t1) / 3.0, (t1 + t2) / 3.0]
}

/// What the pressure controller produced, with its breakdown.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PressureCommand {
    /// Muscle stiffness the open loop realises (after the pair ranges), N·m/rad.
    pub muscle_stiffness: MuscleStiffness,
    /// True when the mechanical stiffness command needed a pair outside its range.
    pub stiffness_limited: bool,
    /// Mean pressure per pair, Pa.
    pub mean_pa: [f64; 3],
    /// Pressure difference per pair, Pa.
    pub delta_pa: [f64; 3],
    /// Commanded pressures `[1+, 1−, 2+, 2−, 3+, 3−]`, Pa, within `[0, P_max]`.
    pub pressures_pa: [f64; 6],
    /// True when a muscle pressure hit 0 or `P_max`.
    pub pressure_limited: bool,
}

/// The Fig. 4 pressure controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PressureController {
    arm: ArmGeometry,
    map: [PressureMapCoeffs; 3],
    kw_pa_per_nm: [f64; 3],
    ranges: [StiffnessRange; 3],
    max_pressure_pa: f64,
    rest_angles: [f64; 3],
}

impl PressureController {
    /// Builds the controller from a (validated) robot config.
    #[must_use]
    pub fn new(robot: &RobotConfig) -> Self {
        let rest = robot.arm.inverse(robot.rest_tip_m, robot.elbow, robot.singularity_margin).unwrap_or_default();
        Self {
            arm: robot.arm,
            map: robot.pressure_map,
            kw_pa_per_nm: robot.torque_gain_pa_per_nm,
            ranges: robot.stiffness_range,
            max_pressure_pa: robot.muscles.max_pressure_pa,
            rest_angles: pair_angles(rest),
        }
    }

    /// One step. `k_mech` is the commanded mechanical endpoint stiffness (N/m), `q` the
    /// measured posture, `q_cmd` the posture of the command (if reachable), `force_n` the
    /// Cartesian feedback force.
    #[must_use]
    pub fn update(&self, k_mech: Mat2, q: JointAngles, q_cmd: Option<JointAngles>, force_n: Vec2) -> PressureCommand {
        self.update_with_jacobian(k_mech, self.arm.jacobian(q), q_cmd, force_n)
    }

    /// [`PressureController::update`] with the Jacobian at the measured posture at hand.
    #[must_use]
    pub fn update_with_jacobian(
        &self,
        k_mech: Mat2,
        j: Mat2,
        q_cmd: Option<JointAngles>,
        force_n: Vec2,
    ) -> PressureCommand {
        let required = MuscleStiffness::from_endpoint_with_jacobian(k_mech, j).to_array();
        let mut k = [0.0; 3];
        let mut stiffness_limited = false;
        for i in 0..3 {
            let r = self.ranges[i];
            k[i] = required[i].clamp(r.min_nm_per_rad, r.max_nm_per_rad);
            stiffness_limited |= !r.contains(required[i]);
        }
        let tau = j.transpose() * force_n;
        let u_fb = split_torque(tau);
        let phi_cmd = q_cmd.map(pair_angles);
        let mut out = PressureCommand {
            muscle_stiffness: MuscleStiffness::from_array(k),
            stiffness_limited,
            ..PressureCommand::default()
        };
        for i in 0..3 {
            let u_ff = phi_cmd.map_or(0.0, |p| k[i] * (p[i] - self.rest_angles[i]));
            let mean = mean_pressure(&self.map[i], k[i]).clamp(0.0, self.max_pressure_pa);
            let delta = self.kw_pa_per_nm[i] * (u_ff + u_fb[i]);
            out.mean_pa[i] = mean;
            out.delta_pa[i] = delta;
            for (j, p) in [mean + delta, mean - delta].into_iter().enumerate() {
                let limited = p.clamp(0.0, self.max_pressure_pa);
                out.pressure_limited |= (limited - p).abs() > 0.0;
                out.pressures_pa[2 * i + j] = limited;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::math::Mat2Ext;

    #[test]
    fn eq9_quadratic() {
        let c = PressureMapCoeffs { a: 2.0, b: 3.0, c: 5.0 };
        assert!((mean_pressure(&c, 4.0) - (32.0 + 12.0 + 5.0)).abs() < 1e-12);
    }

    #[test]
    fn torque_split_reproduces_joint_torques() {
        let u = split_torque(Vec2::new(3.0, -1.5));
        assert!((u[0] + u[2] - 3.0).abs() < 1e-12 && (u[1] + u[2] + 1.5).abs() < 1e-12);
        // Minimum norm: u is in the row space of B, i.e. u3 = u1 + u2.
        assert!((u[2] - (u[0] + u[1])).abs() < 1e-12);
    }

    #[test]
    fn pressures_stay_within_limits_and_push_the_right_way() {
        let robot = RobotConfig::simulator_default();
        let pc = PressureController::new(&robot);
        let q = robot.arm.inverse(robot.rest_tip_m, robot.elbow, 0.1).expect("rest reachable");
        // No feedback, command at rest: equal pressures on both sides of every pair.
        let out = pc.update(Mat2::diag(83.0, 83.0), q, Some(q), Vec2::zeros());
        for i in 0..3 {
            assert!((out.pressures_pa[2 * i] - out.pressures_pa[2 * i + 1]).abs() < 1e-6);
        }
        assert!(!out.stiffness_limited);
        // A huge force saturates but stays in [0, P_max].
        let out = pc.update(Mat2::diag(83.0, 83.0), q, Some(q), Vec2::new(0.0, 500.0));
        assert!(out.pressure_limited);
        assert!(out.pressures_pa.iter().all(|&p| (0.0..=robot.muscles.max_pressure_pa).contains(&p)));
    }
}
