//! The robot: geometry, plant, muscles, pressure map, sensors, feedback, timing and safety.

use super::{ConfigError, SIMULATOR_ROBOT_RON, check, parse, within};
use crate::model::kinematics::{ArmGeometry, ElbowBranch};
use crate::model::math::Vec2;
use crate::model::stiffness::StiffnessRange;
use serde::{Deserialize, Serialize};

/// Rigid-body parameters of the two links and the handle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkDynamics {
    /// Upper-arm link mass, kg.
    pub m1_kg: f64,
    /// Forearm link mass, kg.
    pub m2_kg: f64,
    /// Distance of the upper-arm centre of mass from the shoulder, m.
    pub lc1_m: f64,
    /// Distance of the forearm centre of mass from the elbow, m.
    pub lc2_m: f64,
    /// Upper-arm inertia about its centre of mass, kg·m².
    pub i1_kg_m2: f64,
    /// Forearm inertia about its centre of mass, kg·m².
    pub i2_kg_m2: f64,
    /// Handle and force-sensor mass at the tip, kg.
    pub handle_mass_kg: f64,
    /// Viscous joint friction (bearings and muscle sheaths), N·m·s/rad.
    pub viscous_nms_per_rad: f64,
    /// Coulomb joint friction, N·m.
    pub coulomb_nm: f64,
}

/// McKibben muscles, pulleys and valves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleConfig {
    /// Force at zero contraction and full pressure, N (seed Table II: 400 N).
    pub max_force_n: f64,
    /// Contraction at which the force vanishes (seed Table II: 34 %).
    pub max_shortening: f64,
    /// Supply pressure limit, Pa.
    pub max_pressure_pa: f64,
    /// Rest length of each muscle, m.
    pub rest_length_m: f64,
    /// Contraction of every muscle at the rest posture.
    pub rest_contraction: f64,
    /// Proportional-valve time constant, s (seed Table II: 20 ms reaction time).
    pub valve_time_constant_secs: f64,
    /// Pulley radius of each pair (shoulder, elbow, bi-articular), m.
    pub pulley_radius_m: [f64; 3],
    /// Dry friction of the braid on the bladder, as a fraction of the muscle's rated force at
    /// its present pressure (McKibben hysteresis grows with pressure).
    pub hysteresis_ratio: f64,
}

/// Pressure map of eq. 9 for one pair: `P+ = a k² + b k + c`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PressureMapCoeffs {
    /// Pa per (N·m/rad)².
    pub a: f64,
    /// Pa per (N·m/rad).
    pub b: f64,
    /// Pa.
    pub c: f64,
}

/// Sensor models (seed Table II).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    /// Force sensor range per axis, N (DynPick: 200 N).
    pub force_range_n: f64,
    /// Force sensor noise, standard deviation per axis, N.
    pub force_noise_n: f64,
    /// Force sensor quantization step, N.
    pub force_resolution_n: f64,
    /// Encoder resolution expressed at the tip, m (MSK5000: 0.005 mm).
    pub tip_resolution_m: f64,
}

/// Feedback controller settings of the robot (Fig. 4 lower loops).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedbackConfig {
    /// Damping ratio used to derive control damping from stiffness.
    pub damping_ratio: f64,
    /// Nominal endpoint mass for that derivation, kg.
    pub nominal_mass_kg: f64,
    /// Cut-off of the tip-velocity filter, Hz.
    pub velocity_filter_hz: f64,
}

/// Everything about one robot: geometry, plant, pressure map, limits, feedback gains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Name shown in the GUI and stored in sessions.
    pub name: String,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Link lengths.
    pub arm: ArmGeometry,
    /// Elbow branch for inverse kinematics.
    pub elbow: ElbowBranch,
    /// Refuse postures with |sin θ2| below this.
    pub singularity_margin: f64,
    /// Tip position at which every muscle sits at its rest contraction, m.
    #[serde(with = "crate::model::math::serde_vec2")]
    pub rest_tip_m: Vec2,
    /// Mechanical stops of the joints: `[(θ1 min, θ1 max), (θ2 min, θ2 max)]`, rad.
    pub joint_limits_rad: [(f64, f64); 2],
    /// Rigid-body parameters.
    pub links: LinkDynamics,
    /// Muscle parameters.
    pub muscles: MuscleConfig,
    /// Eq. 9 coefficients per pair (shoulder, elbow, bi-articular).
    pub pressure_map: [PressureMapCoeffs; 3],
    /// Pressure difference per N·m of pair torque (`k_w`), Pa/(N·m), per pair.
    pub torque_gain_pa_per_nm: [f64; 3],
    /// Stiffness each pair can realise, N·m/rad.
    pub stiffness_range: [StiffnessRange; 3],
    /// Sensors.
    pub sensors: SensorConfig,
    /// Feedback gains.
    pub feedback: FeedbackConfig,
    /// Timing rules of the control loop and the device link.
    pub timing: TimingConfig,
    /// Limits the safety supervisor enforces every tick.
    pub safety: SafetyConfig,
    /// The device link's pairing key (64 hexadecimal digits), shared with the device. Without
    /// one the link is allowed only on the loopback address.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pairing_key: Option<super::PairingKey>,
}

