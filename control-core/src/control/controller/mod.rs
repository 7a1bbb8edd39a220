//! The stage controller: command creation, stage stiffness with bumpless changes, Cartesian
//! feedback and the pressure controller, stepped once per tick.
//!
//! `update` takes the measured joint angles and handle force and returns the six muscle
//! pressures together with every intermediate term (target, command, stiffness, feedback
//! force), so the GUI can plot them and tests can check them. It allocates nothing.

mod entry;
mod feedback;
mod settings;
mod stages;

use crate::config::CommandParams;
use crate::config::{FeedbackConfig, ForceTraining, Protocol, ResistiveLoad, RobotConfig};
use crate::control::approach::{Approach, ApproachChange};
use crate::control::command::{Command, CommandGenerator, CommandInputs};
use crate::control::filter::LowPass;
use crate::control::hybrid::HybridTerms;
use crate::control::pressure::{PressureCommand, PressureController};
use crate::model::impedance::perturbation::PerturbationPlan;
use crate::model::kinematics::{ArmGeometry, ArmPose, ElbowBranch, JointAngles};
use crate::model::math::{Mat2, Mat2Ext, Vec2};
use crate::model::stage::{Stage, StageRamp, StageStiffnessTable};
use crate::model::trajectory::{TargetState, Trajectory};

/// Measurements handed to the controller each tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlInput {
    /// Time of the measurement, s.
    pub t_secs: f64,
    /// Measured joint angles (encoders).
    pub joints: JointAngles,
    /// Measured handle force (the patient's force on the robot), N.
    pub force_n: Vec2,
}

/// Everything the controller computed in one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    /// The stage being moved to (or held).
    pub stage: Stage,
    /// Blend weight of the current stage change, 1 when none is in progress.
    pub stage_blend: f64,
    /// Target.
    pub target: TargetState,
    /// Command `x_cmd`, `ẋ_cmd`.
    pub command: Command,
    /// Measured tip position, m.
    pub tip_m: Vec2,
    /// Filtered tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// Control stiffness, N/m.
    pub control_stiffness_n_per_m: Mat2,
    /// Control damping, N·s/m.
    pub control_damping_ns_per_m: Mat2,
    /// Load of the resistive stage, N.
    pub resistive_force_n: Vec2,
    /// Total Cartesian feedback force, N.
    pub feedback_force_n: Vec2,
    /// Pressure controller output.
    pub pressure: PressureCommand,
    /// False when the command lay outside the reachable workspace (no feed-forward then).
    pub command_reachable: bool,
    /// Force training: α per axis, `F_d′` and `F_d` of the hybrid law (zeros in the other
    /// stages; during a change into or out of force training, the law still running).
    pub hybrid: HybridTerms,
    /// The approach under way, if one is: the command moves to the stage's path while the
    /// stage's clock holds.
    pub approach: Option<Approach>,
}

/// Cut-off of the smoothing of the command velocity before the damping, Hz.
const COMMAND_VELOCITY_FILTER_HZ: f64 = 10.0;

/// Largest command move per tick solved by a Newton step rather than the closed-form
/// inverse kinematics, m.
const NEWTON_MAX_STEP_M: f64 = 5e-4;

/// The per-stage terms of the feedback, blended linearly during a stage change.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct StageTerms {
    movement_n_per_m: f64,
    cross_n_per_m: f64,
    /// Weight of the resistive load.
    load: f64,
}

impl StageTerms {
    fn lerp(self, other: Self, w: f64) -> Self {
        let l = |a: f64, b: f64| a * (1.0 - w) + b * w;
        Self {
            movement_n_per_m: l(self.movement_n_per_m, other.movement_n_per_m),
            cross_n_per_m: l(self.cross_n_per_m, other.cross_n_per_m),
            load: l(self.load, other.load),
        }
    }
}

/// A stage change in progress: the generator of the stage being left keeps running.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Transition {
    /// Command creation of the stage being left, carrying on with its own law.
    from: CommandGenerator,
    /// Added to `from`'s command so that, at the change, it equals the command of the
    /// moment (which is a blend when the change began during a ramp); fades out with the ramp.
    offset: Option<Command>,
    /// Stage terms of the moment the change began (a blend, if it began during a ramp).
    from_terms: StageTerms,
    ramp: StageRamp,
}

