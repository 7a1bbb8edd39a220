//! Virtual patients (SPEC §4): `none` (limb mass only), `healthy` and `impaired`.
//!
//! A voluntary patient tracks the target on the screen like a human operator:
//! - vision is delayed by the visuomotor delay `d_v` (drawn per seed from the configured
//!   range); the patient extrapolates the slow, predictable target over that delay;
//! - a slow visual correction integrates the seen error `p(t−d_v) − x(t−d_v)`, so residual
//!   offsets caused by the robot are worked away;
//! - the arm is an impedance around the intended position `x_des` (the extrapolated target
//!   plus the correction), acting on the felt hand position delayed by the reflex delay `d_p`:
//!   `F = K_h (x_des − x(t−d_p)) + B_h (ẋ_des − ẋ(t−d_p))`, limited to the maximum force;
//! - motor noise is band-limited and grows with the force (signal-dependent noise), tremor is a
//!   sinusoid in a fixed direction, spasticity a velocity-dependent resistance above a
//!   threshold speed, and the limb has passive damping. The limb mass rides on the handle;
//! - effort is split over the directions as the therapist instructed for the stage
//!   (`PatientConfig::focus`): where the robot holds the path the patient relaxes across it and
//!   concentrates on moving along it, as seed 000 reads its own force data ("the subjects
//!   concentrated on the operation on movement direction"); in passive they go along with the
//!   robot (the "slacking" of assisted subjects, Emken et al. 2007, seed 000 ref. 8). The split
//!   scales the arm stiffness, damping and visual correction along each direction;
//! - in force training the screen also shows the desired force (an arrow at the hand): the
//!   patient adds it, seen with the same visual delay and extrapolated over it like the target,
//!   times their `force_following`, to the push with which they follow the path — all within
//!   their maximum force. A strong patient so meets seed 001's 30 N while staying on the circle;
//!   a weak one falls short, and the hybrid law gives the path priority.

use crate::config::{EffortSplit, PatientConfig};
use crate::model::math::{Mat2, Mat2Ext, Vec2, Vec2Ext};
use crate::model::stage::Stage;
use crate::model::trajectory::TargetState;
use crate::sim::rng::Rng;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Seen {
    target: TargetState,
    desired_force_n: Vec2,
    desired_force_rate_n_per_s: Vec2,
    tip_m: Vec2,
    tip_velocity_m_per_s: Vec2,
}

/// What the patient sees on their screen.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Screen {
    /// The target.
    pub target: TargetState,
    /// The desired force (force training's arrow; zero in the other stages), N.
    pub desired_force_n: Vec2,
    /// How fast the arrow changes, N/s: the patient anticipates a smooth, predictable arrow
    /// as they do the target.
    pub desired_force_rate_n_per_s: Vec2,
    /// The reach stage: where the robot's spring along the reach is at rest and its stiffness
    /// (N/m), which the patient has learned from practice trials (`None` in the other
    /// stages: the target is tracked, not reached for).
    pub reach_load: Option<(Vec2, f64)>,
}

impl Screen {
    /// A screen showing only a target.
    #[must_use]
    pub fn target(target: TargetState) -> Self {
        Self { target, ..Self::default() }
    }
}

/// The force the patient exerts, with its parts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PatientForce {
    /// Total force the patient exerts on the handle (the limb's inertia excluded), N.
    pub total_n: Vec2,
    /// The voluntary part (tracking), N.
    pub voluntary_n: Vec2,
}

/// A posture being held (see [`Patient::hold`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[expect(clippy::struct_field_names, reason = "every name carries its unit, and all three end in metres")]
struct Hold {
    at_m: Vec2,
    stiffness_n_per_m: Mat2,
    damping_ns_per_m: Mat2,
}

/// A virtual patient.
#[derive(Clone, Debug)]
pub struct Patient {
    cfg: PatientConfig,
    rng: Rng,
    visual_delay_ticks: usize,
    proprio_delay_ticks: usize,
    visual_delay_secs: f64,
    history: Vec<Seen>,
    head: usize,
    filled: usize,
    correction_m: Vec2,
    noise_n: Vec2,
    tremor_dir: Vec2,
    /// Tremor phase as a unit phasor (cos, sin), turned by `tremor_step` every tick.
    tremor_phasor: Vec2,
    tremor_step: Vec2,
    effort: Mat2,
    /// Per-tick decay of the motor-noise process, `exp(−dt/τ)`.
    noise_decay: f64,
    hold: Option<Hold>,
    /// The reach under way (the reach stage).
    reach: Option<ReachPlan>,
}

