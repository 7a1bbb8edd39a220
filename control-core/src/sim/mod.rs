//! The built-in simulator (SPEC §4): the pneumatic-muscle arm, its sensors and a virtual
//! patient, deterministic from a seed and stepped on a simulated clock.
//!
//! Use it like a device: [`Simulator::read`] the sensors, [`Simulator::write`] the valve
//! commands, [`Simulator::step`] the physics by one period.

pub mod arm;
pub mod muscle;
pub mod patient;
pub mod probe;
pub mod rng;

use crate::config::{PatientConfig, RobotConfig};
use crate::model::kinematics::{IkError, JointAngles};
use crate::model::math::{Vec2, Vec2Ext};
use crate::model::trajectory::Trajectory;
use arm::ArmPlant;
use muscle::MuscleBank;
use patient::{Patient, PatientForce, Screen};
use rng::Rng;

/// One sample of the simulated sensors (sample-and-hold at the loop rate).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorFrame {
    /// Time of the sample, s.
    pub t_secs: f64,
    /// Encoder joint angles, quantized.
    pub joints: JointAngles,
    /// Handle force (patient on robot), noisy, quantized and limited to the sensor range, N.
    pub force_n: Vec2,
    /// Muscle pressures `[1+, 1−, 2+, 2−, 3+, 3−]`, Pa.
    pub pressures_pa: [f64; 6],
}

/// The plant's true state, for recording and tests (a real robot has no such thing).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantTruth {
    /// True tip position, m.
    pub tip_m: Vec2,
    /// True tip velocity, m/s.
    pub tip_velocity_m_per_s: Vec2,
    /// The patient's force of the last step.
    pub patient: PatientForce,
}

/// The simulator.
#[derive(Clone, Debug)]
pub struct Simulator {
    robot: RobotConfig,
    arm: ArmPlant,
    muscles: MuscleBank,
    patient: Patient,
    trajectory: Trajectory,
    sensor_rng: Rng,
    dt_secs: f64,
    tick: u64,
    last_patient: PatientForce,
    /// The patient's force at the present state, once asked for this step (see
    /// [`Simulator::present_patient`]).
    pending_patient: Option<PatientForce>,
    encoder_step_rad: f64,
    movement_dir: Vec2,
    /// `(cos ωt, sin ωt)` of the target's phase at the present step.
    phase: Vec2,
    /// `(cos ωdt, sin ωdt)`.
    phase_step: Vec2,
    /// The identification probe, when attached: it holds the handle instead of the patient.
    probe: Option<probe::ProbeConfig>,
    /// The exercise is paused: the target the virtual patient sees stands still.
    target_paused: bool,
    /// The force-training stage's path and desired force, what the patient's screen shows in
    /// that stage.
    force_training: crate::config::ForceTraining,
    /// The stage the patient was told.
    stage: crate::model::stage::Stage,
    /// Steps run while not paused: the path time of the force-training circle.
    path_ticks: u64,
    /// Steps since the patient was told force training: the arrow grows in over the ramp.
    force_ticks: u64,
    /// The protocol's stage ramp, s.
    force_ramp_secs: f64,
    /// The last stage change left force training (the arrow fades out).
    left_force_training: bool,
    /// The reach stage's settings (its target on the patient's screen).
    reach: crate::config::Reach,
    /// Steps since the patient was told the present stage.
    stage_ticks: u64,
    /// The approach under way: the point the robot guides the hand along, which the patient's
    /// screen shows instead of the stage's (whose clocks hold meanwhile).
    approach: Option<crate::model::trajectory::TargetState>,
}

fn quantize(v: f64, step: f64) -> f64 {
    if step > 0.0 { (v / step).round() * step } else { v }
}

/// A posture the virtual patient's arm cannot reach.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("the virtual patient's arm cannot reach the posture {}", shown(*posture_m))]
pub struct Unreachable {
    /// The posture asked for, m.
    pub posture_m: Option<Vec2>,
}

fn shown(posture_m: Option<Vec2>) -> String {
    posture_m.map_or_else(|| "asked for".to_owned(), |p| format!("({:.4}, {:.4}) m", p.x, p.y))
}

