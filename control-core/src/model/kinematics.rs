//! Planar two-link kinematics (seed 000, eq. 3).
//!
//! Shoulder at the origin, x forward, y to the side; θ1 is the shoulder angle from the x axis,
//! θ2 the elbow angle relative to the upper arm and θ3 = θ1 + θ2.

use crate::model::math::{Mat2, Mat2Ext, Vec2, Vec2Ext};
use serde::{Deserialize, Serialize};

/// Joint angles of the two-link arm, radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointAngles {
    /// Shoulder angle θ1 from the x axis.
    pub theta1_rad: f64,
    /// Elbow angle θ2 relative to the upper arm.
    pub theta2_rad: f64,
}

impl JointAngles {
    /// Builds joint angles.
    #[must_use]
    pub const fn new(theta1_rad: f64, theta2_rad: f64) -> Self {
        Self { theta1_rad, theta2_rad }
    }

    /// As a vector `(θ1, θ2)`.
    #[must_use]
    pub const fn as_vec(self) -> Vec2 {
        Vec2::new(self.theta1_rad, self.theta2_rad)
    }
}

/// Which of the two inverse-kinematics solutions to take.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ElbowBranch {
    /// θ2 > 0: the elbow bends counter-clockwise.
    #[default]
    Positive,
    /// θ2 < 0: the elbow bends clockwise.
    Negative,
}

/// Why an inverse-kinematics query was refused.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The point lies outside the annulus the arm can reach.
    #[error(
        "target ({x_m:.4}, {y_m:.4}) m is out of reach: distance {distance_m:.4} m, reachable {min_m:.4}..{max_m:.4} m"
    )]
    Unreachable {
        /// Target x, m.
        x_m: f64,
        /// Target y, m.
        y_m: f64,
        /// Distance of the target from the shoulder, m.
        distance_m: f64,
        /// Closest reachable distance, m.
        min_m: f64,
        /// Farthest reachable distance, m.
        max_m: f64,
    },
    /// The posture would be within the singularity margin (sin θ2 ≈ 0).
    #[error(
        "target ({x_m:.4}, {y_m:.4}) m needs |sin θ2| = {sin_theta2:.4}, inside the singularity margin {margin:.4}"
    )]
    NearSingular {
        /// Target x, m.
        x_m: f64,
        /// Target y, m.
        y_m: f64,
        /// |sin θ2| the posture would have.
        sin_theta2: f64,
        /// The configured margin.
        margin: f64,
    },
    /// A coordinate was NaN or infinite.
    #[error("target coordinates are not finite")]
    NotFinite,
}

/// Link lengths of the planar arm.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmGeometry {
    /// Upper-arm length l1, m.
    pub l1_m: f64,
    /// Forearm length l2, m.
    pub l2_m: f64,
}

/// Tip, elbow and Jacobian at one posture, from one evaluation of the trigonometry.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmPose {
    /// Tip position, m.
    pub tip_m: Vec2,
    /// Elbow position, m.
    pub elbow_m: Vec2,
    /// Jacobian of eq. 3.
    pub jacobian: Mat2,
}

impl ArmGeometry {
    /// Tip, elbow and Jacobian at `q` (cheaper than calling each on its own).
    #[must_use]
    pub fn pose(&self, q: JointAngles) -> ArmPose {
        let (s1, c1) = q.theta1_rad.sin_cos();
        let (s3, c3) = (q.theta1_rad + q.theta2_rad).sin_cos();
        let elbow_m = Vec2::new(self.l1_m * c1, self.l1_m * s1);
        let tip_m = elbow_m + Vec2::new(self.l2_m * c3, self.l2_m * s3);
        let jacobian = Mat2::new(-tip_m.y, -self.l2_m * s3, tip_m.x, self.l2_m * c3);
        ArmPose { tip_m, elbow_m, jacobian }
    }