/// A point-to-point reach (the reach stage): the arm's equilibrium moves from `from_m` to
/// `to_m` along a minimum-jerk path (Flash & Hogan 1985) over the patient's reach time.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ReachPlan {
    /// The target seen when the reach was planned.
    goal_m: Vec2,
    from_m: Vec2,
    to_m: Vec2,
    elapsed_secs: f64,
}

/// Largest visual correction the patient builds up, m.
const MAX_CORRECTION_M: f64 = 0.05;

/// Largest gap between the intended and the felt hand position the arm's stiffness acts on,
/// m: a patient far from the target closes the gap in a deliberate movement, not by throwing
/// the arm at it with their whole strength. Tracking errors are millimetres; a start off the
/// path (force training) is 150 mm.
const MAX_PURSUIT_M: f64 = 0.03;

impl Patient {
    /// A patient from `cfg`, with its random draws from `seed`, stepped every `dt_secs`.
    #[must_use]
    pub fn new(cfg: PatientConfig, seed: u64, dt_secs: f64) -> Self {
        let mut rng = Rng::new(seed, 0x5041_5449);
        let [lo, hi] = cfg.visual_delay_secs;
        let visual_delay_secs = if hi > lo { rng.range(lo, hi) } else { lo };
        let visual_delay_ticks = (visual_delay_secs / dt_secs).round() as usize;
        let proprio_delay_ticks = (cfg.proprio_delay_secs / dt_secs).round() as usize;
        let tremor_dir = Vec2::from_angle(rng.range(0.0, std::f64::consts::PI));
        let tremor_phase_rad = rng.range(0.0, std::f64::consts::TAU);
        let len = visual_delay_ticks.max(proprio_delay_ticks) + 1;
        let cfg_tremor_hz = cfg.tremor_frequency_hz;
        let cfg_noise_hz = cfg.noise_bandwidth_hz;
        Self {
            cfg,
            rng,
            visual_delay_ticks,
            proprio_delay_ticks,
            visual_delay_secs,
            history: vec![Seen::default(); len],
            head: 0,
            filled: 0,
            correction_m: Vec2::zeros(),
            noise_n: Vec2::zeros(),
            tremor_dir,
            tremor_phasor: Vec2::from_angle(tremor_phase_rad),
            tremor_step: Vec2::from_angle(std::f64::consts::TAU * cfg_tremor_hz * dt_secs),
            effort: Mat2::identity(),
            hold: None,
            reach: None,
            noise_decay: (-dt_secs * std::f64::consts::TAU * cfg_noise_hz).exp(),
        }
    }

    /// Tells the patient which stage they are in and which way the target moves: they spread
    /// their effort accordingly.
    pub fn instruct(&mut self, stage: Stage, movement_angle_rad: f64) {
        let EffortSplit { movement, cross } = self.cfg.focus.get(stage);
        self.effort = Mat2::oriented(movement_angle_rad, movement, cross);
    }

    /// Tells the patient to hold `posture_m` and not to react (the impedance assessment), or,
    /// with `None`, to go back to the exercise. While holding, the arm is its own impedance
    /// around the posture (`PatientConfig::hold`, no delay: co-contraction, not a reaction),
    /// with the limb's passive damping and spasticity and the base motor noise and tremor;
    /// the voluntary tracking rests. Returns false (and holds nothing) when the arm cannot
    /// reach the posture.
    pub fn hold(&mut self, posture_m: Option<Vec2>) -> bool {
        self.hold = posture_m.and_then(|p| {
            let (stiffness_n_per_m, damping_ns_per_m) = self.cfg.hold.endpoint(p)?;
            Some(Hold { at_m: p, stiffness_n_per_m, damping_ns_per_m })
        });
        posture_m.is_none() || self.hold.is_some()
    }

    /// The arm's true endpoint impedance while it holds a posture: the limb's mass (riding on
    /// the handle, the same in every direction), its passive damping plus the hold's, and the
    /// hold's stiffness (spasticity, which acts only above its threshold speed, left out).
    #[must_use]
    pub fn hold_impedance(&self) -> Option<crate::model::impedance::EndpointImpedance> {
        let h = self.hold?;
        let c = &self.cfg;
        // A patient who does nothing (`none`) holds nothing: the limb's mass and damping only.
        let (own_b, own_k) =
            if c.voluntary { (h.damping_ns_per_m, h.stiffness_n_per_m) } else { (Mat2::zeros(), Mat2::zeros()) };
        Some(crate::model::impedance::EndpointImpedance {
            mass_kg: Mat2::identity() * c.limb_mass_kg,
            damping_ns_per_m: own_b + Mat2::identity() * c.passive_damping_ns_per_m,
            stiffness_n_per_m: own_k,
        })
    }

