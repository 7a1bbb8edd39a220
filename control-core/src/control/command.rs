//! Command value creation (seed 000, eq. 10–13; SPEC §3.5).
//!
//! - passive: `x_cmd = p_cmd(t)`, the target itself (eq. 10);
//! - active-assistive: the cross component follows the target, the movement component is
//!   `∫ v_cmd dt` along the movement direction (eq. 11);
//! - active: `x_cmd = ∫ v_cmd dt` in both directions (eq. 13);
//! - resistive: the cross component follows the target, the movement component follows the tip
//!   (so the only load along the path is the therapist-set resistance, see `controller`);
//! - force training: `x_cmd = r`, the commanded position of seed 001's hybrid law integrated
//!   as an admittance (`control::hybrid`), with α from the hand's error to the desired path and
//!   `F_h′` the handle force of the previous tick;
//! - reach: along the reach, seed 002's robot impedance integrated as an admittance
//!   (`control::reach`); across it, the target's line.
//!
//! `v_cmd` comes from the patient's force at the handle. The seed's law (eq. 12) is
//! `v_cmd = v_max F/|F|`, which jumps to `v_max` for any force however small; Tonus adds a dead
//! band (below it `v_cmd = 0`) and offers a proportional variant `v = F/B_virtual`, capped at
//! `v_max`.

use crate::config::CommandParams;
use crate::config::{HybridParams, Reach};
use crate::control::hybrid::{self, HybridAdmittance, HybridInput, HybridTerms};
use crate::control::reach::ReachAdmittance;
use crate::model::math::{Vec2, Vec2Ext};
use crate::model::stage::{Stage, StageRamp};
use crate::model::trajectory::TargetState;

/// The created command: position and velocity, in the robot frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Commanded tip position `x_cmd`, m.
    pub position_m: Vec2,
    /// Commanded tip velocity `ẋ_cmd`, m/s.
    pub velocity_m_per_s: Vec2,
}

/// What command creation sees each tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandInputs {
    /// The target.
    pub target: TargetState,
    /// Patient force at the handle (filtered), N.
    pub force_n: Vec2,
    /// Measured tip position, m.
    pub tip_m: Vec2,
    /// Measured tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// Unit vector of the movement direction.
    pub movement_dir: Vec2,
    /// Force training: the desired path's point `r_d`, `ṙ_d` (the circle).
    pub desired: TargetState,
    /// Force training: the desired force `F_d`, N.
    pub desired_force_n: Vec2,
    /// Force training: the hybrid law's parameters.
    pub hybrid: HybridParams,
    /// Force training: over this time from the stage's start the desired force grows in (the
    /// stage ramp), s.
    pub force_ramp_secs: f64,
    /// Force training: the stiffness with which the arm follows the command (control plus
    /// mechanical), N/m: the command is set off by the patient's force over it so that the
    /// hand, not the command, follows the law (see `hybrid_step`).
    pub follow_stiffness_n_per_m: f64,
    /// Reach: the settings.
    pub reach: Reach,
    /// Reach: the centre the start and the goal lie either side of, m.
    pub reach_centre_m: Vec2,
    /// Reach: the stiffness with which the arm follows the command, N/m (as
    /// `follow_stiffness_n_per_m`, for the reach's command).
    pub reach_follow_stiffness_n_per_m: f64,
    /// Active: adaptive damping's robot viscosity along the path, N·s/m (`None`: off). The
    /// movement along the path then follows `v = (|F| − dead band)/B_r` in the force's
    /// direction's component along it, capped at `v_max`.
    pub active_damping_along_ns_per_m: Option<f64>,
}

/// The state of command value creation for one stage: the integrator of eq. 11/13.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandGenerator {
    stage: Stage,
    integrated_m: Vec2,
    /// Force training: the hybrid law's commanded position and velocity.
    admittance: HybridAdmittance,
    /// Force training: the handle force of the previous tick, `F_h′`, N.
    last_force_n: Vec2,
    /// Force training: what the law computed in the last tick.
    terms: HybridTerms,
    /// Force training: time since the law started, s (the desired force grows in over the
    /// stage ramp: at once it would be a 30 N step for the patient). Reach: time since the
    /// stage started (the trials' clock).
    engaged_secs: f64,
    /// Reach: the robot's impedance along the reach (`None` until its first tick, which starts
    /// it where the command is).
    reach: Option<ReachAdmittance>,
    /// Reach: the target of the last tick, m.
    reach_target_m: Vec2,
}