    /// Tip position `p = (l1 cos θ1 + l2 cos θ3, l1 sin θ1 + l2 sin θ3)`.
    #[must_use]
    pub fn forward(&self, q: JointAngles) -> Vec2 {
        let t3 = q.theta1_rad + q.theta2_rad;
        Vec2::new(
            self.l1_m * q.theta1_rad.cos() + self.l2_m * t3.cos(),
            self.l1_m * q.theta1_rad.sin() + self.l2_m * t3.sin(),
        )
    }

    /// Elbow position `(l1 cos θ1, l1 sin θ1)`.
    #[must_use]
    pub fn elbow(&self, q: JointAngles) -> Vec2 {
        Vec2::new(self.l1_m * q.theta1_rad.cos(), self.l1_m * q.theta1_rad.sin())
    }

    /// The Jacobian of eq. 3,
    /// `J = [[−l1 sin θ1 − l2 sin θ3, −l2 sin θ3], [l1 cos θ1 + l2 cos θ3, l2 cos θ3]]`.
    #[must_use]
    pub fn jacobian(&self, q: JointAngles) -> Mat2 {
        let (s1, c1) = q.theta1_rad.sin_cos();
        let (s3, c3) = (q.theta1_rad + q.theta2_rad).sin_cos();
        Mat2::new(-self.l1_m * s1 - self.l2_m * s3, -self.l2_m * s3, self.l1_m * c1 + self.l2_m * c3, self.l2_m * c3)
    }

    /// Time derivative of the Jacobian at `pose` for joint velocities `dq` (rad/s).
    #[must_use]
    pub fn jacobian_dot_at(pose: &ArmPose, dq: Vec2) -> Mat2 {
        let e = pose.elbow_m;
        let f = pose.tip_m - pose.elbow_m;
        let w1 = dq.x;
        let w3 = dq.x + dq.y;
        Mat2::new(-(e.x * w1 + f.x * w3), -f.x * w3, -(e.y * w1 + f.y * w3), -f.y * w3)
    }

    /// Time derivative of the Jacobian for joint velocities `dq` (rad/s).
    #[must_use]
    pub fn jacobian_dot(&self, q: JointAngles, dq: Vec2) -> Mat2 {
        let (s1, c1) = q.theta1_rad.sin_cos();
        let (s3, c3) = (q.theta1_rad + q.theta2_rad).sin_cos();
        let w1 = dq.x;
        let w3 = dq.x + dq.y;
        Mat2::new(
            -self.l1_m * c1 * w1 - self.l2_m * c3 * w3,
            -self.l2_m * c3 * w3,
            -self.l1_m * s1 * w1 - self.l2_m * s3 * w3,
            -self.l2_m * s3 * w3,
        )
    }

