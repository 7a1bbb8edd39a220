//! One tick of a session as the tick produces it: the sample the control thread sends, the
//! headless runner keeps and the session file records (`session` re-exports it).

use crate::model::kinematics::JointAngles;
use crate::model::math::Vec2;
use crate::model::stage::Stage;
use serde::{Deserialize, Serialize};

/// Safety state recorded with each sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafetyState {
    /// Running normally.
    #[default]
    Ok,
    /// Tripped into the safe state.
    Tripped,
}

/// One tick of a session.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_secs: f64,
    /// Stage in force (the stage being moved to during a ramp).
    pub stage: Stage,
    /// Safety state.
    pub safety: SafetyState,
    /// Target position, m.
    pub target_m: Vec2,
    /// Command position, m.
    pub command_m: Vec2,
    /// Measured tip position, m.
    pub tip_m: Vec2,
    /// Tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// Joint angles.
    pub joints: JointAngles,
    /// Measured handle force, N.
    pub force_n: Vec2,
    /// Muscle pressures, Pa.
    pub pressures_pa: [f64; 6],
    /// Hybrid-mode weight α per axis, x and y (1 position priority, 0 force priority; 0 where
    /// unused).
    pub alpha: Vec2,
    /// Force training: the modified force reference `F_d′` of the hybrid law, N (0 where
    /// unused).
    pub force_reference_n: Vec2,
    /// Force training: the desired force `F_d`, N (0 where unused).
    pub desired_force_n: Vec2,
}

/// How many numbers [`Sample::values`] has.
pub const SAMPLE_VALUES: usize = 24;

impl Sample {
    /// The names, with units, of [`Sample::values`] in order (the CSV header uses them).
    pub const VALUE_NAMES: [&'static str; SAMPLE_VALUES] = [
        "target_x_m",
        "target_y_m",
        "command_x_m",
        "command_y_m",
        "tip_x_m",
        "tip_y_m",
        "tip_vx_m_per_s",
        "tip_vy_m_per_s",
        "theta1_rad",
        "theta2_rad",
        "force_x_n",
        "force_y_n",
        "p1_flexor_pa",
        "p1_extensor_pa",
        "p2_flexor_pa",
        "p2_extensor_pa",
        "p3_flexor_pa",
        "p3_extensor_pa",
        "alpha_x",
        "alpha_y",
        "force_reference_x_n",
        "force_reference_y_n",
        "desired_force_x_n",
        "desired_force_y_n",
    ];

    /// Every number of the sample but time: target, command, tip, tip velocity (x, y each),
    /// joint angles, force, the six pressures, α (x, y), `F_d′` (x, y), `F_d` (x, y).
    #[must_use]
    pub fn values(&self) -> [f64; SAMPLE_VALUES] {
        let p = self.pressures_pa;
        [
            self.target_m.x,
            self.target_m.y,
            self.command_m.x,
            self.command_m.y,
            self.tip_m.x,
            self.tip_m.y,
            self.tip_velocity_m_per_s.x,
            self.tip_velocity_m_per_s.y,
            self.joints.theta1_rad,
            self.joints.theta2_rad,
            self.force_n.x,
            self.force_n.y,
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            self.alpha.x,
            self.alpha.y,
            self.force_reference_n.x,
            self.force_reference_n.y,
            self.desired_force_n.x,
            self.desired_force_n.y,
        ]
    }

    /// A sample from its time, stage, safety state and [`Sample::values`].
    #[must_use]
    pub const fn from_values(t_secs: f64, stage: Stage, safety: SafetyState, v: [f64; SAMPLE_VALUES]) -> Self {
        Self {
            t_secs,
            stage,
            safety,
            target_m: Vec2::new(v[0], v[1]),
            command_m: Vec2::new(v[2], v[3]),
            tip_m: Vec2::new(v[4], v[5]),
            tip_velocity_m_per_s: Vec2::new(v[6], v[7]),
            joints: JointAngles::new(v[8], v[9]),
            force_n: Vec2::new(v[10], v[11]),
            pressures_pa: [v[12], v[13], v[14], v[15], v[16], v[17]],
            alpha: Vec2::new(v[18], v[19]),
            force_reference_n: Vec2::new(v[20], v[21]),
            desired_force_n: Vec2::new(v[22], v[23]),
        }
    }
}
