//! The stage controller: command creation, stage stiffness with bumpless changes, Cartesian
//! feedback and the pressure controller, stepped once per tick.
//!
//! `update` takes the measured joint angles and handle force and returns the six muscle
//! pressures together with every intermediate term (target, command, stiffness, feedback
//! force), so the GUI can plot them and tests can check them. It allocates nothing.

use crate::config::CommandParams;
use crate::config::{FeedbackConfig, ForceTraining, Protocol, ResistiveLoad, RobotConfig};
use crate::control::approach::{Approach, ApproachChange};
use crate::control::command::{Command, CommandGenerator, CommandInputs};
use crate::control::filter::LowPass;
use crate::control::hybrid::HybridTerms;
use crate::control::pressure::{PressureCommand, PressureController};
use crate::model::impedance::perturbation::PerturbationPlan;
use crate::model::kinematics::{ArmGeometry, ArmPose, ElbowBranch, JointAngles};
use crate::model::math::{Mat2, Mat2Ext, Vec2, Vec2Ext};
use crate::model::stage::{DirectionalStiffness, Stage, StageRamp, StageStiffnessTable};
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

    /// Starts a bumpless change to `stage`: both the new command and the stiffness ramp in
    /// over the protocol's ramp time; the new command starts where the old one is.
    ///
    /// A change during a ramp starts a new ramp from where the blend is: the command and the
    /// stage terms of the last tick. Asking again for the stage being moved to changes nothing.
    pub fn set_stage(&mut self, stage: Stage) {
        if stage == self.current.stage() {
            return;
        }
        let from = self.current;
        self.current = CommandGenerator::new(stage, self.last_command.position_m);
        self.transition = Some(Transition {
            from,
            offset: None,
            from_terms: self.last_terms,
            ramp: StageRamp::start(self.ramp_secs),
        });
        self.approach_check = true;
    }

    /// Restarts the control after a safety trip, bumplessly from the arm's present tip
    /// `tip_m` (with `force_n` on the handle): the stage's command starts there and joins the
    /// stage's own course over the ramp time (in passive, the target shifted by the distance
    /// to it, the shift fading out), the control stiffness and the resistive load ramp in from
    /// zero (the compliant safe state) over the same time, and the filters forget the motion
    /// they did not see while tripped — a stale last tip would read as a velocity spike and the
    /// damping would turn it into a force spike.
    pub fn restart_from(&mut self, tip_m: Vec2, force_n: Vec2) {
        let stage = self.current.stage();
        self.current = CommandGenerator::new(stage, tip_m);
        self.last_command = Command { position_m: tip_m, velocity_m_per_s: Vec2::zeros() };
        self.transition = Some(Transition {
            from: CommandGenerator::new(stage, tip_m),
            offset: None,
            from_terms: StageTerms::default(),
            ramp: StageRamp::start(self.ramp_secs),
        });
        self.last_terms = StageTerms::default();
        self.last_tip_m = None;
        self.tip_velocity_m_per_s.reset(Vec2::zeros());
        self.command_velocity_m_per_s.reset(Vec2::zeros());
        self.load_velocity_m_per_s.reset(Vec2::zeros());
        self.filtered_force_n.reset(if force_n.x.is_finite() && force_n.y.is_finite() {
            force_n
        } else {
            Vec2::zeros()
        });
        self.last_q_cmd = None;
        // The trip cut any approach short; from the arm's tip, the stage's path is approached
        // anew (the stiffness ramps in from zero over it).
        if let Some(a) = self.approach.take() {
            self.push_approach_change(ApproachChange::Ended {
                t_secs: self.last_t_secs,
                approach: a,
                completed: false,
            });
        }
        self.approach_check = true;
    }

    /// Sets the mechanical stiffness (open-loop co-contraction), N/m.
    pub const fn set_mech_stiffness(&mut self, n_per_m: f64) {
        self.mech_stiffness_n_per_m = n_per_m;
    }

    /// Sets one stage's control stiffness.
    pub const fn set_stage_stiffness(&mut self, stage: Stage, s: DirectionalStiffness) {
        *self.stage_stiffness.get_mut(stage) = s;
    }

    /// Sets command creation parameters (`v_max`, dead band, law, force filter).
    pub const fn set_command_params(&mut self, p: CommandParams) {
        self.command_params = p;
        self.filtered_force_n.set_cutoff_hz(p.force_filter_hz);
    }

    /// Sets the force-training stage's path, desired force and hybrid law. A desired force
    /// above the cap (2/3 of the supervisor's force limit) or an invalid value is refused and
    /// nothing changes.
    ///
    /// # Errors
    /// Why it was refused.
    pub fn set_force_training(&mut self, ft: ForceTraining) -> Result<(), String> {
        ft.check(self.force_limit_n)?;
        self.force_training = ft;
        // A moved circle is approached like a change of stage.
        if self.current.stage() == Stage::ForceTraining {
            self.approach_check = true;
        }
        Ok(())
    }

    /// Adds the impedance assessment's pulses to the target (`None`: none). Meant for a held
    /// posture (a path of zero amplitude) in the passive stage, whose command is the target:
    /// the robot then moves the hand out and back in eight directions with its stiffness.
    pub const fn set_perturbation(&mut self, plan: Option<PerturbationPlan>) {
        self.perturbation = plan;
    }

    /// Sets adaptive damping (live: its viscosity follows from the next tick).
    ///
    /// # Errors
    /// A law whose smallest ζ needs a negative robot damping (refused, the old one kept).
    pub fn set_adaptive_damping(&mut self, a: crate::config::AdaptiveDamping) -> Result<(), String> {
        a.check_feasible(0.0)?;
        self.adaptive = a;
        Ok(())
    }

    /// Adaptive damping as set.
    #[must_use]
    pub const fn adaptive_damping(&self) -> &crate::config::AdaptiveDamping {
        &self.adaptive
    }

    /// Adaptive damping's robot viscosity along the path in the last tick, active and
    /// resistive, N·s/m (`None`: off).
    #[must_use]
    pub const fn adaptive_damping_ns_per_m(&self) -> Option<(f64, f64)> {
        self.adaptive_ns_per_m
    }

    /// The force-training settings in force.
    #[must_use]
    pub const fn force_training(&self) -> &ForceTraining {
        &self.force_training
    }

    /// Pauses (`true`) or resumes the exercise: while paused the target stops where it is and
    /// the command holds still (with the stage's stiffness); on resume both carry on from there.
    pub const fn set_paused(&mut self, paused: bool) {
        self.held = paused;
    }

    /// Whether the exercise is paused.
    #[must_use]
    pub const fn paused(&self) -> bool {
        self.held
    }

    /// The mechanical stiffness in force, N/m.
    #[must_use]
    pub const fn mech_stiffness_n_per_m(&self) -> f64 {
        self.mech_stiffness_n_per_m
    }

    /// The stage stiffness table in force.
    #[must_use]
    pub const fn stage_stiffness(&self) -> &StageStiffnessTable {
        &self.stage_stiffness
    }

    /// The command creation parameters in force.
    #[must_use]
    pub const fn command_params(&self) -> &CommandParams {
        &self.command_params
    }

    /// The target trajectory.
    #[must_use]
    pub const fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// What a stage asks of the feedback: its stiffness along and across the path and the
    /// weight of the resistive load.
    fn stage_terms(&self, stage: Stage) -> StageTerms {
        let k = self.stage_stiffness.get(stage);
        let load = if stage == Stage::Resistive { 1.0 } else { 0.0 };
        StageTerms { movement_n_per_m: k.movement_n_per_m, cross_n_per_m: k.cross_n_per_m, load }
    }

    /// The command, stage terms and blend of this tick when not paused: the stage's command
    /// generator, blended with the previous stage's during a ramp.
    fn next_command(
        &mut self,
        params: &CommandParams,
        cmd_in: &CommandInputs,
        dt_secs: f64,
    ) -> (Command, StageTerms, f64) {
        let new_cmd = self.current.update(params, cmd_in, dt_secs);
        let new_terms = self.stage_terms(self.current.stage());
        let (command, terms, blend) = match self.transition {
            None => (new_cmd, new_terms, 1.0),
            Some(mut tr) => {
                let w = tr.ramp.advance(dt_secs);
                // Leaving force training, its desired force fades out with the ramp.
                let from_in = CommandInputs { desired_force_n: cmd_in.desired_force_n * (1.0 - w), ..*cmd_in };
                let old_cmd = tr.from.update(params, &from_in, dt_secs);
                let last = self.last_command;
                let offset = *tr.offset.get_or_insert(Command {
                    position_m: last.position_m - old_cmd.position_m,
                    velocity_m_per_s: last.velocity_m_per_s - old_cmd.velocity_m_per_s,
                });
                let old_terms = tr.from_terms;
                self.transition = Some(tr);
                let cmd = Command {
                    position_m: (old_cmd.position_m + offset.position_m) * (1.0 - w) + new_cmd.position_m * w,
                    velocity_m_per_s: (old_cmd.velocity_m_per_s + offset.velocity_m_per_s) * (1.0 - w)
                        + new_cmd.velocity_m_per_s * w,
                };
                (cmd, old_terms.lerp(new_terms, w), w)
            }
        };
        if self.transition.is_some_and(|t| t.ramp.is_done()) {
            self.transition = None;
            // The finished stage now owns the command: carry on from the blended value.
            self.current.settle_at(command.position_m);
        }
        (command, terms, blend)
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
        // Paused, or on an approach: the stage's clock holds.
        if self.held || self.approach.is_some() {
            // The clock holds exactly: the time since the last step, which over a link is not
            // always the step the controller takes (a gap within 0.1 % of the period is
            // stepped as the period; the target crept by the difference).
            let since = input.t_secs - self.last_t_secs;
            self.paused_secs += if !self.first_tick && since.is_finite() && since > 0.0 { since } else { dt_secs };
        }
        self.last_t_secs = input.t_secs;
        let path_t = input.t_secs - self.paused_secs;
        let mut line_target = self.trajectory.at_along(path_t, u);
        if let Some(p) = &self.perturbation {
            let (dx, dv) = p.offset(path_t);
            line_target.position_m += dx;
            line_target.velocity_m_per_s += dv;
        }
        let params = self.command_params;
        let ft = self.force_training;
        let (desired, desired_force_n) = if self.hybrid_generator().is_some() {
            (ft.path.at(path_t), ft.desired_force.at(path_t, ft.path.omega_rad_per_s))
        } else {
            (TargetState::default(), Vec2::zeros())
        };

        // Adaptive damping: ζ (graded over the target's half-cycle under way), eq. 4's B_r.
        self.adaptive_ns_per_m = self.adaptive.law.map(|law| {
            let a = self.trajectory.amplitude_m;
            let sense = if line_target.velocity_m_per_s.dot(&u) >= 0.0 { 1.0 } else { -1.0 };
            let from = self.trajectory.centre_m - u * (sense * a);
            let zeta = law.zeta((tip - from).dot(&u) * sense, 2.0 * a);
            let ad = &self.adaptive;
            (ad.robot_damping_ns_per_m(zeta, 0.0), ad.robot_damping_ns_per_m(zeta, self.resistive.elastic_n_per_m))
        });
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
            follow_stiffness_n_per_m: {
                let k = self.stage_stiffness.force_training;
                0.5 * (k.movement_n_per_m + k.cross_n_per_m) + self.mech_stiffness_n_per_m
            },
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
        let (command, terms, blend) = if self.held {
            // Paused: hold the command where it is; a stage ramp (and an approach) waits too.
            let hold = Command { position_m: self.last_command.position_m, velocity_m_per_s: Vec2::zeros() };
            (hold, self.last_terms, self.output.stage_blend)
        } else if let Some(a) = self.approach {
            self.approach_step(input.t_secs, a, (tip, vel), dt_secs)
        } else {
            self.next_command(&params, &cmd_in, dt_secs)
        };
        self.last_command = command;
        self.last_terms = terms;
        let target = self.shown_target(line_target, desired);
        let fb = self.feedback_terms(&terms, &command, tip, vel, dt_secs);

        // The equilibrium feed-forward centres the muscles' own spring on the command.
        let equilibrium_m = command.position_m;
        let near = self.last_q_cmd.unwrap_or(input.joints);
        let q_cmd =
            self.arm.inverse_near(equilibrium_m, near, NEWTON_MAX_STEP_M, self.elbow, self.singularity_margin).ok();
        let command_reachable = q_cmd.is_some();
        // An unreachable command keeps the last reachable equilibrium (no torque step).
        let q_cmd = q_cmd.or(self.last_q_cmd);
        self.last_q_cmd = q_cmd;
        let k_mech = self.mech_stiffness_n_per_m;
        let pressure =
            self.pressure.update_with_jacobian(Mat2::diag(k_mech, k_mech), pose.jacobian, q_cmd, fb.feedback_force_n);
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

    /// The target shown and recorded: the path of the stage held or being moved to.
    fn shown_target(&self, line_target: TargetState, desired: TargetState) -> TargetState {
        match self.current.stage() {
            Stage::ForceTraining => desired,
            // The reach's start, waiting while the approach brings the hand there (and in the
            // tick it ends, before the reach's first).
            Stage::Reach => match self.current.reach_state() {
                Some((position_m, _)) if self.approach.is_none() => {
                    TargetState { position_m, velocity_m_per_s: Vec2::zeros() }
                }
                _ if self.approach_enabled => {
                    TargetState { position_m: self.reach_start_m(), velocity_m_per_s: Vec2::zeros() }
                }
                _ => line_target,
            },
            _ => line_target,
        }
    }

    /// Where the stage's own course starts from the command `command_m`: its target in
    /// passive and force training, the target's line across the path (the command's own place
    /// along it) in active-assistive and resistive, the command itself in active, the reach's
    /// start in reach.
    fn entry_point(&self, stage: Stage, command_m: Vec2, line_target: &TargetState, desired: &TargetState) -> Vec2 {
        let u = self.movement_dir;
        let n = u.perp_ccw();
        match stage {
            Stage::Passive => line_target.position_m,
            Stage::ActiveAssistive | Stage::Resistive => u * command_m.dot(&u) + n * line_target.position_m.dot(&n),
            Stage::Active => command_m,
            Stage::ForceTraining => desired.position_m,
            Stage::Reach => self.reach_start_m(),
        }
    }

    /// The reach's start.
    fn reach_start_m(&self) -> Vec2 {
        self.reach.ends(self.trajectory.centre_m, self.movement_dir).0
    }

    /// After a change: when the stage's course starts away from the command (or, on the first
    /// tick, from the hand), an approach takes the command there; one under way is replaced by
    /// one from where it is now.
    fn check_approach(&mut self, t_secs: f64, tip_m: Vec2, line_target: &TargetState, desired: &TargetState) {
        if !self.approach_enabled {
            return;
        }
        let stage = self.current.stage();
        // From the hand: where the command was (a stage's own law may hold it well away from
        // the hand: the patient's push in force training, a low stiffness along the path) is
        // kept as a force that fades out over the ramp.
        let from_m = tip_m;
        let to_m = self.entry_point(stage, from_m, line_target, desired);
        let under_way = self.approach.take();
        if let Some(a) = under_way {
            self.push_approach_change(ApproachChange::Ended { t_secs, approach: a, completed: false });
        }
        if under_way.is_none() && (to_m - from_m).norm() <= crate::control::approach::APPROACH_MIN_DISTANCE_M {
            return;
        }
        if self.first_tick {
            // The session starts here: the command starts at the hand, with the stage's
            // stiffness (there is no stage to blend from).
            self.last_command = Command { position_m: from_m, velocity_m_per_s: Vec2::zeros() };
            self.last_terms = self.stage_terms(stage);
            self.command_velocity_m_per_s.reset(Vec2::zeros());
        }
        let approach = Approach::plan(stage, from_m, to_m, self.approach_speed_m_per_s, self.ramp_secs);
        self.approach_terms = (self.last_terms, StageRamp::start(self.ramp_secs));
        let gap = self.last_command.position_m - tip_m;
        let u = self.movement_dir;
        self.approach_gap_m = Vec2::new(gap.dot(&u), gap.dot(&u.perp_ccw()));
        // The approach owns the command now: the stage left no longer blends in.
        self.transition = None;
        self.approach = Some(approach);
        self.push_approach_change(ApproachChange::Started { t_secs, approach });
    }

    /// One tick of the approach: the command on its minimum-jerk path, the stage terms
    /// blending in over the ramp; at its end the stage's own course starts there.
    fn approach_step(
        &mut self,
        t_secs: f64,
        mut a: Approach,
        (tip_m, tip_velocity_m_per_s): (Vec2, Vec2),
        dt_secs: f64,
    ) -> (Command, StageTerms, f64) {
        a.advance(dt_secs);
        let (mut position_m, mut velocity_m_per_s) = a.state();
        let u = self.movement_dir;
        let n = u.perp_ccw();
        if self.current.stage() == Stage::Resistive {
            // Resistive's law: the command follows the hand along the path (the load is the
            // therapist's resistance alone); only across it is the path approached.
            position_m = u * tip_m.dot(&u) + n * position_m.dot(&n);
            velocity_m_per_s = u * tip_velocity_m_per_s.dot(&u) + n * velocity_m_per_s.dot(&n);
        }
        let (from_terms, mut ramp) = self.approach_terms;
        let w = ramp.advance(dt_secs);
        self.approach_terms.1 = ramp;
        let terms = from_terms.lerp(self.stage_terms(self.current.stage()), w);
        // The force the command's gap from the hand made when the approach began,
        // (k_old + k_mech)·gap along and across the path, fades out with the ramp: the command
        // is set off from the approach's path by that force over the stiffness of the moment.
        let k_mech = self.mech_stiffness_n_per_m;
        let along = |k_old: f64, k_now: f64, gap: f64| {
            let (old, now) = (k_old + k_mech, k_now + k_mech);
            if now > 1e-9 { gap * (old / now) * (1.0 - w) } else { gap * (1.0 - w) }
        };
        let gap = self.approach_gap_m;
        let off_move = along(from_terms.movement_n_per_m, terms.movement_n_per_m, gap.x);
        let off_cross = along(from_terms.cross_n_per_m, terms.cross_n_per_m, gap.y);
        let offset = u * off_move + n * off_cross;
        let position_m = position_m + offset;
        if a.is_done() {
            self.approach = None;
            self.current = CommandGenerator::new(self.current.stage(), a.to_m);
            self.push_approach_change(ApproachChange::Ended { t_secs, approach: a, completed: true });
        } else {
            self.approach = Some(a);
        }
        (Command { position_m, velocity_m_per_s }, terms, w)
    }

    fn push_approach_change(&mut self, change: ApproachChange) {
        // Two slots: an end and a start between two takes. Should a caller never take them,
        // the oldest is overwritten.
        if let Some(slot) = self.approach_changes.iter_mut().find(|c| c.is_none()) {
            *slot = Some(change);
        } else {
            self.approach_changes = [self.approach_changes[1], Some(change)];
        }
    }

    /// The approaches started and ended since the last call, oldest first.
    pub fn take_approach_changes(&mut self) -> [Option<ApproachChange>; 2] {
        std::mem::take(&mut self.approach_changes)
    }

    /// The approach under way.
    #[must_use]
    pub const fn approach(&self) -> Option<&Approach> {
        self.approach.as_ref()
    }

    /// The generator running the hybrid law, if one is: force training held or being moved
    /// to, else the one being left during a change out of it.
    fn hybrid_generator(&self) -> Option<&CommandGenerator> {
        let from = self.transition.as_ref().map(|t| &t.from);
        std::iter::once(&self.current).chain(from).find(|g| g.stage() == Stage::ForceTraining)
    }

    /// The tip velocity from the difference to the last tip, low-passed (unchanged on the first
    /// tick, which has no last tip), m/s.
    fn tip_velocity(&mut self, tip: Vec2, dt_secs: f64) -> Vec2 {
        if let Some(last) = self.last_tip_m {
            let raw = (tip - last) * (1.0 / dt_secs);
            self.tip_velocity_m_per_s.update(raw, dt_secs);
        }
        self.last_tip_m = Some(tip);
        self.tip_velocity_m_per_s.value()
    }

    /// The Cartesian feedback of this tick: control stiffness and damping in the path frame on
    /// the error to the command, plus the resistive load.
    fn feedback_terms(
        &mut self,
        terms: &StageTerms,
        command: &Command,
        tip: Vec2,
        vel: Vec2,
        dt_secs: f64,
    ) -> FeedbackTerms {
        // The relay of eq. 12 makes the command velocity jump; smooth it before it meets the
        // damping so the jumps do not become force steps.
        let command_velocity = self.command_velocity_m_per_s.update(command.velocity_m_per_s, dt_secs);

        let u = self.movement_dir;
        let k_mech = self.mech_stiffness_n_per_m;
        let zeta2 = 2.0 * self.feedback.damping_ratio;
        let m = self.feedback.nominal_mass_kg;
        let d_move = zeta2 * (m * (terms.movement_n_per_m + k_mech)).sqrt();
        let d_cross = zeta2 * (m * (terms.cross_n_per_m + k_mech)).sqrt();
        let frame = self.path_frame;
        // R diag Rᵀ, R = the path frame.
        let k_ctrl = frame.transpose().congruence(Mat2::diag(terms.movement_n_per_m, terms.cross_n_per_m));
        let d_ctrl = frame.transpose().congruence(Mat2::diag(d_move, d_cross));
        let along = (tip - self.trajectory.centre_m).dot(&u);
        // The viscous load acts on a smoothed velocity: the encoders' quantization would
        // otherwise turn into force noise.
        let load_velocity = self.load_velocity_m_per_s.update(vel, dt_secs);
        let viscous = self.adaptive_ns_per_m.map_or(self.resistive.viscous_ns_per_m, |(_, resistive)| resistive);
        let resistive_force =
            u * (-terms.load * (viscous * load_velocity.dot(&u) + self.resistive.elastic_n_per_m * along));
        let feedback = k_ctrl * (command.position_m - tip) + d_ctrl * (command_velocity - vel) + resistive_force;
        FeedbackTerms {
            control_stiffness_n_per_m: k_ctrl,
            control_damping_ns_per_m: d_ctrl,
            resistive_force_n: resistive_force,
            feedback_force_n: feedback,
        }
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