impl Simulator {
    /// A simulator with the arm at rest on the start of `trajectory`, muscles empty.
    ///
    /// # Errors
    /// [`IkError`] when the start of the trajectory is out of reach.
    pub fn new(
        robot: &RobotConfig,
        patient: PatientConfig,
        trajectory: Trajectory,
        seed: u64,
    ) -> Result<Self, IkError> {
        let dt_secs = 1.0 / robot.rate_hz;
        let q0 = robot.arm.inverse(trajectory.at(0.0).position_m, robot.elbow, robot.singularity_margin)?;
        let rest = robot.arm.inverse(robot.rest_tip_m, robot.elbow, robot.singularity_margin)?;
        let limb = patient.limb_mass_kg;
        Ok(Self {
            robot: robot.clone(),
            arm: ArmPlant::new(robot, q0, limb),
            muscles: MuscleBank::new(robot.muscles, rest, [0.0; 6]),
            patient: Patient::new(patient, seed, dt_secs),
            trajectory,
            sensor_rng: Rng::new(seed, 0x5345_4E53),
            dt_secs,
            tick: 0,
            last_patient: PatientForce::default(),
            pending_patient: None,
            encoder_step_rad: robot.sensors.tip_resolution_m / (robot.arm.l1_m + robot.arm.l2_m),
            movement_dir: trajectory.movement_dir(),
            phase: Vec2::new(1.0, 0.0),
            phase_step: Vec2::from_angle(trajectory.omega_rad_per_s * dt_secs),
            probe: None,
            target_paused: false,
            force_training: crate::config::ForceTraining::seed001(),
            stage: crate::model::stage::Stage::Passive,
            path_ticks: 0,
            force_ticks: 0,
            force_ramp_secs: 1.0,
            left_force_training: false,
            reach: crate::config::Reach::standard(),
            stage_ticks: 0,
            approach: None,
        })
    }

    /// The simulation period, s.
    #[must_use]
    pub const fn dt_secs(&self) -> f64 {
        self.dt_secs
    }

    /// Simulated time, s.
    #[must_use]
    pub fn t_secs(&self) -> f64 {
        self.tick as f64 * self.dt_secs
    }

    /// The virtual patient.
    #[must_use]
    pub const fn patient(&self) -> &Patient {
        &self.patient
    }

    /// Hands the handle to the identification probe (`tonus identify`): from now on the probe's
    /// force acts on the handle instead of the patient's.
    pub const fn attach_probe(&mut self, probe: probe::ProbeConfig) {
        self.probe = Some(probe);
    }

    /// Stops (`true`) or restarts the target the virtual patient follows (a paused exercise).
    pub const fn set_target_paused(&mut self, paused: bool) {
        self.target_paused = paused;
    }

    /// Tells the virtual patient that the robot guides the hand to the stage's path, now at
    /// `at` (`Some`), or that the stage's own course starts (`None`): while it does, the
    /// patient follows the point the robot moves along, and the stage's clocks (the target's
    /// phase, the force-training circle and arrow, the reach's trials) hold, as the
    /// controller's do.
    pub const fn set_approach(&mut self, at: Option<crate::model::trajectory::TargetState>) {
        self.approach = at;
    }

    /// Tells the virtual patient the stage (what the therapist says to the patient).
    pub fn instruct_patient(&mut self, stage: crate::model::stage::Stage) {
        if stage != self.stage {
            self.force_ticks = 0;
            self.stage_ticks = 0;
            self.left_force_training = self.stage == crate::model::stage::Stage::ForceTraining;
        }
        self.stage = stage;
        self.patient.instruct(stage, self.trajectory.direction_rad);
    }

    /// Sets the reach stage's settings (the protocol's; [`crate::config::Reach::standard`]
    /// until set): where its targets stand, and the robot's spring the patient reaches against.
    pub const fn set_reach(&mut self, reach: crate::config::Reach) {
        self.reach = reach;
    }

    /// Sets what the patient's screen shows in the force-training stage (the protocol's
    /// circle and desired force; seed 001's until set).
    pub const fn set_force_training(&mut self, ft: crate::config::ForceTraining) {
        self.force_training = ft;
    }

