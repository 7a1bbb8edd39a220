//! Rigid-body dynamics of the planar two-link arm (no gravity: the arm moves in a horizontal
//! plane), with joint friction, the handle mass and the patient's limb mass at the tip.
//!
//! `M(q) q̈ + c(q, q̇) = τ_muscle + τ_friction + Jᵀ F_patient`, with
//! `M = M_links + Jᵀ m_tip J` and `c = c_links + Jᵀ m_tip J̇ q̇`. Integrated by semi-implicit
//! Euler at the control rate.

use crate::config::{LinkDynamics, RobotConfig};
use crate::model::kinematics::{ArmGeometry, ArmPose, JointAngles};
use crate::model::math::{Mat2, Mat2Ext, Vec2};

/// Velocity scale of the smoothed Coulomb friction, rad/s.
const COULOMB_SMOOTHING_RAD_PER_S: f64 = 0.01;

/// A smooth sign function, `x / √(1 + x²)`: the Coulomb friction law without the
/// discontinuity at zero velocity (cheaper than `tanh`, same limits).
#[must_use]
pub fn smooth_sign(x: f64) -> f64 {
    x / x.mul_add(x, 1.0).sqrt()
}

/// State of the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    /// Joint angles.
    pub q: JointAngles,
    /// Joint velocities, rad/s.
    pub dq: Vec2,
    /// Tip acceleration of the last step, m/s².
    pub tip_accel_m_per_s2: Vec2,
}

/// The arm plant.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmPlant {
    geometry: ArmGeometry,
    links: LinkDynamics,
    tip_mass_kg: f64,
    limits: [(f64, f64); 2],
    state: ArmState,
    pose: ArmPose,
}

impl ArmPlant {
    /// An arm at rest at `q`, carrying `limb_mass_kg` at the tip besides the handle.
    #[must_use]
    pub fn new(robot: &RobotConfig, q: JointAngles, limb_mass_kg: f64) -> Self {
        Self {
            geometry: robot.arm,
            links: robot.links,
            tip_mass_kg: robot.links.handle_mass_kg + limb_mass_kg,
            limits: robot.joint_limits_rad,
            state: ArmState { q, dq: Vec2::zeros(), tip_accel_m_per_s2: Vec2::zeros() },
            pose: robot.arm.pose(q),
        }
    }

    /// Present state.
    #[must_use]
    pub const fn state(&self) -> ArmState {
        self.state
    }

    /// Tip position, m.
    #[must_use]
    pub const fn tip_m(&self) -> Vec2 {
        self.pose.tip_m
    }

    /// Tip velocity, m/s.
    #[must_use]
    pub fn tip_velocity_m_per_s(&self) -> Vec2 {
        self.pose.jacobian * self.state.dq
    }

    /// Joint-space inertia of the links alone (the standard two-link form).
    fn link_inertia(&self, c2: f64) -> Mat2 {
        let l = &self.links;
        let l1 = self.geometry.l1_m;
        let m22 = l.i2_kg_m2 + l.m2_kg * l.lc2_m * l.lc2_m;
        let m12 = m22 + l.m2_kg * l1 * l.lc2_m * c2;
        let m11 = l.i1_kg_m2
            + l.m1_kg * l.lc1_m * l.lc1_m
            + l.i2_kg_m2
            + l.m2_kg * (l1 * l1 + l.lc2_m * l.lc2_m + 2.0 * l1 * l.lc2_m * c2);
        Mat2::symmetric(m11, m12, m22)
    }