/// The controller.
// Four flags: pause, and the approach's three (on, a check due, the first tick); each is read
// on its own, none is a state another implies.
#[allow(clippy::struct_excessive_bools)]
#[derive(Clone, Debug)]
pub struct Controller {
    arm: ArmGeometry,
    elbow: ElbowBranch,
    singularity_margin: f64,
    feedback: FeedbackConfig,
    pressure: PressureController,
    trajectory: Trajectory,
    stage_stiffness: StageStiffnessTable,
    command_params: CommandParams,
    mech_stiffness_n_per_m: f64,
    ramp_secs: f64,
    resistive: ResistiveLoad,
    force_training: ForceTraining,
    /// The supervisor's force limit: the desired force of force training stays under its cap.
    force_limit_n: f64,
    /// The impedance assessment's pulses, added to the line target while set.
    perturbation: Option<PerturbationPlan>,
    /// The reach stage's settings.
    reach: crate::config::Reach,
    /// Adaptive damping in the active and resistive stages.
    adaptive: crate::config::AdaptiveDamping,
    /// What it gives this tick: the robot viscosity along the path in the active stage and in
    /// the resistive one, N·s/m.
    adaptive_ns_per_m: Option<(f64, f64)>,
    current: CommandGenerator,
    transition: Option<Transition>,
    last_tip_m: Option<Vec2>,
    /// Tip velocity from the tip's differences, filtered at the feedback's cut-off, m/s.
    tip_velocity_m_per_s: LowPass<Vec2>,
    last_command: Command,
    /// Command velocity after the smoothing filter, m/s.
    command_velocity_m_per_s: LowPass<Vec2>,
    /// Tip velocity smoothed for the resistive load, m/s.
    load_velocity_m_per_s: LowPass<Vec2>,
    output: ControlOutput,
    last_terms: StageTerms,
    /// Handle force filtered at the command parameters' cut-off, N.
    filtered_force_n: LowPass<Vec2>,
    movement_dir: Vec2,
    /// Posture of the last command, the start of the next tick's Newton step.
    last_q_cmd: Option<JointAngles>,
    /// Rotation from (movement, cross) coordinates to the robot frame.
    path_frame: Mat2,
    /// Paused: the target's clock stops and the command holds still.
    held: bool,
    /// Time spent paused, s: the target runs on `t − paused_secs`.
    paused_secs: f64,
    /// Whether a change puts the target away from the command: an approach brings it there
    /// (`Protocol::no_approach`: off, the simulator only).
    approach_enabled: bool,
    /// The approach's speed limit, m/s.
    approach_speed_m_per_s: f64,
    /// The approach under way.
    approach: Option<Approach>,
    /// The next tick checks whether the stage's target is away from the command (set by a
    /// change of stage or path, a restart and the session's start).
    approach_check: bool,
    /// No tick has run yet: the first one starts from where the hand is.
    first_tick: bool,
    /// Approaches started and ended since the caller last took them (an end and a new start at
    /// most between two takes).
    approach_changes: [Option<ApproachChange>; 2],
    /// Time of the last step, s.
    last_t_secs: f64,
    /// The stage terms an approach blends from, and its ramp.
    approach_terms: (StageTerms, StageRamp),
    /// Where the command was from the hand when the approach began, along and across the
    /// path, m: the force this gap made fades out over the ramp (see `approach_step`).
    approach_gap_m: Vec2,
}