    /// How the patient spreads their effort now (movement/cross split in the robot frame).
    #[must_use]
    pub const fn effort(&self) -> Mat2 {
        self.effort
    }

    /// The visuomotor delay this patient drew, s.
    #[must_use]
    pub const fn visual_delay_secs(&self) -> f64 {
        self.visual_delay_secs
    }

    /// The configuration.
    #[must_use]
    pub const fn config(&self) -> &PatientConfig {
        &self.cfg
    }

    fn delayed(&self, ticks: usize) -> Seen {
        let back = ticks.min(self.filled.saturating_sub(1));
        let len = self.history.len();
        self.history[(self.head + len - back) % len]
    }

    /// One step: the patient sees the target, the desired force (zero outside force training)
    /// and their tip, and pushes.
    pub fn step(&mut self, screen: Screen, tip_m: Vec2, tip_velocity_m_per_s: Vec2, dt_secs: f64) -> PatientForce {
        let Screen { target, desired_force_n, desired_force_rate_n_per_s, reach_load } = screen;
        let len = self.history.len();
        self.head = (self.head + 1) % len;
        self.history[self.head] =
            Seen { target, desired_force_n, desired_force_rate_n_per_s, tip_m, tip_velocity_m_per_s };
        self.filled = (self.filled + 1).min(len);
        let c = &self.cfg;
        let v = tip_velocity_m_per_s;
        let mut total = v * (-c.passive_damping_ns_per_m);
        let speed = v.norm();
        if c.spastic_damping_ns_per_m > 0.0 && speed > c.spastic_threshold_m_per_s {
            total -= v * (c.spastic_damping_ns_per_m * (speed - c.spastic_threshold_m_per_s) / speed);
        }
        if !c.voluntary {
            return PatientForce { total_n: total, voluntary_n: Vec2::zeros() };
        }
        if let Some(h) = self.hold {
            let own = -(h.stiffness_n_per_m * (tip_m - h.at_m) + h.damping_ns_per_m * v);
            total += own + self.motor_noise(c.noise_base_n) + self.tremor();
            return PatientForce { total_n: total, voluntary_n: own };
        }
        let seen = self.delayed(self.visual_delay_ticks);
        let felt = self.delayed(self.proprio_delay_ticks);
        if let Some(load) = reach_load {
            let (base, ratio) = (c.noise_base_n, c.noise_signal_ratio);
            let voluntary = self.reach_force(seen.target.position_m, load, &felt, dt_secs);
            let sigma = base + ratio * voluntary.norm();
            total += voluntary + self.motor_noise(sigma) + self.tremor();
            return PatientForce { total_n: total, voluntary_n: voluntary };
        }
        self.reach = None;
        let d = self.visual_delay_secs;
        let predicted = seen.target.position_m + seen.target.velocity_m_per_s * d;
        let error = seen.target.position_m - seen.tip_m;
        let g = self.effort;
        self.correction_m =
            (self.correction_m + g * error * (c.visual_correction_per_s * dt_secs)).clamp_norm(MAX_CORRECTION_M);
        let desired = predicted + self.correction_m;
        // The desired force as seen, extrapolated over the delay.
        let shown = seen.desired_force_n + seen.desired_force_rate_n_per_s * d;
        let voluntary = (g
            * ((desired - felt.tip_m).clamp_norm(MAX_PURSUIT_M) * c.arm_stiffness_n_per_m
                + (seen.target.velocity_m_per_s - felt.tip_velocity_m_per_s) * c.arm_damping_ns_per_m)
            + shown * c.force_following)
            .clamp_norm(c.max_force_n);
        // Band-limited, signal-dependent motor noise.
        let sigma = c.noise_base_n + c.noise_signal_ratio * voluntary.norm();
        total += voluntary + self.motor_noise(sigma) + self.tremor();
        PatientForce { total_n: total, voluntary_n: voluntary }
    }