/// Timing rules (SPEC §5). Tight in the hardware template; tolerant in the simulator config,
/// because the shared development machines stall for tens of milliseconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingConfig {
    /// No fresh frame from the device for this long → `device_link_lost`, s.
    pub link_timeout_secs: f64,
    /// A tick that starts this much after its deadline counts as overrun, s.
    pub overrun_threshold_secs: f64,
    /// This many overrun ticks in a row → `deadline_overrun`.
    pub max_consecutive_overruns: u32,
    /// One tick starting this much after its deadline → `deadline_overrun` at once, s.
    pub overrun_bound_secs: f64,
    /// No heartbeat from an attached GUI for this long → `heartbeat_lost`, s.
    pub heartbeat_timeout_secs: f64,
    /// The loop sleeps to this long before each deadline and spins the rest, s.
    pub spin_secs: f64,
}

/// A rectangle of the robot's plane, m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Smallest x, m.
    pub x_min_m: f64,
    /// Largest x, m.
    pub x_max_m: f64,
    /// Smallest y, m.
    pub y_min_m: f64,
    /// Largest y, m.
    pub y_max_m: f64,
}

impl Workspace {
    /// True when `p` lies inside (boundary included).
    #[must_use]
    pub fn contains(&self, p: Vec2) -> bool {
        (self.x_min_m..=self.x_max_m).contains(&p.x) && (self.y_min_m..=self.y_max_m).contains(&p.y)
    }
}

/// Limits of the safety supervisor (SPEC §5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Largest handle force, N.
    pub force_limit_n: f64,
    /// Largest tip speed, m/s.
    pub velocity_limit_m_per_s: f64,
    /// Where the tip may be.
    pub workspace: Workspace,
    /// A measured muscle pressure further than this from what its valve should deliver (the
    /// command through the valve's first-order lag) → `pressure_limit`, Pa.
    pub pressure_tracking_tolerance_pa: f64,
    /// Encoders that do not change at all for this long while the command moved by more than
    /// `stuck_command_travel_m`, or the target did with a hand on the handle pushing at least
    /// `stuck_hand_force_n` → `sensor_invalid` (stuck), s.
    pub stuck_encoder_secs: f64,
    /// Command (or target) travel that must show up on the encoders within
    /// `stuck_encoder_secs`, m.
    pub stuck_command_travel_m: f64,
    /// Handle force above which a patient is holding the handle, N: in the active stages the
    /// command stands still and the patient moves the arm after the target, and a hand on the
    /// handle is never still to the encoder count for long (tremor alone moves it by tens of µm).
    /// Default 0.5 N (ten times the simulated sensor noise), for files from before it existed.
    #[serde(default = "default_stuck_hand_force_n")]
    pub stuck_hand_force_n: f64,
    /// Pressure of every muscle in the safe state (compliant, low), Pa.
    pub safe_pressure_pa: f64,
}

const fn default_stuck_hand_force_n() -> f64 {
    0.5
}