impl Controller {
    /// A controller for `robot` running `protocol`, starting in `stage` with the command on
    /// the target at t = 0.
    #[must_use]
    pub fn new(robot: &RobotConfig, protocol: &Protocol, stage: Stage) -> Self {
        let start = protocol.trajectory.at(0.0).position_m;
        let mut c = Self {
            arm: robot.arm,
            elbow: robot.elbow,
            singularity_margin: robot.singularity_margin,
            feedback: robot.feedback,
            pressure: PressureController::new(robot),
            trajectory: protocol.trajectory,
            stage_stiffness: protocol.stage_stiffness,
            command_params: protocol.command,
            mech_stiffness_n_per_m: protocol.mech_stiffness_n_per_m,
            ramp_secs: protocol.stage_ramp_secs,
            resistive: protocol.resistive,
            force_training: protocol.force_training,
            force_limit_n: robot.safety.force_limit_n,
            perturbation: None,
            reach: protocol.reach,
            adaptive: protocol.adaptive_damping,
            adaptive_ns_per_m: None,
            current: CommandGenerator::new(stage, start),
            transition: None,
            last_tip_m: None,
            tip_velocity_m_per_s: LowPass::new(robot.feedback.velocity_filter_hz, Vec2::zeros()),
            last_command: Command { position_m: start, velocity_m_per_s: Vec2::zeros() },
            command_velocity_m_per_s: LowPass::new(COMMAND_VELOCITY_FILTER_HZ, Vec2::zeros()),
            load_velocity_m_per_s: LowPass::new(COMMAND_VELOCITY_FILTER_HZ, Vec2::zeros()),
            // The stage from the start: a tick before the first frame records it too.
            output: ControlOutput { stage, stage_blend: 1.0, ..ControlOutput::default() },
            last_terms: StageTerms::default(),
            filtered_force_n: LowPass::new(protocol.command.force_filter_hz, Vec2::zeros()),
            movement_dir: protocol.trajectory.movement_dir(),
            last_q_cmd: None,
            path_frame: Mat2::rotation(protocol.trajectory.direction_rad),
            held: false,
            paused_secs: 0.0,
            approach_enabled: !protocol.no_approach,
            approach_speed_m_per_s: protocol.approach_speed_m_per_s,
            approach: None,
            approach_check: true,
            first_tick: true,
            approach_changes: [None; 2],
            last_t_secs: 0.0,
            approach_terms: (StageTerms::default(), StageRamp::finished()),
            approach_gap_m: Vec2::zeros(),
        };
        c.last_terms = c.stage_terms(stage);
        c
    }

    /// The stage held or being moved to.
    #[must_use]
    pub const fn stage(&self) -> Stage {
        self.current.stage()
    }

    /// One control step.
    pub fn update(&mut self, input: &ControlInput, dt_secs: f64) -> ControlOutput {
        let pose = self.arm.pose(input.joints);
        self.step_with_pose(input, &pose, dt_secs);
        self.output
    }

    /// The output of the last step.
    #[must_use]
    pub const fn output(&self) -> &ControlOutput {
        &self.output
    }

    /// The arm geometry the controller works with.
    #[must_use]
    pub const fn arm(&self) -> &ArmGeometry {
        &self.arm
    }

    /// One control step with the pose of `input.joints` already computed; the result is in
    /// [`Controller::output`].
    pub fn step_with_pose(&mut self, input: &ControlInput, pose: &ArmPose, dt_secs: f64) {
        let tip = pose.tip_m;
        let vel = self.tip_velocity(tip, dt_secs);
        let u = self.movement_dir;
        self.hold_clock(input.t_secs, dt_secs);
        let path_t = input.t_secs - self.paused_secs;
        let line_target = self.line_target(path_t);
        let ft = self.force_training;
        let (desired, desired_force_n) = if self.hybrid_generator().is_some() {
            (ft.path.at(path_t), ft.desired_force.at(path_t, ft.path.omega_rad_per_s))
        } else {
            (TargetState::default(), Vec2::zeros())
        };
        self.adaptive_ns_per_m = self.adaptive_damping_now(tip, &line_target);
        let force = self.filtered_force_n.update(input.force_n, dt_secs);
        let cmd_in = CommandInputs {
            target: line_target,
            force_n: force,
            tip_m: tip,
            tip_velocity_m_per_s: vel,
            movement_dir: u,
            desired,
            desired_force_n,
            hybrid: ft.hybrid,
            force_ramp_secs: self.ramp_secs,
            follow_stiffness_n_per_m: self.force_training_follow_stiffness_n_per_m(),
            reach: self.reach,
            reach_centre_m: self.trajectory.centre_m,
            reach_follow_stiffness_n_per_m: self.stage_stiffness.reach.movement_n_per_m + self.mech_stiffness_n_per_m,
            active_damping_along_ns_per_m: self.adaptive_ns_per_m.map(|(active, _)| active),
        };
        if self.approach_check && !self.held {
            self.approach_check = false;
            self.check_approach(input.t_secs, tip, &line_target, &desired);
        }
        self.first_tick = false;
        let (command, terms, blend) = self.tick_command(input.t_secs, &cmd_in, dt_secs);
        self.last_command = command;
        self.last_terms = terms;
        let target = self.shown_target(line_target, desired);
        let fb = self.feedback_terms(&terms, &command, tip, vel, dt_secs);
        let (pressure, command_reachable) = self.pressures(input.joints, pose, command.position_m, fb.feedback_force_n);
        let hybrid = self.hybrid_generator().map(CommandGenerator::hybrid_terms).unwrap_or_default();
        self.output = ControlOutput {
            stage: self.current.stage(),
            stage_blend: blend,
            target,
            command,
            tip_m: tip,
            tip_velocity_m_per_s: vel,
            control_stiffness_n_per_m: fb.control_stiffness_n_per_m,
            control_damping_ns_per_m: fb.control_damping_ns_per_m,
            resistive_force_n: fb.resistive_force_n,
            feedback_force_n: fb.feedback_force_n,
            pressure,
            command_reachable,
            hybrid,
            approach: self.approach,
        };
    }