    /// The reach stage's voluntary force: when the target seen moves (the visual delay after it
    /// jumped), a reach is planned from the hand felt there to the target — to beyond it by as
    /// much as the robot's spring will hold the hand back, `(K_r/K_arm)(goal − rest)`, which
    /// practice trials teach — and the arm's stiffness and damping act about its minimum-jerk
    /// equilibrium path; no visual correction (a reach is over before it would act).
    fn reach_force(&mut self, seen_target_m: Vec2, (rest_m, load_n_per_m): (Vec2, f64), felt: &Seen, dt: f64) -> Vec2 {
        let c = &self.cfg;
        if self.reach.is_none_or(|r| (r.goal_m - seen_target_m).norm() > 1e-4) {
            let k_arm = c.arm_stiffness_n_per_m.max(1.0);
            let to_m = seen_target_m + (seen_target_m - rest_m) * (load_n_per_m / k_arm);
            self.reach = Some(ReachPlan { goal_m: seen_target_m, from_m: felt.tip_m, to_m, elapsed_secs: 0.0 });
            self.correction_m = Vec2::zeros();
        }
        let Some(plan) = self.reach.as_mut() else { return Vec2::zeros() };
        let t_move = c.reach_time_secs;
        let tau = (plan.elapsed_secs / t_move).clamp(0.0, 1.0);
        plan.elapsed_secs += dt;
        let (tau2, tau3) = (tau * tau, tau * tau * tau);
        let s = tau3 * 6.0f64.mul_add(tau2, 15.0f64.mul_add(-tau, 10.0));
        let ds = 30.0 * tau2 * (tau2 - 2.0 * tau + 1.0) / t_move;
        let span = plan.to_m - plan.from_m;
        let (lambda, lambda_v) = (plan.from_m + span * s, span * ds);
        (self.effort
            * ((lambda - felt.tip_m) * c.arm_stiffness_n_per_m
                + (lambda_v - felt.tip_velocity_m_per_s) * c.arm_damping_ns_per_m))
            .clamp_norm(c.max_force_n)
    }

    /// One step of the motor noise (Ornstein–Uhlenbeck per axis, discretised exactly: stable
    /// for any bandwidth, stationary standard deviation `sigma`), N.
    fn motor_noise(&mut self, sigma: f64) -> Vec2 {
        let decay = self.noise_decay;
        let kick = sigma * decay.mul_add(-decay, 1.0).sqrt();
        self.noise_n = self.noise_n * decay + Vec2::new(self.rng.noise(), self.rng.noise()) * kick;
        self.noise_n
    }

    /// One step of the tremor, N: the phasor turned by one tick (complex multiplication) and
    /// pulled back to unit length.
    fn tremor(&mut self) -> Vec2 {
        let (z, w) = (self.tremor_phasor, self.tremor_step);
        let turned = Vec2::new(z.x * w.x - z.y * w.y, z.x * w.y + z.y * w.x);
        self.tremor_phasor = turned * (1.5 - 0.5 * turned.dot(&turned));
        self.tremor_dir * (self.cfg.tremor_amplitude_n * self.tremor_phasor.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_is_drawn_from_the_configured_range_and_is_reproducible() {
        let cfg = PatientConfig::builtin("healthy").expect("healthy");
        for seed in 0..20 {
            let a = Patient::new(cfg.clone(), seed, 0.001);
            let b = Patient::new(cfg.clone(), seed, 0.001);
            assert!((0.15..=0.20).contains(&a.visual_delay_secs()));
            assert!((a.visual_delay_secs() - b.visual_delay_secs()).abs() < f64::EPSILON);
        }
    }

    #[test]
    fn none_only_damps() {
        let cfg = PatientConfig::builtin("none").expect("none");
        let mut p = Patient::new(cfg, 1, 0.001);
        let t = TargetState::default();
        let f = p.step(Screen::target(t), Vec2::zeros(), Vec2::new(0.1, 0.0), 0.001);
        assert!((f.total_n.x + 0.2).abs() < 1e-12 && f.total_n.y.abs() < 1e-12);
    }

    #[test]
    fn healthy_pushes_toward_a_target_it_has_seen() {
        let cfg = PatientConfig::builtin("healthy").expect("healthy");
        let mut p = Patient::new(
            PatientConfig { noise_base_n: 0.0, noise_signal_ratio: 0.0, tremor_amplitude_n: 0.0, ..cfg },
            1,
            0.001,
        );
        let t = TargetState { position_m: Vec2::new(0.0, 0.01), velocity_m_per_s: Vec2::zeros() };
        let mut f = PatientForce::default();
        for _ in 0..300 {
            f = p.step(Screen::target(t), Vec2::zeros(), Vec2::zeros(), 0.001);
        }
        // 10 mm short, K_h = 300 N/m: at least 3 N toward +y.
        assert!(f.voluntary_n.y >= 3.0 && f.voluntary_n.x.abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn impaired_is_weak() {
        let cfg = PatientConfig::builtin("impaired").expect("impaired");
        let max = cfg.max_force_n;
        let mut p = Patient::new(cfg, 3, 0.001);
        let t = TargetState { position_m: Vec2::new(0.0, 0.5), velocity_m_per_s: Vec2::zeros() };
        for _ in 0..500 {
            let f = p.step(Screen::target(t), Vec2::zeros(), Vec2::zeros(), 0.001);
            assert!(f.voluntary_n.norm() <= max + 1e-9);
        }
    }
}