impl CommandGenerator {
    /// Starts command creation for `stage` from the command `start_m` (bumpless start).
    #[must_use]
    pub fn new(stage: Stage, start_m: Vec2) -> Self {
        Self {
            stage,
            integrated_m: start_m,
            admittance: HybridAdmittance::at(start_m),
            last_force_n: Vec2::zeros(),
            terms: HybridTerms::default(),
            engaged_secs: 0.0,
            reach: None,
            reach_target_m: start_m,
        }
    }

    /// Reach: the target of the last tick, and the robot's impedance along the reach.
    #[must_use]
    pub fn reach_state(&self) -> Option<(Vec2, ReachAdmittance)> {
        self.reach.map(|r| (self.reach_target_m, r))
    }

    /// The command now belongs to this generator alone (a stage change finished at
    /// `position_m`, which is this generator's own command): the integrators carry on from
    /// there, and the hybrid law keeps its velocity (a restart would step the command's).
    pub fn settle_at(&mut self, position_m: Vec2) {
        // The hybrid law's command is its admittance's position set off by the patient's force:
        // at the ramp's end it already is `position_m`, and its state carries on untouched.
        if self.stage != Stage::ForceTraining {
            self.integrated_m = position_m;
        }
    }

    /// Force training: what the hybrid law computed in the last tick (zeros in other stages).
    #[must_use]
    pub const fn hybrid_terms(&self) -> HybridTerms {
        self.terms
    }

    /// The stage this generator creates commands for.
    #[must_use]
    pub const fn stage(&self) -> Stage {
        self.stage
    }

    /// One step: creates the command from the target, the patient force and the tip state.
    pub fn update(&mut self, params: &CommandParams, inputs: &CommandInputs, dt_secs: f64) -> Command {
        let CommandInputs { target, force_n, tip_m, tip_velocity_m_per_s, movement_dir: u, .. } = *inputs;
        let n = u.perp_ccw();
        match self.stage {
            Stage::Passive => {
                self.integrated_m = target.position_m;
                Command { position_m: target.position_m, velocity_m_per_s: target.velocity_m_per_s }
            }
            Stage::ActiveAssistive => {
                let v = params.velocity(force_n);
                let v_move = v.dot(&u);
                let s = self.integrated_m.dot(&u) + v_move * dt_secs;
                let cross = target.position_m.dot(&n);
                self.integrated_m = u * s + n * cross;
                Command {
                    position_m: self.integrated_m,
                    velocity_m_per_s: u * v_move + n * target.velocity_m_per_s.dot(&n),
                }
            }
            Stage::Active => {
                let mut v = params.velocity(force_n);
                if let Some(b) = inputs.active_damping_along_ns_per_m.filter(|b| *b > 0.0) {
                    let f = force_n.norm();
                    let along = if f.is_nan() || f <= params.dead_band_n {
                        0.0
                    } else {
                        ((f - params.dead_band_n) / b * (force_n.dot(&u) / f))
                            .clamp(-params.v_max_m_per_s, params.v_max_m_per_s)
                    };
                    v = u * along + n * v.dot(&n);
                }
                self.integrated_m += v * dt_secs;
                Command { position_m: self.integrated_m, velocity_m_per_s: v }
            }
            Stage::Resistive => {
                let s = tip_m.dot(&u);
                let cross = target.position_m.dot(&n);
                self.integrated_m = u * s + n * cross;
                Command {
                    position_m: self.integrated_m,
                    velocity_m_per_s: u * tip_velocity_m_per_s.dot(&u) + n * target.velocity_m_per_s.dot(&n),
                }
            }
            Stage::ForceTraining => self.hybrid_step(inputs, dt_secs),
            Stage::Reach => self.reach_step(inputs, dt_secs),
        }
    }

