//! The therapy protocol: the path, the stages' stiffness and the command parameters.

use super::{ConfigError, SEED000_PROTOCOL_RON, parse, within};
use crate::config::{AdaptiveDamping, CommandParams, HybridParams, LawError, Reach};
use crate::model::math::Vec2;
use crate::model::stage::StageStiffnessTable;
use crate::model::trajectory::{CirclePath, Trajectory};
use serde::{Deserialize, Serialize};

/// Load along the path in the resistive stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResistiveLoad {
    /// Viscous resistance along the path, N·s/m.
    pub viscous_ns_per_m: f64,
    /// Elastic resistance along the path, pulling back to the path centre, N/m.
    pub elastic_n_per_m: f64,
}

/// What the therapist sets for an exercise: target, stage stiffness, command creation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// Name shown and stored.
    pub name: String,
    /// The moving target.
    pub trajectory: Trajectory,
    /// Mechanical (open-loop, muscle co-contraction) stiffness, isotropic, N/m.
    pub mech_stiffness_n_per_m: f64,
    /// Control stiffness per stage, N/m.
    pub stage_stiffness: StageStiffnessTable,
    /// Command value creation.
    pub command: CommandParams,
    /// Duration of a bumpless stage change, s.
    pub stage_ramp_secs: f64,
    /// Load of the resistive stage.
    pub resistive: ResistiveLoad,
    /// The force-training stage: its path, desired force and hybrid law (seed 001). A protocol
    /// written before the stage existed gets seed 001's.
    #[serde(default)]
    pub force_training: ForceTraining,
    /// The reach stage: its distance, trial time, robot impedance and damping law (seed 002).
    /// A protocol written before the stage existed gets [`Reach::standard`].
    #[serde(default)]
    pub reach: Reach,
    /// Adaptive damping in the active and resistive stages (seed 002's law on the tracking
    /// task); off in a protocol that gives none.
    #[serde(default)]
    pub adaptive_damping: AdaptiveDamping,
    /// The approach's speed limit: when a change of stage, plan block or path puts the target
    /// away from the hand, the robot brings the hand there on a minimum-jerk path no faster
    /// than this, m/s. A protocol written before the approach existed gets
    /// [`DEFAULT_APPROACH_SPEED_M_PER_S`].
    #[serde(default = "default_approach_speed")]
    pub approach_speed_m_per_s: f64,
    /// No approach: a change puts the target away from the hand at once (seed 001's start far
    /// off the circle, its Fig. 4). The simulator only: refused on a device link.
    // Always written: a header written without it reads as a file from before the approach
    // (which ran without one: `true`).
    #[serde(default)]
    pub no_approach: bool,
}

/// The approach speed of a protocol that gives none, m/s: 50 mm/s, a slow guided movement (a
/// tenth of the safety velocity limit; the impaired virtual patient's spastic resistance, which
/// grows with speed above 10 mm/s, stays under 3 N there), 150 mm — force training's circle from
/// the tracking path — in under 6 s.
pub const DEFAULT_APPROACH_SPEED_M_PER_S: f64 = 0.05;

const fn default_approach_speed() -> f64 {
    DEFAULT_APPROACH_SPEED_M_PER_S
}

/// The desired force of the force-training stage, `F_d(t)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ForceProfile {
    /// Seed 001's: `F_d = A (sin ωt, cos ωt)`, ω the path's — a force of constant size turning
    /// against the path's sense.
    Rotating {
        /// Its size A, N.
        amplitude_n: f64,
    },
    /// A constant force, N.
    Constant {
        /// x component, N.
        x_n: f64,
        /// y component, N.
        y_n: f64,
    },
}

impl ForceProfile {
    /// `F_d` at path time `t_secs` on a path turning at `omega_rad_per_s`, N.
    #[must_use]
    pub fn at(&self, t_secs: f64, omega_rad_per_s: f64) -> Vec2 {
        match *self {
            Self::Rotating { amplitude_n } => {
                let (s, c) = (omega_rad_per_s * t_secs).sin_cos();
                Vec2::new(amplitude_n * s, amplitude_n * c)
            }
            Self::Constant { x_n, y_n } => Vec2::new(x_n, y_n),
        }
    }

    /// How fast `F_d` changes at path time `t_secs`, N/s.
    #[must_use]
    pub fn rate_at(&self, t_secs: f64, omega_rad_per_s: f64) -> Vec2 {
        match *self {
            Self::Rotating { amplitude_n } => {
                let (s, c) = (omega_rad_per_s * t_secs).sin_cos();
                Vec2::new(amplitude_n * omega_rad_per_s * c, -amplitude_n * omega_rad_per_s * s)
            }
            Self::Constant { .. } => Vec2::zeros(),
        }
    }

