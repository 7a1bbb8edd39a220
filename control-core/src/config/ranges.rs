//! The documented range of every number a user gives Tonus — on the command line and in the
//! RON files — in one table, [`RANGES`]. The command line's parsers and the configs' checks
//! both look their bounds up here, and the guide's table of input ranges is this table
//! ([`markdown_table`]; a test keeps the two the same). A value outside its range is refused
//! with the range and the value in compact numbers (`1e308`, not 309 digits).

/// Where a number is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// An option of the command line (`--duration`).
    CommandLine,
    /// A field of the robot config.
    Robot,
    /// A field of a virtual patient.
    Patient,
    /// A field of a protocol.
    Protocol,
    /// A field of a therapy plan.
    Plan,
}

impl Source {
    /// As the table and the messages name it.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::CommandLine => "command line",
            Self::Robot => "robot config",
            Self::Patient => "patient",
            Self::Protocol => "protocol",
            Self::Plan => "plan",
        }
    }
}

/// A number refused by its range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RangeError {
    /// The text is not a number.
    #[error("not a number: `{0}`")]
    NotANumber(String),
    /// The number lies outside the range.
    #[error("{}", .range.refusal(*.value))]
    Outside {
        /// The range.
        range: Range,
        /// The number given.
        value: f64,
    },
}

/// The range of one number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// Where it is given.
    pub source: Source,
    /// The option or field (`--duration`, `timing.link_timeout_secs`).
    pub field: &'static str,
    /// Lowest value.
    pub min: f64,
    /// The lowest value itself is refused (`0 < x`).
    pub min_excluded: bool,
    /// Highest value (included).
    pub max: f64,
    /// Unit, as written after a number (empty for a count or a ratio).
    pub unit: &'static str,
    /// A whole number.
    pub whole: bool,
}

const fn r(source: Source, field: &'static str, min: f64, max: f64, unit: &'static str) -> Range {
    Range { source, field, min, min_excluded: false, max, unit, whole: false }
}

/// `min < x ≤ max`.
const fn above(source: Source, field: &'static str, min: f64, max: f64, unit: &'static str) -> Range {
    Range { source, field, min, min_excluded: true, max, unit, whole: false }
}

const fn count(source: Source, field: &'static str, min: f64, max: f64) -> Range {
    Range { source, field, min, min_excluded: false, max, unit: "", whole: true }
}

use crate::model::math::compact;
use Source::{CommandLine as Cli, Patient as Pat, Plan as Pln, Protocol as Pro, Robot as Rob};