impl RobotConfig {
    /// Parses and validates a robot config.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field that is wrong.
    pub fn from_ron(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = parse("robot config", text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The shipped simulator robot.
    ///
    /// # Panics
    /// Never in a released build: the shipped file is checked by a unit test.
    #[must_use]
    #[allow(clippy::missing_panics_doc, clippy::expect_used)]
    pub fn simulator_default() -> Self {
        Self::from_ron(SIMULATOR_ROBOT_RON).expect("the shipped simulator config is valid")
    }

    /// True when `q` lies within the joints' mechanical stops.
    #[must_use]
    pub fn within_joint_limits(&self, q: crate::model::kinematics::JointAngles) -> bool {
        let [(a0, a1), (b0, b1)] = self.joint_limits_rad;
        (a0..=a1).contains(&q.theta1_rad) && (b0..=b1).contains(&q.theta2_rad)
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        self.validate_geometry()?;
        self.validate_muscles()?;
        self.validate_sensors()?;
        self.validate_timing_and_safety()?;
        let rest = self
            .arm
            .inverse(self.rest_tip_m, self.elbow, self.singularity_margin)
            .map_err(|e| ConfigError::Invalid { what: W, field: "rest_tip_m", reason: e.to_string() })?;
        check(W, "rest_tip_m", self.within_joint_limits(rest), || "lies outside the joint limits".into())?;
        Ok(())
    }

    /// The rate, the joints, the arm and the links.
    fn validate_geometry(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        within(W, "rate_hz", self.rate_hz)?;
        for (lo, hi) in self.joint_limits_rad {
            within(W, "joint_limits_rad", lo)?;
            within(W, "joint_limits_rad", hi)?;
            check(W, "joint_limits_rad", lo < hi, || format!("needs min < max, got ({lo}, {hi})"))?;
        }
        within(W, "rest_tip_m", self.rest_tip_m.x)?;
        within(W, "rest_tip_m", self.rest_tip_m.y)?;
        within(W, "arm.l1_m", self.arm.l1_m)?;
        within(W, "arm.l2_m", self.arm.l2_m)?;
        within(W, "singularity_margin", self.singularity_margin)?;
        let l = &self.links;
        for (f, v) in
            [("links.m1_kg", l.m1_kg), ("links.m2_kg", l.m2_kg), ("links.lc1_m", l.lc1_m), ("links.lc2_m", l.lc2_m)]
        {
            within(W, f, v)?;
        }
        // A link's centre of mass lies on the link.
        for (f, lc, len) in [("links.lc1_m", l.lc1_m, self.arm.l1_m), ("links.lc2_m", l.lc2_m, self.arm.l2_m)] {
            check(W, f, lc <= len, || format!("must lie on its link (at most its length, {len} m), got {lc} m"))?;
        }
        for (f, v) in [
            ("links.i1_kg_m2", l.i1_kg_m2),
            ("links.i2_kg_m2", l.i2_kg_m2),
            ("links.handle_mass_kg", l.handle_mass_kg),
            ("links.viscous_nms_per_rad", l.viscous_nms_per_rad),
            ("links.coulomb_nm", l.coulomb_nm),
        ] {
            within(W, f, v)?;
        }
        Ok(())
    }

    /// The muscles, the torque gains, the pressure map and the stiffness ranges.
    fn validate_muscles(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        let m = &self.muscles;
        within(W, "muscles.max_force_n", m.max_force_n)?;
        within(W, "muscles.max_shortening", m.max_shortening)?;
        within(W, "muscles.max_pressure_pa", m.max_pressure_pa)?;
        within(W, "muscles.rest_length_m", m.rest_length_m)?;
        within(W, "muscles.rest_contraction", m.rest_contraction)?;
        check(W, "muscles.rest_contraction", m.rest_contraction < m.max_shortening, || {
            format!("must be below max_shortening ({}), got {}", m.max_shortening, m.rest_contraction)
        })?;
        within(W, "muscles.valve_time_constant_secs", m.valve_time_constant_secs)?;
        within(W, "muscles.hysteresis_ratio", m.hysteresis_ratio)?;
        for r in m.pulley_radius_m {
            within(W, "muscles.pulley_radius_m", r)?;
        }
        for kw in self.torque_gain_pa_per_nm {
            within(W, "torque_gain_pa_per_nm", kw)?;
        }
        for c in &self.pressure_map {
            for v in [c.a, c.b, c.c] {
                within(W, "pressure_map", v)?;
            }
        }
        for r in &self.stiffness_range {
            within(W, "stiffness_range", r.min_nm_per_rad)?;
            within(W, "stiffness_range", r.max_nm_per_rad)?;
            check(W, "stiffness_range", r.max_nm_per_rad > r.min_nm_per_rad, || {
                format!("needs min < max, got {}..{}", r.min_nm_per_rad, r.max_nm_per_rad)
            })?;
        }
        self.check_pressure_map_realises_stiffness_range()
    }

    /// Each pair's pressure map must give a mean pressure within the supply, `0 ..
    /// max_pressure_pa`, over the whole stiffness range it claims (the quadratic checked at
    /// both ends and at its turning point inside).
    fn check_pressure_map_realises_stiffness_range(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        const PAIRS: [&str; 3] = ["shoulder", "elbow", "bi-articular"];
        let p_max = self.muscles.max_pressure_pa;
        for (i, (c, r)) in self.pressure_map.iter().zip(&self.stiffness_range).enumerate() {
            let mean = |k: f64| c.a * k * k + c.b * k + c.c;
            let mut ks = vec![r.min_nm_per_rad, r.max_nm_per_rad];
            if c.a != 0.0 {
                let turn = -c.b / (2.0 * c.a);
                if (r.min_nm_per_rad..=r.max_nm_per_rad).contains(&turn) {
                    ks.push(turn);
                }
            }
            for k in ks {
                let p = mean(k);
                check(W, "pressure_map", (0.0..=p_max).contains(&p), || {
                    format!(
                        "cannot give the {} pair's stiffness range: at {} N·m/rad the mean pressure would be {} Pa, \
                         outside the supply 0..{} Pa",
                        PAIRS[i],
                        crate::model::math::compact(k),
                        crate::model::math::compact(p.round()),
                        crate::model::math::compact(p_max)
                    )
                })?;
            }
        }
        Ok(())
    }

    /// The sensors and the feedback.
    fn validate_sensors(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        let s = &self.sensors;
        within(W, "sensors.force_range_n", s.force_range_n)?;
        within(W, "sensors.force_noise_n", s.force_noise_n)?;
        within(W, "sensors.force_resolution_n", s.force_resolution_n)?;
        within(W, "sensors.tip_resolution_m", s.tip_resolution_m)?;
        within(W, "feedback.damping_ratio", self.feedback.damping_ratio)?;
        within(W, "feedback.nominal_mass_kg", self.feedback.nominal_mass_kg)?;
        within(W, "feedback.velocity_filter_hz", self.feedback.velocity_filter_hz)?;
        Ok(())
    }

    fn validate_timing_and_safety(&self) -> Result<(), ConfigError> {
        const W: &str = "robot config";
        let t = &self.timing;
        within(W, "timing.link_timeout_secs", t.link_timeout_secs)?;
        within(W, "timing.overrun_threshold_secs", t.overrun_threshold_secs)?;
        within(W, "timing.max_consecutive_overruns", f64::from(t.max_consecutive_overruns))?;
        within(W, "timing.overrun_bound_secs", t.overrun_bound_secs)?;
        check(W, "timing.overrun_threshold_secs", t.overrun_threshold_secs <= t.overrun_bound_secs, || {
            format!(
                "must be at most timing.overrun_bound_secs ({} s), got {} s",
                t.overrun_bound_secs, t.overrun_threshold_secs
            )
        })?;
        within(W, "timing.heartbeat_timeout_secs", t.heartbeat_timeout_secs)?;
        within(W, "timing.spin_secs", t.spin_secs)?;
        check(W, "timing.spin_secs", t.spin_secs < 1.0 / self.rate_hz, || {
            format!("must be shorter than one period (1/rate_hz = {} s), got {} s", 1.0 / self.rate_hz, t.spin_secs)
        })?;
        let s = &self.safety;
        within(W, "safety.force_limit_n", s.force_limit_n)?;
        check(W, "safety.force_limit_n", s.force_limit_n < self.sensors.force_range_n, || {
            format!("must be below the force sensor's range ({} N)", self.sensors.force_range_n)
        })?;
        within(W, "safety.velocity_limit_m_per_s", s.velocity_limit_m_per_s)?;
        let w = &s.workspace;
        for v in [w.x_min_m, w.x_max_m, w.y_min_m, w.y_max_m] {
            within(W, "safety.workspace", v)?;
        }
        check(W, "safety.workspace", w.x_min_m < w.x_max_m && w.y_min_m < w.y_max_m, || {
            "needs min < max on both axes".into()
        })?;
        within(W, "safety.pressure_tracking_tolerance_pa", s.pressure_tracking_tolerance_pa)?;
        within(W, "safety.stuck_encoder_secs", s.stuck_encoder_secs)?;
        within(W, "safety.stuck_command_travel_m", s.stuck_command_travel_m)?;
        within(W, "safety.stuck_hand_force_n", s.stuck_hand_force_n)?;
        within(W, "safety.safe_pressure_pa", s.safe_pressure_pa)?;
        check(W, "safety.safe_pressure_pa", s.safe_pressure_pa <= self.muscles.max_pressure_pa, || {
            format!("must be at most the muscles' maximum pressure, {} Pa", self.muscles.max_pressure_pa)
        })?;
        Ok(())
    }
}