    /// The largest size the profile reaches, N.
    #[must_use]
    pub fn peak_n(&self) -> f64 {
        match *self {
            Self::Rotating { amplitude_n } => amplitude_n.abs(),
            Self::Constant { x_n, y_n } => x_n.hypot(y_n),
        }
    }
}

/// The force-training stage's settings (seed 001, SPEC §3.7).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceTraining {
    /// The desired path `r_d(t)`.
    pub path: CirclePath,
    /// The desired force `F_d(t)`.
    pub desired_force: ForceProfile,
    /// M, D1, D2, K, `E_max` per axis, α's limits and the force threshold of `F_d′`.
    pub hybrid: HybridParams,
    /// Position error under which the hand counts as on the path, for the segment's
    /// convergence time (`tonus report`), m.
    pub converged_error_m: f64,
}

/// The largest desired force a protocol may ask for, as a share of the supervisor's force
/// limit: the patient's force follows `F_d` plus their own noise and the transients of a
/// start, and must not reach the limit in normal use.
pub const DESIRED_FORCE_SHARE_OF_LIMIT: f64 = 2.0 / 3.0;

impl ForceTraining {
    /// Seed 001's simulation in the simulator's workspace: a circle of 150 mm at ω = π/3 rad/s
    /// round the middle of the safety workspace (x 0.15–0.55 m, y −0.05–0.40 m), 30 N turning,
    /// the seed's M, D1, D2, K ([`HybridParams::seed001`]), on the path within 30 mm (the
    /// simulated patient's hand wanders 10–25 mm about the circle, see the guide's force-training chapter).
    #[must_use]
    pub const fn seed001() -> Self {
        Self {
            path: CirclePath {
                centre_m: Vec2::new(0.35, 0.175),
                radius_m: 0.15,
                omega_rad_per_s: std::f64::consts::FRAC_PI_3,
            },
            desired_force: ForceProfile::Rotating { amplitude_n: 30.0 },
            hybrid: HybridParams::seed001(),
            converged_error_m: 0.03,
        }
    }

    /// Refuses a desired force above [`DESIRED_FORCE_SHARE_OF_LIMIT`] of `force_limit_n` —
    /// refused, not clamped: the therapist asked for something the robot will not do.
    ///
    /// # Errors
    /// [`LawError::ForceCap`], with both numbers.
    pub fn check_force_cap(&self, force_limit_n: f64) -> Result<(), LawError> {
        let cap_n = DESIRED_FORCE_SHARE_OF_LIMIT * force_limit_n;
        let peak_n = self.desired_force.peak_n();
        if peak_n <= cap_n { Ok(()) } else { Err(LawError::ForceCap { peak_n, cap_n, force_limit_n }) }
    }

    /// Both checks of a change made while Tonus runs (the console, the controller): every
    /// value in its range ([`ForceTraining::validate`]) and the desired force under its cap
    /// ([`ForceTraining::check_force_cap`]).
    ///
    /// # Errors
    /// The first reason it is refused.
    pub fn check(&self, force_limit_n: f64) -> Result<(), LawError> {
        self.validate()?;
        self.check_force_cap(force_limit_n)
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "protocol";
        let p = &self.path;
        within(W, "force_training.path.centre_m", p.centre_m.x)?;
        within(W, "force_training.path.centre_m", p.centre_m.y)?;
        within(W, "force_training.path.radius_m", p.radius_m)?;
        within(W, "force_training.path.omega_rad_per_s", p.omega_rad_per_s)?;
        match self.desired_force {
            ForceProfile::Rotating { amplitude_n } => {
                within(W, "force_training.desired_force.amplitude_n", amplitude_n)?;
            }
            ForceProfile::Constant { x_n, y_n } => {
                within(W, "force_training.desired_force.x_n", x_n)?;
                within(W, "force_training.desired_force.y_n", y_n)?;
            }
        }
        let h = &self.hybrid;
        within(W, "force_training.hybrid.mass_kg", h.mass_kg)?;
        within(W, "force_training.hybrid.d1_ns_per_m", h.d1_ns_per_m)?;
        within(W, "force_training.hybrid.d2_ns_per_m", h.d2_ns_per_m)?;
        within(W, "force_training.hybrid.k_n_per_m", h.k_n_per_m)?;
        within(W, "force_training.hybrid.e_max_m", h.e_max_m.x)?;
        within(W, "force_training.hybrid.e_max_m", h.e_max_m.y)?;
        within(W, "force_training.hybrid.alpha_min", h.alpha_min)?;
        within(W, "force_training.hybrid.alpha_max", h.alpha_max)?;
        super::check(W, "force_training.hybrid.alpha_min", h.alpha_min < h.alpha_max, || {
            format!("must be below alpha_max ({}), got {}", h.alpha_max, h.alpha_min)
        })?;
        within(W, "force_training.hybrid.force_threshold_n", h.force_threshold_n)?;
        within(W, "force_training.hybrid.speed_limit_m_per_s", h.speed_limit_m_per_s)?;
        within(W, "force_training.converged_error_m", self.converged_error_m)?;
        Ok(())
    }
}