    /// The joint and tip accelerations at the present state under the muscles' torque
    /// `tau_muscle_nm` and the tip force `force_n` (what [`ArmPlant::step`] integrates; the
    /// simulator's force sensor takes the limb's inertial force from it).
    #[must_use]
    pub fn acceleration(&self, tau_muscle_nm: Vec2, force_n: Vec2) -> (Vec2, Vec2) {
        let dq = self.state.dq;
        let j = self.pose.jacobian;
        let jd = ArmGeometry::jacobian_dot_at(&self.pose, dq);
        // θ2 = θ3 − θ1: its sine and cosine from the pose's unit vectors, no more trigonometry.
        let e = self.pose.elbow_m * (1.0 / self.geometry.l1_m);
        let f = (self.pose.tip_m - self.pose.elbow_m) * (1.0 / self.geometry.l2_m);
        let (s2, c2) = (f.y * e.x - f.x * e.y, f.x * e.x + f.y * e.y);
        let m = self.link_inertia(c2) + j.transpose() * j * self.tip_mass_kg;
        let h = self.links.m2_kg * self.geometry.l1_m * self.links.lc2_m * s2;
        let coriolis = Vec2::new(-h * (2.0 * dq.x * dq.y + dq.y * dq.y), h * dq.x * dq.x);
        let tip_bias = j.transpose() * (jd * dq) * self.tip_mass_kg;
        let fr = self.links.coulomb_nm;
        let friction = Vec2::new(
            -self.links.viscous_nms_per_rad * dq.x - fr * smooth_sign(dq.x / COULOMB_SMOOTHING_RAD_PER_S),
            -self.links.viscous_nms_per_rad * dq.y - fr * smooth_sign(dq.y / COULOMB_SMOOTHING_RAD_PER_S),
        );
        let tau = tau_muscle_nm + friction + j.transpose() * force_n - coriolis - tip_bias;
        let ddq = m.regular_inverse().map_or(Vec2::zeros(), |mi| mi * tau);
        (ddq, j * ddq + jd * dq)
    }

    /// Advances by `dt_secs` under muscle torque `tau_muscle_nm` and patient force `force_n`.
    pub fn step(&mut self, tau_muscle_nm: Vec2, force_n: Vec2, dt_secs: f64) {
        let ArmState { q, dq, .. } = self.state;
        let (ddq, accel) = self.acceleration(tau_muscle_nm, force_n);
        let mut dq_new = dq + ddq * dt_secs;
        let mut q_new = JointAngles::new(q.theta1_rad + dq_new.x * dt_secs, q.theta2_rad + dq_new.y * dt_secs);
        // Mechanical stops: the joint stops dead at its limit.
        let [(a0, a1), (b0, b1)] = self.limits;
        if q_new.theta1_rad < a0 || q_new.theta1_rad > a1 {
            q_new.theta1_rad = q_new.theta1_rad.clamp(a0, a1);
            dq_new.x = 0.0;
        }
        if q_new.theta2_rad < b0 || q_new.theta2_rad > b1 {
            q_new.theta2_rad = q_new.theta2_rad.clamp(b0, b1);
            dq_new.y = 0.0;
        }
        self.state = ArmState { q: q_new, dq: dq_new, tip_accel_m_per_s2: accel };
        self.pose = self.geometry.pose(q_new);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tip_force_does_work_equal_to_the_kinetic_energy_it_gives() {
        // Free arm (no friction), at rest; a tip force perpendicular to a folded posture.
        // Check against the kinetic-energy balance: work done = ½ q̇ᵀ M q̇ after a short push.
        let mut robot = RobotConfig::simulator_default();
        robot.links.viscous_nms_per_rad = 0.0;
        robot.links.coulomb_nm = 0.0;
        let q0 = JointAngles::new(0.2, 1.5);
        let mut arm = ArmPlant::new(&robot, q0, 1.0);
        let f = Vec2::new(0.0, 2.0);
        let mut work = 0.0;
        for _ in 0..100 {
            let v_before = arm.tip_velocity_m_per_s();
            arm.step(Vec2::zeros(), f, 1e-4);
            let v_after = arm.tip_velocity_m_per_s();
            work += f.dot(&((v_before + v_after) * 0.5)) * 1e-4;
        }
        let s = arm.state();
        let m = arm.link_inertia(s.q.theta2_rad.cos()) + {
            let j = robot.arm.jacobian(s.q);
            j.transpose() * j * (robot.links.handle_mass_kg + 1.0)
        };
        let ke = 0.5 * s.dq.dot(&(m * s.dq));
        assert!((ke - work).abs() / work < 0.02, "KE {ke} vs work {work}");
    }
}