    /// Tells the virtual patient to hold `posture_m` (the impedance assessment) or, with
    /// `None`, to exercise again (see [`Patient::hold`]).
    ///
    /// # Errors
    /// When the patient's arm cannot reach the posture.
    pub fn hold_patient(&mut self, posture_m: Option<Vec2>) -> Result<(), Unreachable> {
        if self.patient.hold(posture_m) { Ok(()) } else { Err(Unreachable { posture_m }) }
    }

    /// What the patient's screen shows in the force-training stage.
    #[must_use]
    pub const fn force_training(&self) -> &crate::config::ForceTraining {
        &self.force_training
    }

    /// The stage ramp, over which the force-training arrow grows in as the controller's
    /// desired force does (1 s until set).
    pub const fn set_force_ramp_secs(&mut self, ramp_secs: f64) {
        self.force_ramp_secs = ramp_secs;
    }

    /// Fills the muscles to `pressures_pa` at once (pre-charging before a session starts).
    pub fn precharge(&mut self, pressures_pa: [f64; 6]) {
        self.muscles = MuscleBank::new(
            self.robot.muscles,
            self.robot
                .arm
                .inverse(self.robot.rest_tip_m, self.robot.elbow, self.robot.singularity_margin)
                .unwrap_or_default(),
            pressures_pa,
        );
    }

    /// Reads the sensors.
    pub fn read(&mut self) -> SensorFrame {
        let s = self.arm.state();
        let joints = JointAngles::new(
            quantize(s.q.theta1_rad, self.encoder_step_rad),
            quantize(s.q.theta2_rad, self.encoder_step_rad),
        );
        let limb = self.patient.config().limb_mass_kg;
        // The force acting now (the one the next step applies), less what the limb's mass
        // takes to accelerate with the handle now (the acceleration that step integrates: the
        // last step's would put a jerk term in the reading, which an impedance fit reads as
        // damping `m·dt·ω²` too high).
        let patient = self.present_patient().total_n;
        let tau = self.muscles.joint_torque(s.q, s.dq);
        let (_, accel) = self.arm.acceleration(tau, patient);
        let true_force = patient - accel * limb;
        let sc = &self.robot.sensors;
        let mut axis = |f: f64| {
            let noisy = f + sc.force_noise_n * self.sensor_rng.noise();
            quantize(noisy, sc.force_resolution_n).clamp(-sc.force_range_n, sc.force_range_n)
        };
        let force_n = Vec2::new(axis(true_force.x), axis(true_force.y));
        SensorFrame { t_secs: self.t_secs(), joints, force_n, pressures_pa: self.muscles.pressures_pa() }
    }

    /// Jams valve `index` fully open (fault injection).
    pub fn jam_valve_open(&mut self, index: usize) {
        self.muscles.jam_valve_open(index);
    }

    /// Commands the valves, Pa.
    pub fn write(&mut self, pressures_pa: [f64; 6]) {
        self.muscles.command(pressures_pa);
    }

