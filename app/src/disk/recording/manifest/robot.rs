//! The robot config as the file keeps it (never its pairing key), and its safety limits.

use super::kinds::{ElbowBranch, Xy};
use control_core::config as cfg;
use serde::{Deserialize, Serialize};

/// The robot config (`RobotConfig`), its pairing key left out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Robot {
    pub name: String,
    pub rate_hz: f64,
    pub arm: Arm,
    pub elbow: ElbowBranch,
    pub singularity_margin: f64,
    pub rest_tip_m: Xy,
    pub joint_limits_rad: [(f64, f64); 2],
    pub links: Links,
    pub muscles: Muscles,
    pub pressure_map: [PressureMap; 3],
    pub torque_gain_pa_per_nm: [f64; 3],
    pub stiffness_range: [StiffnessRange; 3],
    pub sensors: Sensors,
    pub feedback: Feedback,
    pub timing: Timing,
    pub safety: Safety,
}

impl From<&cfg::RobotConfig> for Robot {
    fn from(c: &cfg::RobotConfig) -> Self {
        Self {
            name: c.name.clone(),
            rate_hz: c.rate_hz,
            arm: Arm::from(&c.arm),
            elbow: c.elbow.into(),
            singularity_margin: c.singularity_margin,
            rest_tip_m: c.rest_tip_m.into(),
            joint_limits_rad: c.joint_limits_rad,
            links: Links::from(&c.links),
            muscles: Muscles::from(&c.muscles),
            pressure_map: c.pressure_map.each_ref().map(PressureMap::from),
            torque_gain_pa_per_nm: c.torque_gain_pa_per_nm,
            stiffness_range: c.stiffness_range.each_ref().map(StiffnessRange::from),
            sensors: Sensors::from(&c.sensors),
            feedback: Feedback::from(&c.feedback),
            timing: Timing::from(&c.timing),
            safety: Safety::from(&c.safety),
        }
    }
}

impl From<Robot> for cfg::RobotConfig {
    fn from(m: Robot) -> Self {
        Self {
            name: m.name,
            rate_hz: m.rate_hz,
            arm: m.arm.into(),
            elbow: m.elbow.into(),
            singularity_margin: m.singularity_margin,
            rest_tip_m: m.rest_tip_m.into(),
            joint_limits_rad: m.joint_limits_rad,
            links: m.links.into(),
            muscles: m.muscles.into(),
            pressure_map: m.pressure_map.map(Into::into),
            torque_gain_pa_per_nm: m.torque_gain_pa_per_nm,
            stiffness_range: m.stiffness_range.map(Into::into),
            sensors: m.sensors.into(),
            feedback: m.feedback.into(),
            timing: m.timing.into(),
            safety: m.safety.into(),
            pairing_key: None,
        }
    }
}

mirror!(
    /// Link lengths.
    Arm = control_core::model::kinematics::ArmGeometry { l1_m: f64, l2_m: f64 }
);
mirror!(
    /// Link masses, centres, inertias and friction.
    Links = cfg::LinkDynamics {
        m1_kg: f64, m2_kg: f64, lc1_m: f64, lc2_m: f64, i1_kg_m2: f64, i2_kg_m2: f64,
        handle_mass_kg: f64, viscous_nms_per_rad: f64, coulomb_nm: f64,
    }
);
mirror!(
    /// The pneumatic muscles.
    Muscles = cfg::MuscleConfig {
        max_force_n: f64, max_shortening: f64, max_pressure_pa: f64, rest_length_m: f64,
        rest_contraction: f64, valve_time_constant_secs: f64, pulley_radius_m: [f64; 3],
        hysteresis_ratio: f64,
    }
);
mirror!(
    /// One joint's pressure map coefficients.
    PressureMap = cfg::PressureMapCoeffs { a: f64, b: f64, c: f64 }
);
mirror!(
    /// One joint's stiffness range.
    StiffnessRange = control_core::model::stiffness::StiffnessRange { min_nm_per_rad: f64, max_nm_per_rad: f64 }
);
mirror!(
    /// The force and position sensors.
    Sensors = cfg::SensorConfig {
        force_range_n: f64, force_noise_n: f64, force_resolution_n: f64, tip_resolution_m: f64,
    }
);
mirror!(
    /// The feedback controller.
    Feedback = cfg::FeedbackConfig { damping_ratio: f64, nominal_mass_kg: f64, velocity_filter_hz: f64 }
);
mirror!(
    /// Loop timing limits.
    Timing = cfg::TimingConfig {
        link_timeout_secs: f64, overrun_threshold_secs: f64, max_consecutive_overruns: u32,
        overrun_bound_secs: f64, heartbeat_timeout_secs: f64, spin_secs: f64,
    }
);
mirror!(
    /// The workspace box.
    Workspace = cfg::Workspace { x_min_m: f64, x_max_m: f64, y_min_m: f64, y_max_m: f64 }
);

/// The safety limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Safety {
    pub force_limit_n: f64,
    pub velocity_limit_m_per_s: f64,
    pub workspace: Workspace,
    pub pressure_tracking_tolerance_pa: f64,
    pub stuck_encoder_secs: f64,
    pub stuck_command_travel_m: f64,
    /// Files of format 2 from before this limit existed have none: the value Tonus used then.
    #[serde(default = "stuck_hand_force_n_before_it_was_recorded")]
    pub stuck_hand_force_n: f64,
    pub safe_pressure_pa: f64,
}

/// The stuck-hand force limit of the files written before it was a setting.
const fn stuck_hand_force_n_before_it_was_recorded() -> f64 {
    0.5
}

impl From<&cfg::SafetyConfig> for Safety {
    fn from(c: &cfg::SafetyConfig) -> Self {
        Self {
            force_limit_n: c.force_limit_n,
            velocity_limit_m_per_s: c.velocity_limit_m_per_s,
            workspace: Workspace::from(&c.workspace),
            pressure_tracking_tolerance_pa: c.pressure_tracking_tolerance_pa,
            stuck_encoder_secs: c.stuck_encoder_secs,
            stuck_command_travel_m: c.stuck_command_travel_m,
            stuck_hand_force_n: c.stuck_hand_force_n,
            safe_pressure_pa: c.safe_pressure_pa,
        }
    }
}

impl From<Safety> for cfg::SafetyConfig {
    fn from(m: Safety) -> Self {
        Self {
            force_limit_n: m.force_limit_n,
            velocity_limit_m_per_s: m.velocity_limit_m_per_s,
            workspace: m.workspace.into(),
            pressure_tracking_tolerance_pa: m.pressure_tracking_tolerance_pa,
            stuck_encoder_secs: m.stuck_encoder_secs,
            stuck_command_travel_m: m.stuck_command_travel_m,
            stuck_hand_force_n: m.stuck_hand_force_n,
            safe_pressure_pa: m.safe_pressure_pa,
        }
    }
}