    /// The stiffness the arm follows force training's command with: the stage's mean and the
    /// muscles' own, N/m.
    #[inline]
    fn force_training_follow_stiffness_n_per_m(&self) -> f64 {
        let k = self.stage_stiffness.force_training;
        0.5 * (k.movement_n_per_m + k.cross_n_per_m) + self.mech_stiffness_n_per_m
    }

    /// Paused, or on an approach: the stage's clock holds, by exactly the time since the last
    /// step, which over a link is not always the step the controller takes (a gap within 0.1 %
    /// of the period is stepped as the period; the target crept by the difference).
    #[inline]
    fn hold_clock(&mut self, t_secs: f64, dt_secs: f64) {
        if self.held || self.approach.is_some() {
            let since = t_secs - self.last_t_secs;
            self.paused_secs += if !self.first_tick && since.is_finite() && since > 0.0 { since } else { dt_secs };
        }
        self.last_t_secs = t_secs;
    }

    /// The target on the stage's line at path time `path_t_secs`, with an assessment's
    /// perturbation added.
    #[inline]
    fn line_target(&self, path_t_secs: f64) -> TargetState {
        let mut line_target = self.trajectory.at_along(path_t_secs, self.movement_dir);
        if let Some(p) = &self.perturbation {
            let (dx, dv) = p.offset(path_t_secs);
            line_target.position_m += dx;
            line_target.velocity_m_per_s += dv;
        }
        line_target
    }

    /// Adaptive damping: ζ (graded over the target's half-cycle under way), eq. 4's `B_r` for
    /// the active and the resistive stage, N·s/m.
    #[inline]
    fn adaptive_damping_now(&self, tip_m: Vec2, line_target: &TargetState) -> Option<(f64, f64)> {
        let u = self.movement_dir;
        self.adaptive.law.map(|law| {
            let a = self.trajectory.amplitude_m;
            let sense = if line_target.velocity_m_per_s.dot(&u) >= 0.0 { 1.0 } else { -1.0 };
            let from = self.trajectory.centre_m - u * (sense * a);
            let zeta = law.zeta((tip_m - from).dot(&u) * sense, 2.0 * a);
            let ad = &self.adaptive;
            (ad.robot_damping_ns_per_m(zeta, 0.0), ad.robot_damping_ns_per_m(zeta, self.resistive.elastic_n_per_m))
        })
    }

    /// This tick's command, stage terms and blend: held where it is while paused (a stage ramp
    /// and an approach wait too), the approach's, or the stage's.
    #[inline]
    fn tick_command(&mut self, t_secs: f64, cmd_in: &CommandInputs, dt_secs: f64) -> (Command, StageTerms, f64) {
        if self.held {
            let hold = Command { position_m: self.last_command.position_m, velocity_m_per_s: Vec2::zeros() };
            (hold, self.last_terms, self.output.stage_blend)
        } else if let Some(a) = self.approach {
            self.approach_step(t_secs, a, (cmd_in.tip_m, cmd_in.tip_velocity_m_per_s), dt_secs)
        } else {
            let params = self.command_params;
            self.next_command(&params, cmd_in, dt_secs)
        }
    }