    /// What the virtual patient's screen shows this step: the line target, or in force
    /// training the circle and the desired force (growing in over the ramp, fading out on the
    /// way back).
    fn screen(&mut self, target: crate::model::trajectory::TargetState) -> Screen {
        if let Some(at) = self.approach {
            // Leaving force training, the arrow still fades out over the ramp (the controller's
            // hold on the patient's push fades with it); the circle's clock holds.
            let fading = self.left_force_training && (self.force_ticks as f64 * self.dt_secs) < self.force_ramp_secs;
            if !fading {
                return Screen::target(at);
            }
            let ft = &self.force_training;
            let t = self.path_ticks as f64 * self.dt_secs;
            let w = ft.path.omega_rad_per_s;
            let left = 1.0
                - crate::model::stage::StageRamp::weight_at(
                    self.force_ticks as f64 * self.dt_secs,
                    self.force_ramp_secs,
                );
            self.force_ticks += 1;
            return Screen {
                target: at,
                desired_force_n: ft.desired_force.at(t, w) * left,
                desired_force_rate_n_per_s: ft.desired_force.rate_at(t, w) * left,
                reach_load: None,
            };
        }
        let in_stage_secs = self.stage_ticks as f64 * self.dt_secs;
        self.stage_ticks += 1;
        if self.stage == crate::model::stage::Stage::Reach {
            let (centre, u) = (self.trajectory.centre_m, self.movement_dir);
            let phase = self.reach.phase(in_stage_secs, centre, u);
            let (start, _) = self.reach.ends(centre, u);
            return Screen {
                target: crate::model::trajectory::TargetState { position_m: phase.target_m, ..Default::default() },
                reach_load: Some((start, self.reach.robot_stiffness_n_per_m)),
                ..Screen::default()
            };
        }
        let leaving = self.left_force_training && (self.force_ticks as f64 * self.dt_secs) < self.force_ramp_secs;
        if self.stage != crate::model::stage::Stage::ForceTraining && !leaving {
            return Screen::target(target);
        }
        let ft = &self.force_training;
        let t = self.path_ticks as f64 * self.dt_secs;
        let w = ft.path.omega_rad_per_s;
        let ramp =
            crate::model::stage::StageRamp::weight_at(self.force_ticks as f64 * self.dt_secs, self.force_ramp_secs);
        let grown = if leaving { 1.0 - ramp } else { ramp };
        self.force_ticks += 1;
        Screen {
            target: if leaving { target } else { ft.path.at(t) },
            desired_force_n: ft.desired_force.at(t, w) * grown,
            desired_force_rate_n_per_s: ft.desired_force.rate_at(t, w) * grown,
            reach_load: None,
        }
    }

    /// The patient's (or the probe's) force on the handle at the present state, worked out
    /// once per step on first need: by [`Simulator::read`], so that the force sensor reads
    /// the force acting now, not the one of the step before (a one-period lag between the
    /// measured force and the measured position reads as a damping `K·dt` off in an
    /// impedance fit), or else by [`Simulator::step`], which applies it.
    fn present_patient(&mut self) -> PatientForce {
        if let Some(p) = self.pending_patient {
            return p;
        }
        let tip = self.arm.tip_m();
        let vel = self.arm.tip_velocity_m_per_s();
        let tr = &self.trajectory;
        let (s, c) = (self.phase.y, self.phase.x);
        let target = crate::model::trajectory::TargetState {
            position_m: tr.centre_m + self.movement_dir * (tr.amplitude_m * s),
            velocity_m_per_s: self.movement_dir * (tr.amplitude_m * tr.omega_rad_per_s * c),
        };
        let force = if let Some(p) = &self.probe {
            let f = p.force_n(self.t_secs(), tip, vel);
            PatientForce { total_n: f, voluntary_n: f }
        } else {
            let screen = self.screen(target);
            self.patient.step(screen, tip, vel, self.dt_secs)
        };
        self.pending_patient = Some(force);
        force
    }

    /// Advances the physics by one period.
    pub fn step(&mut self) {
        self.last_patient = self.present_patient();
        self.pending_patient = None;
        // The target's phase ωt advances by a fixed angle per step: turn a phasor instead of
        // calling sin and cos (renormalised each step so it stays on the unit circle).
        let (z, w) = (self.phase, self.phase_step);
        if !self.target_paused && self.approach.is_none() {
            let turned = Vec2::new(z.x * w.x - z.y * w.y, z.x * w.y + z.y * w.x);
            self.phase = turned * (1.5 - 0.5 * turned.dot(&turned));
            self.path_ticks += 1;
        }
        let state = self.arm.state();
        let tau = self.muscles.joint_torque(state.q, state.dq);
        self.arm.step(tau, self.last_patient.total_n, self.dt_secs);
        self.muscles.step(self.dt_secs);
        self.tick += 1;
    }

    /// The plant's true state.
    #[must_use]
    pub fn truth(&self) -> PlantTruth {
        PlantTruth {
            tip_m: self.arm.tip_m(),
            tip_velocity_m_per_s: self.arm.tip_velocity_m_per_s(),
            patient: self.last_patient,
        }
    }
}