    /// One tick of the reach: the trial's target, the robot's impedance along the reach
    /// under the handle force, the command set off by the force over the follow stiffness.
    fn reach_step(&mut self, inputs: &CommandInputs, dt_secs: f64) -> Command {
        let r = &inputs.reach;
        let u = inputs.movement_dir;
        let n = u.perp_ccw();
        let phase = r.phase(self.engaged_secs, inputs.reach_centre_m, u);
        self.engaged_secs += dt_secs;
        self.reach_target_m = phase.target_m;
        let (start, _) = r.ends(inputs.reach_centre_m, u);
        let admittance = self.reach.get_or_insert(ReachAdmittance {
            along_m: (self.integrated_m - start).dot(&u),
            ..ReachAdmittance::default()
        });
        // A non-finite force (a sensor fault the supervisor trips on) moves nothing.
        let force = if inputs.force_n.all_finite() { inputs.force_n.dot(&u) } else { 0.0 };
        let sense = if phase.outward { 1.0 } else { -1.0 };
        let progress = (inputs.tip_m - phase.origin_m).dot(&u) * sense;
        admittance.step(r, force, progress, dt_secs);
        let k_f = inputs.reach_follow_stiffness_n_per_m;
        let offset = if k_f > 0.0 { -force / k_f } else { 0.0 };
        let along = start.dot(&u) + admittance.along_m + offset;
        self.integrated_m = u * along + n * inputs.reach_centre_m.dot(&n);
        Command { position_m: self.integrated_m, velocity_m_per_s: u * admittance.velocity_m_per_s }
    }