    /// Inverse kinematics on the chosen elbow branch.
    ///
    /// Refuses targets out of reach and postures with `|sin θ2| < singularity_margin`
    /// (where `det J = l1 l2 sin θ2` vanishes and stiffness maps blow up).
    ///
    /// # Errors
    /// [`IkError`] names why the target was refused.
    pub fn inverse(&self, p: Vec2, branch: ElbowBranch, singularity_margin: f64) -> Result<JointAngles, IkError> {
        if !p.all_finite() {
            return Err(IkError::NotFinite);
        }
        let (l1, l2) = (self.l1_m, self.l2_m);
        let d2 = p.dot(&p);
        let distance_m = d2.sqrt();
        let (min_m, max_m) = ((l1 - l2).abs(), l1 + l2);
        let cos2 = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&cos2) {
            return Err(IkError::Unreachable { x_m: p.x, y_m: p.y, distance_m, min_m, max_m });
        }
        let sin_abs = (1.0 - cos2 * cos2).max(0.0).sqrt();
        if sin_abs < singularity_margin {
            return Err(IkError::NearSingular { x_m: p.x, y_m: p.y, sin_theta2: sin_abs, margin: singularity_margin });
        }
        let sin2 = match branch {
            ElbowBranch::Positive => sin_abs,
            ElbowBranch::Negative => -sin_abs,
        };
        let theta2 = sin2.atan2(cos2);
        // θ1 = atan2(y, x) − atan2(l2 sin θ2, l1 + l2 cos θ2), as one atan2 of the difference.
        let (a, b) = (l1 + l2 * cos2, l2 * sin2);
        let theta1 = (p.y * a - p.x * b).atan2(p.x * a + p.y * b);
        Ok(JointAngles::new(theta1, theta2))
    }

    /// Inverse kinematics by one Newton step from `near`, a posture whose tip is close to `p`
    /// (within `max_step_m`); otherwise, or when the step lands inside the singularity margin,
    /// the closed form of [`ArmGeometry::inverse`]. Used every tick for a command that moves
    /// a few micrometres per tick: the step's error is second order in the distance (under
    /// 10 nm at the tip for 20 µm) and does not accumulate, because each step starts from the
    /// exact forward kinematics of `near`.
    ///
    /// # Errors
    /// As [`ArmGeometry::inverse`].
    pub fn inverse_near(
        &self,
        p: Vec2,
        near: JointAngles,
        max_step_m: f64,
        branch: ElbowBranch,
        singularity_margin: f64,
    ) -> Result<JointAngles, IkError> {
        let pose = self.pose(near);
        let delta = p - pose.tip_m;
        if delta.norm() <= max_step_m
            && let Some(j_inv) = pose.jacobian.regular_inverse()
        {
            let dq = j_inv * delta;
            let q = JointAngles::new(near.theta1_rad + dq.x, near.theta2_rad + dq.y);
            // sin θ2 of the new posture to first order, from the pose's own trigonometry:
            // sin θ2 = (e × f) / (l1 l2) for the elbow vector e and the forearm vector f.
            let (e, f) = (pose.elbow_m, pose.tip_m - pose.elbow_m);
            let scale = 1.0 / (self.l1_m * self.l2_m);
            let (s2, c2) = ((e.x * f.y - e.y * f.x) * scale, e.dot(&f) * scale);
            let sin2 = c2.mul_add(dq.y, s2);
            let on_branch = match branch {
                ElbowBranch::Positive => sin2 > 0.0,
                ElbowBranch::Negative => sin2 < 0.0,
            };
            if on_branch && sin2.abs() >= singularity_margin {
                return Ok(q);
            }
        }
        self.inverse(p, branch, singularity_margin)
    }

    /// `|sin θ2|`, the distance from the singular (fully stretched or folded) posture.
    #[must_use]
    pub fn singularity_measure(q: JointAngles) -> f64 {
        q.theta2_rad.sin().abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ARM: ArmGeometry = ArmGeometry { l1_m: 0.3, l2_m: 0.25 };

    #[test]
    fn forward_of_right_angle_posture() {
        // θ1 = 0, θ2 = π/2: elbow at (0.3, 0), tip straight up from it at (0.3, 0.25).
        let p = ARM.forward(JointAngles::new(0.0, std::f64::consts::FRAC_PI_2));
        assert!((p.x - 0.3).abs() < 1e-12 && (p.y - 0.25).abs() < 1e-12);
    }

    #[test]
    fn pose_agrees_with_the_separate_functions() {
        let q = JointAngles::new(0.3, 1.2);
        let p = ARM.pose(q);
        assert!((p.tip_m - ARM.forward(q)).norm() < 1e-15);
        assert!((p.elbow_m - ARM.elbow(q)).norm() < 1e-15);
        let (j, k) = (p.jacobian, ARM.jacobian(q));
        assert!((j.m11 - k.m11).abs() + (j.m12 - k.m12).abs() + (j.m21 - k.m21).abs() + (j.m22 - k.m22).abs() < 1e-15);
    }

    #[test]
    fn jacobian_dot_forms_agree() {
        let q = JointAngles::new(0.3, 1.2);
        let dq = Vec2::new(0.7, -1.1);
        let a = ARM.jacobian_dot(q, dq);
        let b = ArmGeometry::jacobian_dot_at(&ARM.pose(q), dq);
        assert!((a.m11 - b.m11).abs() + (a.m12 - b.m12).abs() + (a.m21 - b.m21).abs() + (a.m22 - b.m22).abs() < 1e-14);
    }

    #[test]
    fn jacobian_determinant_is_l1_l2_sin_theta2() {
        let q = JointAngles::new(0.4, 1.1);
        let det = ARM.jacobian(q).determinant();
        assert!((det - 0.3 * 0.25 * 1.1_f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = JointAngles::new(0.2, 1.3);
        let j = ARM.jacobian(q);
        let h = 1e-7;
        let dp1 = (ARM.forward(JointAngles::new(q.theta1_rad + h, q.theta2_rad)) - ARM.forward(q)) * (1.0 / h);
        let dp2 = (ARM.forward(JointAngles::new(q.theta1_rad, q.theta2_rad + h)) - ARM.forward(q)) * (1.0 / h);
        assert!((j.m11 - dp1.x).abs() < 1e-6 && (j.m21 - dp1.y).abs() < 1e-6);
        assert!((j.m12 - dp2.x).abs() < 1e-6 && (j.m22 - dp2.y).abs() < 1e-6);
    }

    #[test]
    fn refuses_unreachable_and_singular_targets() {
        let far = ARM.inverse(Vec2::new(0.6, 0.0), ElbowBranch::Positive, 0.05);
        assert!(matches!(far, Err(IkError::Unreachable { .. })));
        let stretched = ARM.inverse(Vec2::new(0.5499, 0.0), ElbowBranch::Positive, 0.05);
        assert!(matches!(stretched, Err(IkError::NearSingular { .. })));
        assert!(matches!(ARM.inverse(Vec2::new(f64::NAN, 0.0), ElbowBranch::Positive, 0.05), Err(IkError::NotFinite)));
    }

    proptest! {
        #[test]
        fn newton_step_matches_the_closed_form(t1 in -1.0f64..1.4, t2 in 0.4f64..2.6, dx in -2e-5f64..2e-5, dy in -2e-5f64..2e-5) {
            let q = JointAngles::new(t1, t2);
            let p = ARM.forward(q) + Vec2::new(dx, dy);
            let exact = ARM.inverse(p, ElbowBranch::Positive, 0.05).expect("reachable");
            let near = ARM.inverse_near(p, q, 5e-4, ElbowBranch::Positive, 0.05).expect("reachable");
            // One Newton step leaves an error of second order in the step: about
            // |Δ|² / (l sin²θ2) at the tip. A first-order mistake would leave ~|Δ| = 20 µm.
            let step = dx.hypot(dy);
            let sin2 = t2.sin();
            let tip_tol = 4.0 * step * step / (0.25 * sin2 * sin2) + 1e-12;
            let angle_tol = 4.0 * tip_tol / (0.25 * sin2);
            prop_assert!((ARM.forward(near) - p).norm() < tip_tol);
            prop_assert!(
                (near.theta1_rad - exact.theta1_rad).abs() < angle_tol && (near.theta2_rad - exact.theta2_rad).abs() < angle_tol,
                "{near:?} vs {exact:?}"
            );
        }

        #[test]
        fn inverse_then_forward_round_trips(t1 in -1.5f64..1.5, t2 in 0.2f64..2.8, neg in any::<bool>()) {
            let (t2, branch) = if neg { (-t2, ElbowBranch::Negative) } else { (t2, ElbowBranch::Positive) };
            let p = ARM.forward(JointAngles::new(t1, t2));
            let q = ARM.inverse(p, branch, 0.05).expect("reachable");
            prop_assert!((q.theta2_rad - t2).abs() < 1e-9);
            let back = ARM.forward(q);
            prop_assert!((back - p).norm() < 1e-12);
        }
    }
}