/// Every bounded number, by where it is given.
pub const RANGES: &[Range] = &[
    // The command line.
    above(Cli, "--duration", 0.0, 86_400.0, "s"),
    r(Cli, "--switch", 0.0, 86_400.0, "s"),
    r(Cli, "--fault", 0.0, 86_400.0, "s"),
    count(Cli, "--seed", 0.0, 9_007_199_254_740_991.0),
    r(Cli, "--watchdog-ms", 1.0, 10_000.0, "ms"),
    r(Cli, "--mech-stiffness", 0.0, 5_000.0, "N/m"),
    r(Cli, "--target-x", -2.0, 2.0, "m"),
    r(Cli, "--target-y", -2.0, 2.0, "m"),
    r(Cli, "--amplitude", 0.0, 0.5, "m"),
    r(Cli, "--omega", 0.0, 50.0, "rad/s"),
    r(Cli, "--direction", -10.0, 10.0, "rad"),
    count(Cli, "--seeds", 1.0, 1_000.0),
    count(Cli, "--levels", 3.0, 50.0),
    count(Cli, "--pulse-rounds", 1.0, 50.0),
    r(Cli, "--level-secs", 1.0, 60.0, "s"),
    r(Cli, "--max-extra-secs", 0.0, 600.0, "s"),
    above(Cli, "--minutes", 0.0, 1_440.0, "min"),
    above(Cli, "--live-secs", 0.0, 3_600.0, "s"),
    count(Cli, "--frames", 1.0, 1_000_000.0),
    count(Cli, "--rounds", 1.0, 100_000.0),
    count(Cli, "--sessions", 2.0, 100_000.0),
    count(Cli, "--runs", 1.0, 10_000.0),
    above(Cli, "--round-secs", 0.0, 60.0, "s"),
    count(Cli, "--started-unix-secs", 0.0, 253_402_300_799.0),
    above(Cli, "--l1", 0.0, 2.0, "m"),
    above(Cli, "--l2", 0.0, 2.0, "m"),
    r(Cli, "--theta1", -10.0, 10.0, "rad"),
    r(Cli, "--theta2", -10.0, 10.0, "rad"),
    r(Cli, "--muscle", 0.0, 10_000.0, "N·m/rad"),
    r(Cli, "--endpoint", -100_000.0, 100_000.0, "N/m"),
    above(Cli, "--cutoff-hz", 0.0, 1_000.0, "Hz"),
    r(Cli, "--posture", -2.0, 2.0, "m"),
    above(Cli, "--zeta", 0.0, 10.0, ""),
    r(Cli, "--me", 0.0, 1_000.0, "kg"),
    r(Cli, "--be", 0.0, 100_000.0, "N·s/m"),
    r(Cli, "--ke", 0.0, 1_000_000.0, "N/m"),
    r(Cli, "--mr", 0.0, 1_000.0, "kg"),
    r(Cli, "--kr", 0.0, 1_000_000.0, "N/m"),
    r(Cli, "--distance-cm", 0.0, 1_000.0, "cm"),
    r(Cli, "--force-n", -1_000.0, 1_000.0, "N"),
    // The robot config.
    r(Rob, "rate_hz", 100.0, 10_000.0, "Hz"),
    above(Rob, "arm.l1_m", 0.0, 2.0, "m"),
    above(Rob, "arm.l2_m", 0.0, 2.0, "m"),
    r(Rob, "singularity_margin", 0.0, 0.99, ""),
    r(Rob, "joint_limits_rad", -7.0, 7.0, "rad"),
    above(Rob, "links.m1_kg", 0.0, 100.0, "kg"),
    above(Rob, "links.m2_kg", 0.0, 100.0, "kg"),
    above(Rob, "links.lc1_m", 0.0, 2.0, "m"),
    above(Rob, "links.lc2_m", 0.0, 2.0, "m"),
    r(Rob, "links.i1_kg_m2", 0.0, 10.0, "kg·m²"),
    r(Rob, "links.i2_kg_m2", 0.0, 10.0, "kg·m²"),
    r(Rob, "links.handle_mass_kg", 0.0, 20.0, "kg"),
    r(Rob, "links.viscous_nms_per_rad", 0.0, 100.0, "N·m·s/rad"),
    r(Rob, "links.coulomb_nm", 0.0, 100.0, "N·m"),
    above(Rob, "muscles.max_force_n", 0.0, 20_000.0, "N"),
    above(Rob, "muscles.max_shortening", 0.0, 0.99, ""),
    above(Rob, "muscles.max_pressure_pa", 0.0, 2_000_000.0, "Pa"),
    above(Rob, "muscles.rest_length_m", 0.0, 5.0, "m"),
    r(Rob, "muscles.rest_contraction", 0.0, 0.98, ""),
    above(Rob, "muscles.valve_time_constant_secs", 0.0, 1.0, "s"),
    r(Rob, "muscles.hysteresis_ratio", 0.0, 0.49, ""),
    above(Rob, "muscles.pulley_radius_m", 0.0, 0.5, "m"),
    above(Rob, "torque_gain_pa_per_nm", 0.0, 10_000_000.0, "Pa/(N·m)"),
    r(Rob, "pressure_map", -10_000_000.0, 10_000_000.0, ""),
    r(Rob, "stiffness_range", 0.0, 10_000.0, "N·m/rad"),
    above(Rob, "sensors.force_range_n", 0.0, 10_000.0, "N"),
    r(Rob, "sensors.force_noise_n", 0.0, 10.0, "N"),
    r(Rob, "sensors.force_resolution_n", 0.0, 1.0, "N"),
    r(Rob, "sensors.tip_resolution_m", 0.0, 0.001, "m"),
    above(Rob, "feedback.damping_ratio", 0.0, 10.0, ""),
    above(Rob, "feedback.nominal_mass_kg", 0.0, 100.0, "kg"),
    above(Rob, "feedback.velocity_filter_hz", 0.0, 1_000.0, "Hz"),
    r(Rob, "timing.link_timeout_secs", 0.001, 10.0, "s"),
    r(Rob, "timing.overrun_threshold_secs", 0.000_01, 1.0, "s"),
    count(Rob, "timing.max_consecutive_overruns", 1.0, 100_000.0),
    r(Rob, "timing.overrun_bound_secs", 0.000_1, 10.0, "s"),
    r(Rob, "timing.heartbeat_timeout_secs", 0.01, 60.0, "s"),
    r(Rob, "timing.spin_secs", 0.0, 0.01, "s"),
    above(Rob, "safety.force_limit_n", 0.0, 10_000.0, "N"),
    above(Rob, "safety.velocity_limit_m_per_s", 0.0, 10.0, "m/s"),
    r(Rob, "safety.workspace", -2.0, 2.0, "m"),
    above(Rob, "safety.pressure_tracking_tolerance_pa", 0.0, 2_000_000.0, "Pa"),
    r(Rob, "safety.stuck_encoder_secs", 0.001, 60.0, "s"),
    above(Rob, "safety.stuck_command_travel_m", 0.0, 1.0, "m"),
    above(Rob, "safety.stuck_hand_force_n", 0.0, 1_000.0, "N"),
    r(Rob, "safety.safe_pressure_pa", 0.0, 2_000_000.0, "Pa"),
    r(Rob, "rest_tip_m", -2.0, 2.0, "m"),
    // A virtual patient.
    r(Pat, "limb_mass_kg", 0.0, 50.0, "kg"),
    r(Pat, "passive_damping_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pat, "arm_stiffness_n_per_m", 0.0, 10_000.0, "N/m"),
    r(Pat, "arm_damping_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pat, "visual_delay_secs", 0.0, 1.0, "s"),
    r(Pat, "proprio_delay_secs", 0.0, 1.0, "s"),
    r(Pat, "visual_correction_per_s", 0.0, 100.0, "1/s"),
    r(Pat, "max_force_n", 0.0, 500.0, "N"),
    r(Pat, "noise_base_n", 0.0, 50.0, "N"),
    r(Pat, "noise_signal_ratio", 0.0, 10.0, ""),
    above(Pat, "noise_bandwidth_hz", 0.0, 500.0, "Hz"),
    r(Pat, "tremor_amplitude_n", 0.0, 50.0, "N"),
    r(Pat, "tremor_frequency_hz", 0.0, 100.0, "Hz"),
    r(Pat, "spastic_damping_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pat, "spastic_threshold_m_per_s", 0.0, 10.0, "m/s"),
    r(Pat, "focus.movement", 0.0, 10.0, ""),
    r(Pat, "focus.cross", 0.0, 10.0, ""),
    r(Pat, "force_following", 0.0, 2.0, ""),
    above(Pat, "reach_time_secs", 0.0, 10.0, "s"),
    r(Pat, "hold.shoulder_m", -2.0, 2.0, "m"),
    above(Pat, "hold.upper_arm_m", 0.0, 1.0, "m"),
    above(Pat, "hold.forearm_m", 0.0, 1.0, "m"),
    r(Pat, "hold.joint_stiffness_nm_per_rad", -1_000.0, 1_000.0, "N·m/rad"),
    r(Pat, "hold.joint_damping_nms_per_rad", -100.0, 100.0, "N·m·s/rad"),
    // A protocol.
    r(Pro, "trajectory.centre_m", -2.0, 2.0, "m"),
    r(Pro, "trajectory.amplitude_m", 0.0, 0.5, "m"),
    r(Pro, "trajectory.omega_rad_per_s", 0.0, 50.0, "rad/s"),
    r(Pro, "trajectory.direction_rad", -10.0, 10.0, "rad"),
    r(Pro, "mech_stiffness_n_per_m", 0.0, 5_000.0, "N/m"),
    r(Pro, "stage_stiffness.movement_n_per_m", 0.0, 5_000.0, "N/m"),
    r(Pro, "stage_stiffness.cross_n_per_m", 0.0, 5_000.0, "N/m"),
    // A therapy plan.
    above(Pln, "blocks.duration_secs", 0.0, 86_400.0, "s"),
    r(Pln, "blocks.movement_stiffness_n_per_m", 0.0, 5_000.0, "N/m"),
    r(Pln, "blocks.cross_stiffness_n_per_m", 0.0, 5_000.0, "N/m"),
    above(Pln, "progression.target_error_m", 0.0, 0.5, "m"),
    count(Pln, "progression.consecutive", 1.0, 1_000.0),
    r(Pln, "progression.step_factor", 0.05, 0.99, ""),
    r(Pln, "blocks.dead_band_n", 0.0, 50.0, "N"),
    r(Pln, "progression.min_dead_band_n", 0.0, 50.0, "N"),
    r(Pln, "progression.max_dead_band_n", 0.0, 50.0, "N"),
    above(Pro, "command.v_max_m_per_s", 0.0, 2.0, "m/s"),
    r(Pro, "command.dead_band_n", 0.0, 100.0, "N"),
    above(Pro, "command.force_filter_hz", 0.0, 500.0, "Hz"),
    above(Pro, "command.law.virtual_damping_ns_per_m", 0.0, 10_000.0, "N·s/m"),
    r(Pro, "stage_ramp_secs", 0.0, 60.0, "s"),
    // The approach (control::approach): from 10 mm/s (a 150 mm approach in 28 s) to 100 mm/s
    // (a fifth of the velocity limit); the default 50.
    r(Pro, "approach_speed_m_per_s", 0.01, 0.1, "m/s"),
    r(Pro, "resistive.viscous_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pro, "resistive.elastic_n_per_m", 0.0, 5_000.0, "N/m"),
    r(Pro, "force_training.path.centre_m", -2.0, 2.0, "m"),
    above(Pro, "force_training.path.radius_m", 0.0, 0.5, "m"),
    r(Pro, "force_training.path.omega_rad_per_s", -10.0, 10.0, "rad/s"),
    r(Pro, "force_training.desired_force.amplitude_n", 0.0, 200.0, "N"),
    r(Pro, "force_training.desired_force.x_n", -200.0, 200.0, "N"),
    r(Pro, "force_training.desired_force.y_n", -200.0, 200.0, "N"),
    above(Pro, "force_training.hybrid.mass_kg", 0.0, 1_000.0, "kg"),
    r(Pro, "force_training.hybrid.d1_ns_per_m", 0.0, 10_000.0, "N·s/m"),
    r(Pro, "force_training.hybrid.d2_ns_per_m", 0.0, 10_000.0, "N·s/m"),
    r(Pro, "force_training.hybrid.k_n_per_m", 0.0, 100_000.0, "N/m"),
    above(Pro, "force_training.hybrid.e_max_m", 0.0, 0.5, "m"),
    above(Pro, "force_training.hybrid.alpha_min", 0.0, 0.99, ""),
    above(Pro, "force_training.hybrid.alpha_max", 0.0, 0.99, ""),
    r(Pro, "force_training.hybrid.force_threshold_n", 0.0, 50.0, "N"),
    above(Pro, "force_training.hybrid.speed_limit_m_per_s", 0.0, 2.0, "m/s"),
    above(Pro, "force_training.converged_error_m", 0.0, 0.5, "m"),
    above(Pro, "reach.distance_m", 0.0, 0.3, "m"),
    above(Pro, "reach.trial_secs", 0.0, 60.0, "s"),
    above(Pro, "reach.robot_mass_kg", 0.0, 50.0, "kg"),
    r(Pro, "reach.robot_stiffness_n_per_m", 0.0, 2_000.0, "N/m"),
    above(Pro, "reach.damping.zeta", 0.0, 5.0, ""),
    above(Pro, "reach.human.mass_kg", 0.0, 50.0, "kg"),
    r(Pro, "reach.human.damping_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pro, "reach.human.stiffness_n_per_m", 0.0, 10_000.0, "N/m"),
    above(Pro, "adaptive_damping.law.zeta", 0.0, 5.0, ""),
    above(Pro, "adaptive_damping.robot_mass_kg", 0.0, 50.0, "kg"),
    above(Pro, "adaptive_damping.human.mass_kg", 0.0, 50.0, "kg"),
    r(Pro, "adaptive_damping.human.damping_ns_per_m", 0.0, 1_000.0, "N·s/m"),
    r(Pro, "adaptive_damping.human.stiffness_n_per_m", 0.0, 10_000.0, "N/m"),
];

/// The range of `field` given in `source`.
#[must_use]
pub fn range(source: Source, field: &str) -> Option<&'static Range> {
    RANGES.iter().find(|r| r.source == source && r.field == field)
}

impl Range {
    /// Whether `v` lies in the range.
    #[must_use]
    pub fn contains(&self, v: f64) -> bool {
        let low = if self.min_excluded { v > self.min } else { v >= self.min };
        v.is_finite() && low && v <= self.max && (!self.whole || v.fract() == 0.0)
    }

    /// The range in words: `more than 0 and at most 86400 s`, `from 1 to 1000, a whole number`.
    #[must_use]
    pub fn describe(&self) -> String {
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let whole = if self.whole { ", a whole number" } else { "" };
        let (min, max) = (self.show(self.min), self.show(self.max));
        if self.min_excluded {
            format!("more than {min} and at most {max}{unit}{whole}")
        } else {
            format!("from {min} to {max}{unit}{whole}")
        }
    }

    /// Why `v` is refused: `must be more than 0 and at most 86400 s, got 1e308 s`.
    #[must_use]
    pub fn refusal(&self, v: f64) -> String {
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        format!("must be {}, got {}{unit}", self.describe(), self.show(v))
    }

    /// `v` as the range shows it: a count in all its digits, else [`compact`].
    fn show(&self, v: f64) -> String {
        if self.whole && v.fract() == 0.0 && v.abs() < 1e16 { format!("{}", v as i64) } else { compact(v) }
    }

    /// `v` when it lies in the range; else why not.
    ///
    /// # Errors
    /// [`RangeError::Outside`], which reads as the [`Range::refusal`].
    pub fn check(&self, v: f64) -> Result<f64, RangeError> {
        if self.contains(v) { Ok(v) } else { Err(RangeError::Outside { range: *self, value: v }) }
    }

    /// The text of a command-line value checked: a number in the range.
    ///
    /// # Errors
    /// Not a number, or out of range.
    pub fn parse(&self, text: &str) -> Result<f64, RangeError> {
        let v: f64 = text.trim().parse().map_err(|_| RangeError::NotANumber(text.to_owned()))?;
        // `-0` is zero.
        self.check(v + 0.0)
    }
}

/// The table of every range, in Markdown, as the guide shows it.
#[must_use]
pub fn markdown_table() -> String {
    use std::fmt::Write;
    let mut s = String::from("| where | option or field | range |\n|---|---|---|\n");
    for r in RANGES {
        let _ = writeln!(s, "| {} | `{}` | {} |", r.source.name(), r.field, r.describe());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_compact_and_refusals_name_range_and_value() {
        assert_eq!(compact(1e308), "1e308");
        assert_eq!(compact(86_400.0), "86400");
        assert_eq!(compact(0.25), "0.25");
        assert_eq!(compact(1.5e-7), "1.5e-7");
        assert_eq!(compact(-100_000_000.0), "-1e8");
        assert_eq!(compact(f64::NAN), "NaN");
        let d = range(Source::CommandLine, "--duration").expect("duration");
        assert_eq!(
            d.parse("1e308").map_err(|e| e.to_string()),
            Err("must be more than 0 and at most 86400 s, got 1e308 s".to_owned())
        );
        assert_eq!(
            d.parse("0").map_err(|e| e.to_string()),
            Err("must be more than 0 and at most 86400 s, got 0 s".to_owned())
        );
        assert_eq!(
            d.parse("inf").map_err(|e| e.to_string()),
            Err("must be more than 0 and at most 86400 s, got inf s".to_owned())
        );
        assert_eq!(d.parse("ten").map_err(|e| e.to_string()), Err("not a number: `ten`".to_owned()));
        assert_eq!(d.parse("86400"), Ok(86_400.0));
        let n = range(Source::CommandLine, "--seeds").expect("seeds");
        assert_eq!(
            n.parse("2.5").map_err(|e| e.to_string()),
            Err("must be from 1 to 1000, a whole number, got 2.5".to_owned())
        );
        assert_eq!(n.parse("3"), Ok(3.0));
    }

    #[test]
    fn every_range_is_well_formed_and_named_once() {
        for (i, r) in RANGES.iter().enumerate() {
            assert!(r.min.is_finite() && r.max.is_finite() && r.min < r.max, "{r:?}");
            assert!(!RANGES[..i].iter().any(|o| o.source == r.source && o.field == r.field), "{} named twice", r.field);
        }
    }
}