    /// The muscle pressures for the feedback force, with the equilibrium feed-forward that
    /// centres the muscles' own spring on the command (an unreachable command keeps the last
    /// reachable equilibrium: no torque step), and whether the command was reachable.
    #[inline]
    fn pressures(
        &mut self,
        joints: JointAngles,
        pose: &ArmPose,
        equilibrium_m: Vec2,
        feedback_force_n: Vec2,
    ) -> (PressureCommand, bool) {
        let near = self.last_q_cmd.unwrap_or(joints);
        let q_cmd =
            self.arm.inverse_near(equilibrium_m, near, NEWTON_MAX_STEP_M, self.elbow, self.singularity_margin).ok();
        let command_reachable = q_cmd.is_some();
        let q_cmd = q_cmd.or(self.last_q_cmd);
        self.last_q_cmd = q_cmd;
        let k_mech = self.mech_stiffness_n_per_m;
        let pressure =
            self.pressure.update_with_jacobian(Mat2::diag(k_mech, k_mech), pose.jacobian, q_cmd, feedback_force_n);
        (pressure, command_reachable)
    }

    /// The generator running the hybrid law, if one is: force training held or being moved
    /// to, else the one being left during a change out of it.
    fn hybrid_generator(&self) -> Option<&CommandGenerator> {
        let from = self.transition.as_ref().map(|t| &t.from);
        std::iter::once(&self.current).chain(from).find(|g| g.stage() == Stage::ForceTraining)
    }
}

/// The Cartesian feedback of one tick.
#[derive(Clone, Copy, Debug)]
struct FeedbackTerms {
    control_stiffness_n_per_m: Mat2,
    control_damping_ns_per_m: Mat2,
    resistive_force_n: Vec2,
    feedback_force_n: Vec2,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(stage: Stage) -> (RobotConfig, Controller, JointAngles) {
        let robot = RobotConfig::simulator_default();
        // The feedback law alone: a hand placed off the target is not approached first.
        let protocol = Protocol { no_approach: true, ..Protocol::seed000() };
        let c = Controller::new(&robot, &protocol, stage);
        let q = robot.arm.inverse(protocol.trajectory.at(0.0).position_m, robot.elbow, 0.1).expect("reachable");
        (robot, c, q)
    }

    #[test]
    fn passive_pulls_toward_the_target() {
        let (robot, mut c, q) = setup(Stage::Passive);
        // Tip held 10 mm short of the target in x: the feedback pushes +x with 400 N/m · 0.01 m.
        let tip = robot.arm.forward(q) - Vec2::new(0.01, 0.0);
        let q_off = robot.arm.inverse(tip, robot.elbow, 0.1).expect("reachable");
        let mut out = ControlOutput::default();
        for i in 0..3 {
            out = c.update(&ControlInput { t_secs: 0.0, joints: q_off, force_n: Vec2::zeros() }, 0.001);
            let _ = i;
        }
        assert!((out.feedback_force_n.x - 4.0).abs() < 0.05, "{:?}", out.feedback_force_n);
        assert!(out.pressure.pressures_pa.iter().all(|p| p.is_finite()));
    }

    #[test]
    fn stage_change_ramps_stiffness() {
        let (_, mut c, q) = setup(Stage::Passive);
        let input = ControlInput { t_secs: 0.0, joints: q, force_n: Vec2::zeros() };
        c.update(&input, 0.001);
        c.set_stage(Stage::Active);
        let mut last = c.update(&input, 0.001).control_stiffness_n_per_m.m11;
        assert!(last > 399.0, "starts at passive stiffness, got {last}");
        for _ in 0..1100 {
            let k = c.update(&input, 0.001).control_stiffness_n_per_m.m11;
            assert!(k <= last + 1e-9 && last - k < 1.0, "no step: {last} → {k}");
            last = k;
        }
        // Along x lies the cross direction of the seed-000 path.
        assert!((last - Protocol::seed000().stage_stiffness.active.cross_n_per_m).abs() < 1e-9);
    }
}