impl Default for ForceTraining {
    fn default() -> Self {
        Self::seed001()
    }
}

impl Protocol {
    /// Parses and validates a protocol.
    ///
    /// # Errors
    /// [`ConfigError`] naming the field that is wrong.
    pub fn from_ron(text: &str) -> Result<Self, ConfigError> {
        let p: Self = parse("protocol", text)?;
        p.validate()?;
        Ok(p)
    }

    /// The shipped seed-000 tracking protocol.
    ///
    /// # Panics
    /// Never in a released build: the shipped file is checked by a unit test.
    #[must_use]
    #[allow(clippy::missing_panics_doc, clippy::expect_used)]
    pub fn seed000() -> Self {
        Self::from_ron(SEED000_PROTOCOL_RON).expect("the shipped protocol is valid")
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] for the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const W: &str = "protocol";
        let t = &self.trajectory;
        within(W, "trajectory.centre_m", t.centre_m.x)?;
        within(W, "trajectory.centre_m", t.centre_m.y)?;
        within(W, "trajectory.amplitude_m", t.amplitude_m)?;
        within(W, "trajectory.omega_rad_per_s", t.omega_rad_per_s)?;
        within(W, "trajectory.direction_rad", t.direction_rad)?;
        within(W, "mech_stiffness_n_per_m", self.mech_stiffness_n_per_m)?;
        for st in crate::model::stage::Stage::ALL {
            let s = self.stage_stiffness.get(st);
            within(W, "stage_stiffness.movement_n_per_m", s.movement_n_per_m)?;
            within(W, "stage_stiffness.cross_n_per_m", s.cross_n_per_m)?;
        }
        within(W, "command.v_max_m_per_s", self.command.v_max_m_per_s)?;
        within(W, "command.dead_band_n", self.command.dead_band_n)?;
        within(W, "command.force_filter_hz", self.command.force_filter_hz)?;
        if let crate::config::VelocityLaw::Proportional { virtual_damping_ns_per_m } = self.command.law {
            within(W, "command.law.virtual_damping_ns_per_m", virtual_damping_ns_per_m)?;
        }
        within(W, "stage_ramp_secs", self.stage_ramp_secs)?;
        within(W, "approach_speed_m_per_s", self.approach_speed_m_per_s)?;
        within(W, "resistive.viscous_ns_per_m", self.resistive.viscous_ns_per_m)?;
        within(W, "resistive.elastic_n_per_m", self.resistive.elastic_n_per_m)?;
        self.force_training.validate()?;
        let r = &self.reach;
        within(W, "reach.distance_m", r.distance_m)?;
        within(W, "reach.trial_secs", r.trial_secs)?;
        within(W, "reach.robot_mass_kg", r.robot_mass_kg)?;
        within(W, "reach.robot_stiffness_n_per_m", r.robot_stiffness_n_per_m)?;
        if let crate::config::DampingLaw::Fixed { zeta } = r.damping {
            within(W, "reach.damping.zeta", zeta)?;
        }
        within(W, "reach.human.mass_kg", r.human.mass_kg)?;
        within(W, "reach.human.damping_ns_per_m", r.human.damping_ns_per_m)?;
        within(W, "reach.human.stiffness_n_per_m", r.human.stiffness_n_per_m)?;
        super::check(W, "reach.damping", r.check_feasible().is_ok(), || {
            r.check_feasible().err().map(|e| e.to_string()).unwrap_or_default()
        })?;
        let a = &self.adaptive_damping;
        if let Some(crate::config::DampingLaw::Fixed { zeta }) = a.law {
            within(W, "adaptive_damping.law.zeta", zeta)?;
        }
        within(W, "adaptive_damping.robot_mass_kg", a.robot_mass_kg)?;
        within(W, "adaptive_damping.human.mass_kg", a.human.mass_kg)?;
        within(W, "adaptive_damping.human.damping_ns_per_m", a.human.damping_ns_per_m)?;
        within(W, "adaptive_damping.human.stiffness_n_per_m", a.human.stiffness_n_per_m)?;
        // K_r = 0 (the active stage) is the stricter case.
        super::check(W, "adaptive_damping.law", a.check_feasible(0.0).is_ok(), || {
            a.check_feasible(0.0).err().map(|e| e.to_string()).unwrap_or_default()
        })
    }
}