    /// One tick of seed 001's law: α from the hand's error to the desired path, `F_d′` from
    /// `F_d` and the last tick's handle force, eq. 7 integrated into the command.
    fn hybrid_step(&mut self, inputs: &CommandInputs, dt_secs: f64) -> Command {
        let p = &inputs.hybrid;
        let desired = inputs.desired;
        let alpha = hybrid::alpha(inputs.tip_m - desired.position_m, p);
        let prev = self.last_force_n;
        let desired_force_n = inputs.desired_force_n * StageRamp::weight_at(self.engaged_secs, inputs.force_ramp_secs);
        self.engaged_secs += dt_secs;
        let reference = hybrid::modified_force_reference(desired_force_n, prev, p.force_threshold_n);
        let step = HybridInput {
            alpha,
            desired_m: desired.position_m,
            desired_m_per_s: desired.velocity_m_per_s,
            patient_prev_n: prev,
            reference_n: reference,
        };
        self.admittance.step(p, &step, dt_secs);
        // A non-finite force (a sensor fault the supervisor trips on) must not poison F_h′.
        self.last_force_n = if inputs.force_n.all_finite() { inputs.force_n } else { Vec2::zeros() };
        self.terms = HybridTerms { alpha, force_reference_n: reference, desired_force_n };
        // The law's r is the robot's end point (seed 001 has a stiff industrial arm). This arm
        // follows its command with a finite stiffness K_f: under the patient's force F_h the
        // hand sits F_h/K_f beyond the command (15 mm at 30 N and 2000 N/m). Setting the
        // command off by −F_h/K_f puts the hand where the law says.
        let offset = if inputs.follow_stiffness_n_per_m > 0.0 {
            self.last_force_n * (-1.0 / inputs.follow_stiffness_n_per_m)
        } else {
            Vec2::zeros()
        };
        self.integrated_m = self.admittance.position_m + offset;
        Command { position_m: self.integrated_m, velocity_m_per_s: self.admittance.velocity_m_per_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::VelocityLaw;

    const UNIT: CommandParams =
        CommandParams { v_max_m_per_s: 0.02, dead_band_n: 0.5, law: VelocityLaw::UnitVector, force_filter_hz: 1000.0 };

    #[test]
    fn unit_vector_law_with_dead_band() {
        assert_eq!(UNIT.velocity(Vec2::new(0.3, 0.3)), Vec2::zeros()); // |F| = 0.42 N < 0.5 N
        let v = UNIT.velocity(Vec2::new(3.0, 4.0)); // |F| = 5 N → 0.02 · (0.6, 0.8)
        assert!((v.x - 0.012).abs() < 1e-12 && (v.y - 0.016).abs() < 1e-12);
        assert_eq!(UNIT.velocity(Vec2::new(f64::NAN, 0.0)), Vec2::zeros());
    }

    #[test]
    fn proportional_law_is_capped() {
        let p = CommandParams { law: VelocityLaw::Proportional { virtual_damping_ns_per_m: 100.0 }, ..UNIT };
        // (1.5 − 0.5) N / 100 N·s/m = 0.01 m/s along x; a large force is capped at v_max.
        assert!((p.velocity(Vec2::new(1.5, 0.0)).x - 0.01).abs() < 1e-12);
        assert!((p.velocity(Vec2::new(50.0, 0.0)).x - 0.02).abs() < 1e-12);
    }

    #[test]
    fn adaptive_damping_is_the_active_stages_viscosity_along_the_path() {
        // Along y, B_r = 40 N·s/m; a push of (6, 8) N (10 N, 0.5 N dead band): along the path
        // (10 − 0.5)/40 · 0.8 = 0.19 m/s, capped at v_max 0.02; across it the unit-vector law's
        // 0.02 · 0.6 = 0.012 m/s. With v_max 1: 0.19 m/s exactly.
        let u = Vec2::new(0.0, 1.0);
        let inputs = CommandInputs {
            force_n: Vec2::new(6.0, 8.0),
            movement_dir: u,
            active_damping_along_ns_per_m: Some(40.0),
            ..CommandInputs::default()
        };
        let mut g = CommandGenerator::new(Stage::Active, Vec2::zeros());
        let c = g.update(&UNIT, &inputs, 0.001);
        assert!((c.velocity_m_per_s.y - 0.02).abs() < 1e-12 && (c.velocity_m_per_s.x - 0.012).abs() < 1e-12);
        let fast = CommandParams { v_max_m_per_s: 1.0, ..UNIT };
        let c = g.update(&fast, &inputs, 0.001);
        assert!((c.velocity_m_per_s.y - 0.19).abs() < 1e-12, "{c:?}");
        // Inside the dead band: nothing along the path.
        let small = CommandInputs { force_n: Vec2::new(0.0, 0.4), ..inputs };
        assert!(g.update(&fast, &small, 0.001).velocity_m_per_s.norm() < 1e-15);
    }

    #[test]
    fn active_assistive_moves_only_along_the_path() {
        let u = Vec2::new(0.0, 1.0);
        let mut g = CommandGenerator::new(Stage::ActiveAssistive, Vec2::new(0.35, 0.16));
        let target = TargetState { position_m: Vec2::new(0.35, 0.17), velocity_m_per_s: Vec2::zeros() };
        // A push of 5 N diagonally: the unit-vector velocity is 0.02·(0.6, 0.8); only its y part
        // (0.016 m/s) integrates, for 0.1 s → 1.6 mm. The cross part stays on the target.
        let mut c = Command::default();
        for _ in 0..100 {
            c = g.update(
                &UNIT,
                &CommandInputs { target, force_n: Vec2::new(3.0, 4.0), movement_dir: u, ..CommandInputs::default() },
                0.001,
            );
        }
        assert!((c.position_m.x - 0.35).abs() < 1e-12);
        assert!((c.position_m.y - 0.1616).abs() < 1e-9);
    }

    #[test]
    fn active_integrates_both_directions() {
        let mut g = CommandGenerator::new(Stage::Active, Vec2::zeros());
        let t = TargetState::default();
        let mut c = Command::default();
        for _ in 0..1000 {
            c = g.update(
                &UNIT,
                &CommandInputs {
                    target: t,
                    force_n: Vec2::new(-1.0, 0.0),
                    movement_dir: Vec2::new(0.0, 1.0),
                    ..CommandInputs::default()
                },
                0.001,
            );
        }
        assert!((c.position_m.x + 0.02).abs() < 1e-9 && c.position_m.y.abs() < 1e-12);
    }
}
