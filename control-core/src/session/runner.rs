//! The headless session runner: the simulator as a device, the safety supervisor and the
//! controller, stepped at the control rate on a simulated clock, yielding samples and events.
//! A safety trip ends the session (the tick of the trip is its last sample).

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::control::controller::{ControlInput, ControlOutput, Controller};
use crate::device::{Device, Fault, SimDevice};
use crate::model::kinematics::IkError;
use crate::model::math::{Mat2, Mat2Ext};
use crate::model::stage::Stage;
use crate::runtime::safety::{SafetySupervisor, Trip};
use crate::runtime::tick::TickCore;
use crate::session::{Event, EventKind, FORMAT_VERSION, MAX_SESSION_SECS, Sample, Session, SessionHeader};
use crate::sim::Simulator;

/// Everything needed to run a simulated session.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionSetup {
    /// Robot.
    pub robot: RobotConfig,
    /// Protocol.
    pub protocol: Protocol,
    /// Virtual patient.
    pub patient: PatientConfig,
    /// Stage to run.
    pub stage: Stage,
    /// Duration, s.
    pub duration_secs: f64,
    /// Random seed.
    pub seed: u64,
    /// Patient pseudonym stored in the session.
    pub patient_pseudonym: String,
    /// Faults to inject.
    pub faults: Vec<Fault>,
}

impl SessionSetup {
    /// Checks the setup (duration, path, stiffness) and builds the tick of a simulated session:
    /// the simulator as an active device with the arm on the start of the path and the muscles
    /// pre-charged, the controller and the supervisor.
    ///
    /// # Errors
    /// [`RunError`] naming what is wrong.
    pub fn sim_core(&self) -> Result<TickCore<SimDevice>, RunError> {
        let robot = &self.robot;
        let d = self.duration_secs;
        if !(d.is_finite() && d * robot.rate_hz >= 1.0 && d <= MAX_SESSION_SECS) {
            return Err(RunError::BadDuration(d));
        }
        let tr = self.protocol.trajectory;
        check_path(robot, &tr, self.protocol.mech_stiffness_n_per_m)?;
        check_force_training(robot, &self.protocol)?;
        let mut sim = Simulator::new(robot, self.patient.clone(), tr, self.seed)?;
        sim.set_force_training(self.protocol.force_training);
        sim.set_reach(self.protocol.reach);
        sim.set_force_ramp_secs(self.protocol.stage_ramp_secs);
        let controller = Controller::new(robot, &self.protocol, self.stage);
        let frame = sim.read();
        let dt_secs = sim.dt_secs();
        // Pre-charge with the first command of a throw-away copy of the controller.
        let first = controller
            .clone()
            .update(&ControlInput { t_secs: 0.0, joints: frame.joints, force_n: frame.force_n }, dt_secs);
        sim.precharge(first.pressure.pressures_pa);
        sim.instruct_patient(self.stage);
        let mut device = SimDevice::new(sim, robot, self.faults.clone());
        // The simulator's lifecycle cannot fail from a fresh device.
        let _ = device.configure(robot).and_then(|()| device.activate());
        Ok(TickCore::new(device, controller, SafetySupervisor::new(robot, 0.0), dt_secs).with_virtual_patient())
    }

    /// The header of a session with this setup.
    #[must_use]
    pub fn header(&self) -> SessionHeader {
        SessionHeader {
            format_version: FORMAT_VERSION,
            software_version: env!("CARGO_PKG_VERSION").to_owned(),
            patient_pseudonym: self.patient_pseudonym.clone(),
            device: "simulator".into(),
            robot: self.robot.clone(),
            protocol: self.protocol.clone(),
            patient: Some(self.patient.clone()),
            seed: self.seed,
            initial_stage: self.stage,
            duration_secs: self.duration_secs,
            dt_secs: 1.0 / self.robot.rate_hz,
            started_unix_secs: None,
            faults: self.faults.clone(),
        }
    }
}

impl From<IkError> for RunError {
    fn from(e: IkError) -> Self {
        Self::Unreachable(e)
    }
}

/// A session that cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// Part of the target path is out of reach or too near a singular posture.
    #[error("the target path cannot be followed: {0}")]
    Unreachable(IkError),
    /// The duration is shorter than one control period or longer than a day.
    #[error("duration must be between one control period and {MAX_SESSION_SECS} s, got {} s", crate::model::math::compact(*.0))]
    BadDuration(f64),
    /// The path needs a posture beyond the joints' mechanical stops.
    #[error(
        "the target path needs joint angles ({theta1_rad:.3}, {theta2_rad:.3}) rad at ({x_m:.4}, {y_m:.4}) m, beyond the joint limits"
    )]
    OutsideJointLimits {
        /// Point of the path, x, m.
        x_m: f64,
        /// Point of the path, y, m.
        y_m: f64,
        /// Shoulder angle needed, rad.
        theta1_rad: f64,
        /// Elbow angle needed, rad.
        theta2_rad: f64,
    },
    /// Part of the path lies outside the safety workspace.
    #[error(
        "the target path leaves the workspace at ({x_m:.4}, {y_m:.4}) m (x {x_min_m}..{x_max_m} m, y {y_min_m}..{y_max_m} m)"
    )]
    OutsideWorkspace {
        /// Point of the path, x, m.
        x_m: f64,
        /// Point of the path, y, m.
        y_m: f64,
        /// Workspace, m.
        x_min_m: f64,
        /// Workspace, m.
        x_max_m: f64,
        /// Workspace, m.
        y_min_m: f64,
        /// Workspace, m.
        y_max_m: f64,
    },
    /// The mechanical stiffness cannot be realised by the muscles somewhere on the path.
    #[error(
        "mechanical stiffness {stiffness_n_per_m} N/m cannot be realised at ({x_m:.4}, {y_m:.4}) m on the path: the {pair} pair would need {required_nm_per_rad:.3} N·m/rad, its range is {min_nm_per_rad:.3}..{max_nm_per_rad:.3}"
    )]
    InfeasibleMechStiffness {
        /// Asked for, N/m.
        stiffness_n_per_m: f64,
        /// Point of the path, x, m.
        x_m: f64,
        /// Point of the path, y, m.
        y_m: f64,
        /// Which pair.
        pair: &'static str,
        /// Stiffness it would need, N·m/rad.
        required_nm_per_rad: f64,
        /// Its range, N·m/rad.
        min_nm_per_rad: f64,
        /// Its range, N·m/rad.
        max_nm_per_rad: f64,
    },
    /// The target moves faster than the robot may move its tip.
    #[error(
        "the target path moves at up to {peak_m_per_s:.3} m/s (amplitude × ω), faster than the robot's velocity limit of {limit_m_per_s:.3} m/s"
    )]
    PathTooFast {
        /// The target's peak speed, m/s.
        peak_m_per_s: f64,
        /// The safety supervisor's tip-speed limit, m/s.
        limit_m_per_s: f64,
    },
    /// The force-training stage asks for a desired force above its cap.
    #[error("force training: {0}")]
    DesiredForceTooHigh(crate::config::LawError),
    /// The safety supervisor stopped a run that had to complete (experiments).
    #[error("the run was stopped by a safety trip: {0}")]
    Tripped(String),
}

/// Steps a simulated session tick by tick.
#[derive(Debug)]
pub struct HeadlessRunner {
    setup: SessionSetup,
    core: TickCore<SimDevice>,
    dt_secs: f64,
    tick: u64,
    total_ticks: u64,
    events: Vec<Event>,
    trip: Option<Trip>,
}

/// Points along the path checked for reachability before a session starts.
const PATH_CHECK_POINTS: u32 = 64;

/// Checks that the target moves no faster than the robot's tip may, that every point of the
/// path lies in the workspace, can be reached within the joint limits away from the
/// singularity, and that the mechanical stiffness can be realised there.
///
/// # Errors
/// [`RunError`] naming the first point that fails.
pub fn check_path(
    robot: &RobotConfig,
    tr: &crate::model::trajectory::Trajectory,
    mech_n_per_m: f64,
) -> Result<(), RunError> {
    let points = (0..=PATH_CHECK_POINTS).map(|i| {
        let s = (f64::from(i) / f64::from(PATH_CHECK_POINTS)).mul_add(2.0, -1.0);
        tr.centre_m + tr.movement_dir() * (tr.amplitude_m * s)
    });
    check_points(robot, tr.amplitude_m * tr.omega_rad_per_s.abs(), points, Some(mech_n_per_m))
}

/// Checks the force-training stage of `protocol` as [`check_path`] checks the line path — its
/// circle: speed, workspace, reach, joint limits — and that its desired force stays under the
/// cap ([`crate::config::ForceTraining::check_force_cap`]). Not the mechanical stiffness: an
/// isotropic one needs the elbow bent past 90° (the elbow pair's share is `−k l1 l2 cos θ2`),
/// which no 150 mm circle in this arm's workspace keeps; on the circle each pair's
/// co-contraction is held to its range (`PressureCommand::stiffness_limited`) and the control
/// stiffness does the tracking.
///
/// # Errors
/// [`RunError`] naming what fails.
pub fn check_force_training(robot: &RobotConfig, protocol: &Protocol) -> Result<(), RunError> {
    let ft = &protocol.force_training;
    ft.check_force_cap(robot.safety.force_limit_n).map_err(RunError::DesiredForceTooHigh)?;
    let c = ft.path;
    let points =
        (0..PATH_CHECK_POINTS).map(|i| c.point(std::f64::consts::TAU * f64::from(i) / f64::from(PATH_CHECK_POINTS)));
    check_points(robot, c.speed_m_per_s(), points, None)
}

fn check_points(
    robot: &RobotConfig,
    peak_m_per_s: f64,
    points: impl Iterator<Item = crate::model::math::Vec2>,
    mech_n_per_m: Option<f64>,
) -> Result<(), RunError> {
    const PAIRS: [&str; 3] = ["shoulder", "elbow", "bi-articular"];
    let limit_m_per_s = robot.safety.velocity_limit_m_per_s;
    if peak_m_per_s > limit_m_per_s {
        return Err(RunError::PathTooFast { peak_m_per_s, limit_m_per_s });
    }
    for p in points {
        let w = robot.safety.workspace;
        if !w.contains(p) {
            return Err(RunError::OutsideWorkspace {
                x_m: p.x,
                y_m: p.y,
                x_min_m: w.x_min_m,
                x_max_m: w.x_max_m,
                y_min_m: w.y_min_m,
                y_max_m: w.y_max_m,
            });
        }
        let q = robot.arm.inverse(p, robot.elbow, robot.singularity_margin)?;
        if !robot.within_joint_limits(q) {
            return Err(RunError::OutsideJointLimits {
                x_m: p.x,
                y_m: p.y,
                theta1_rad: q.theta1_rad,
                theta2_rad: q.theta2_rad,
            });
        }
        let Some(mech_n_per_m) = mech_n_per_m else { continue };
        let k_mech = Mat2::diag(mech_n_per_m, mech_n_per_m);
        let k = crate::model::stiffness::MuscleStiffness::from_endpoint(k_mech, &robot.arm, q);
        for (j, (&need, range)) in k.to_array().iter().zip(&robot.stiffness_range).enumerate() {
            if !range.contains(need) {
                return Err(RunError::InfeasibleMechStiffness {
                    stiffness_n_per_m: mech_n_per_m,
                    x_m: p.x,
                    y_m: p.y,
                    pair: PAIRS[j],
                    required_nm_per_rad: need,
                    min_nm_per_rad: range.min_nm_per_rad,
                    max_nm_per_rad: range.max_nm_per_rad,
                });
            }
        }
    }
    Ok(())
}

impl HeadlessRunner {
    /// Prepares a session: checks the path, places the arm on the start of the path and
    /// pre-charges the muscles with the controller's first command.
    ///
    /// # Errors
    /// [`RunError`] when the path is out of reach or the duration is bad.
    pub fn new(setup: SessionSetup) -> Result<Self, RunError> {
        let core = setup.sim_core()?;
        let dt_secs = 1.0 / setup.robot.rate_hz;
        let total_ticks = (setup.duration_secs * setup.robot.rate_hz).round() as u64;
        let events = vec![Event { t_secs: 0.0, kind: EventKind::Started }];
        Ok(Self { setup, core, dt_secs, tick: 0, total_ticks, events, trip: None })
    }

    /// Number of ticks the session will run.
    #[must_use]
    pub const fn total_ticks(&self) -> u64 {
        self.total_ticks
    }

    /// Ticks run so far.
    #[must_use]
    pub const fn ticks_done(&self) -> u64 {
        self.tick
    }

    /// The tick core (controller, simulator, supervisor), to set up a procedure before the
    /// first tick (the impedance assessment's pulses and the patient's hold).
    pub const fn core_mut(&mut self) -> &mut TickCore<SimDevice> {
        &mut self.core
    }

    /// The controller's output of the last tick.
    #[must_use]
    pub const fn last_output(&self) -> &ControlOutput {
        self.core.output()
    }

    /// The trip that ended the session, if one did.
    #[must_use]
    pub const fn trip(&self) -> Option<Trip> {
        self.trip
    }

    fn now_secs(&self) -> f64 {
        self.tick as f64 * self.dt_secs
    }

    /// Changes stage (bumpless) and records the event; the stage already held or being moved
    /// to changes nothing.
    pub fn set_stage(&mut self, stage: Stage) {
        let from = self.core.controller().stage();
        if from == stage {
            return;
        }
        // The core tells the simulator's virtual patient too.
        self.core.set_stage(stage);
        let s = self.setup.protocol.stage_stiffness.get(stage);
        self.events.push(Event {
            t_secs: self.now_secs(),
            kind: EventKind::StageChange {
                from,
                to: stage,
                movement_n_per_m: s.movement_n_per_m,
                cross_n_per_m: s.cross_n_per_m,
                ramp_secs: self.setup.protocol.stage_ramp_secs,
            },
        });
    }

    /// Sets a stage's control stiffness along and across the path (live, as the console's
    /// edit does) and records both values as parameter edits.
    pub fn set_stage_stiffness(&mut self, stage: Stage, s: crate::model::stage::DirectionalStiffness) {
        use crate::runtime::Param;
        self.core.controller_mut().set_stage_stiffness(stage, s);
        let t_secs = self.now_secs();
        for (param, value) in
            [(Param::MovementStiffness(stage), s.movement_n_per_m), (Param::CrossStiffness(stage), s.cross_n_per_m)]
        {
            self.events.push(Event { t_secs, kind: EventKind::ParameterEdit { name: param.name(), value } });
        }
    }

    /// Sets the force dead band of command creation (live, as the console's edit does) and
    /// records it as a parameter edit.
    pub fn set_dead_band(&mut self, dead_band_n: f64) {
        let p = crate::config::CommandParams { dead_band_n, ..*self.core.controller().command_params() };
        self.core.controller_mut().set_command_params(p);
        let t_secs = self.now_secs();
        self.events.push(Event {
            t_secs,
            kind: EventKind::ParameterEdit { name: crate::runtime::Param::DeadBand.name(), value: dead_band_n },
        });
    }

    /// The force dead band in force, N.
    #[must_use]
    pub fn dead_band_n(&self) -> f64 {
        self.core.controller().command_params().dead_band_n
    }

    /// The stiffness of `stage` in force.
    #[must_use]
    pub fn stage_stiffness(&self, stage: Stage) -> crate::model::stage::DirectionalStiffness {
        self.core.controller().stage_stiffness().get(stage)
    }

    /// Records a note (a plan's block, a progression step and its reason).
    pub fn note(&mut self, text: String) {
        let t_secs = self.now_secs();
        self.events.push(Event { t_secs, kind: EventKind::Note { text } });
    }

    /// Runs one tick: read → safety check → control → write → physics. Returns `None` once
    /// the session is over (its duration reached, or a trip in the tick before).
    pub fn step(&mut self) -> Option<Sample> {
        if self.tick >= self.total_ticks || self.trip.is_some() {
            return None;
        }
        let now = self.now_secs();
        let outcome = self.core.tick(now, 0.0);
        self.tick += 1;
        for change in self.core.controller_mut().take_approach_changes().into_iter().flatten() {
            self.events.push(Event::of_approach(change.at(now)));
        }
        if let Some(trip) = outcome.new_trip {
            self.trip = Some(trip);
            self.events.push(Event {
                t_secs: trip.at_secs,
                kind: EventKind::Trip { cause: trip.cause().name().into(), detail: trip.detail() },
            });
        }
        Some(outcome.sample)
    }

    /// Runs to the end, calling `progress(done, total)` every 1000 ticks, and returns the
    /// whole session in memory.
    pub fn run(mut self, mut progress: impl FnMut(u64, u64)) -> Session {
        let mut samples = Vec::with_capacity(usize::try_from(self.total_ticks).unwrap_or(0));
        while let Some(s) = self.step() {
            samples.push(s);
            if self.tick.is_multiple_of(1000) {
                progress(self.tick, self.total_ticks);
            }
        }
        let header = self.header();
        Session { header, samples, events: self.finish() }
    }

    /// The session header (known before the first tick).
    #[must_use]
    pub fn header(&self) -> SessionHeader {
        self.setup.header()
    }

    /// Ends the session and returns its events (the last one says why it ended).
    #[must_use]
    pub fn finish(mut self) -> Vec<Event> {
        let reason = match self.trip {
            Some(t) => format!("safety trip: {}", t.cause().name()),
            None if self.tick >= self.total_ticks => "duration reached".into(),
            None => "stopped".into(),
        };
        let t_secs = self.now_secs();
        self.events.push(Event { t_secs, kind: EventKind::Ended { reason } });
        self.events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(stage: Stage, seed: u64, patient: &str) -> SessionSetup {
        SessionSetup {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin(patient).expect("patient"),
            stage,
            duration_secs: 5.0,
            seed,
            patient_pseudonym: "P-test".into(),
            faults: Vec::new(),
        }
    }

    #[test]
    fn same_seed_gives_identical_samples_and_another_seed_does_not() {
        let a = HeadlessRunner::new(setup(Stage::ActiveAssistive, 11, "healthy")).expect("a").run(|_, _| {});
        let b = HeadlessRunner::new(setup(Stage::ActiveAssistive, 11, "healthy")).expect("b").run(|_, _| {});
        let c = HeadlessRunner::new(setup(Stage::ActiveAssistive, 12, "healthy")).expect("c").run(|_, _| {});
        assert_eq!(a.samples.len(), 5000);
        assert!(a.samples == b.samples, "same seed, different samples");
        assert!(a.samples != c.samples, "different seeds, same samples");
    }

    #[test]
    fn a_stage_change_never_steps_the_force() {
        // Active → passive after 5 s: the command moves from the patient-created point to the
        // target and the stiffness rises from 50 to 400 N/m. Ramped over 1 s, the feedback
        // force changes by less than 0.1 N per tick (measured ≈ 0.05 N, mostly the relay of
        // eq. 12 before the change); switched at once, it steps by more than 2 N.
        // The ramp's part, without the approach (which would bring the command to the target
        // at the approach speed, and so make even a change without a ramp bumpless).
        let max_step = |ramp_secs: f64, no_approach: bool| -> f64 {
            let mut s = setup(Stage::Active, 3, "healthy");
            s.duration_secs = 8.0;
            s.protocol.stage_ramp_secs = ramp_secs;
            s.protocol.no_approach = no_approach;
            let mut r = HeadlessRunner::new(s).expect("runner");
            let mut last: Option<crate::model::math::Vec2> = None;
            let mut worst: f64 = 0.0;
            while let Some(sample) = r.step() {
                let out = *r.last_output();
                if r.ticks_done() == 5000 {
                    r.set_stage(Stage::Passive);
                }
                if sample.t_secs > 4.9 && sample.t_secs < 6.5 {
                    if let Some(l) = last {
                        worst = worst.max((out.feedback_force_n - l).norm());
                    }
                    last = Some(out.feedback_force_n);
                }
            }
            worst
        };
        let ramped = max_step(1.0, true);
        let instant = max_step(0.0, true);
        assert!(ramped < 0.1, "ramped stage change stepped the force by {ramped} N in one tick");
        let approached = max_step(1.0, false);
        assert!(approached < 0.1, "an approached stage change stepped the force by {approached} N in one tick");
        assert!(
            instant > 10.0 * ramped,
            "an instant change ({instant} N) should step much more than a ramp ({ramped} N)"
        );
    }

    #[test]
    fn changes_during_a_ramp_do_not_step_the_force_or_the_command() {
        // active → passive at 5 s, back to active at 5.5 s (mid-ramp), then active again at
        // 5.7 s (already heading there) and resistive at 5.8 s.
        let mut s = setup(Stage::Active, 3, "healthy");
        s.duration_secs = 8.0;
        let mut r = HeadlessRunner::new(s).expect("runner");
        let mut last: Option<(crate::model::math::Vec2, crate::model::math::Vec2)> = None;
        let (mut worst_force, mut worst_command): (f64, f64) = (0.0, 0.0);
        while let Some(sample) = r.step() {
            let out = *r.last_output();
            match r.ticks_done() {
                5000 => r.set_stage(Stage::Passive),
                5500 | 5700 => r.set_stage(Stage::Active),
                5800 => r.set_stage(Stage::Resistive),
                _ => {}
            }
            if sample.t_secs > 4.9 {
                if let Some((f, c)) = last {
                    worst_force = worst_force.max((out.feedback_force_n - f).norm());
                    worst_command = worst_command.max((out.command.position_m - c).norm());
                }
                last = Some((out.feedback_force_n, out.command.position_m));
            }
        }
        assert!(worst_force < 0.1, "force stepped by {worst_force} N in one tick");
        // Per tick the command moves by the relay of eq. 12 (v_max · dt = 20 µm) plus the
        // ramp's share of the distance between the two stages' commands (≤ 1.5 dt/ramp ·
        // a few mm); a step, as before this was fixed, is millimetres.
        assert!(worst_command < 50e-6, "command stepped by {worst_command} m in one tick");
    }

    #[test]
    fn unreachable_path_and_bad_duration_are_refused() {
        let mut s = setup(Stage::Passive, 1, "none");
        s.protocol.trajectory.centre_m = crate::model::math::Vec2::new(0.7, 0.0);
        assert!(matches!(HeadlessRunner::new(s.clone()).map(|_| ()), Err(RunError::OutsideWorkspace { .. })));
        s.robot.safety.workspace.x_max_m = 1.0;
        let e = HeadlessRunner::new(s.clone()).map(|_| ()).expect_err("unreachable");
        assert!(matches!(e, RunError::Unreachable(_)), "{e}");
        // The reason is said, with the point: not only "cannot be followed".
        assert!(e.to_string().starts_with("the target path cannot be followed: target ("), "{e}");
        assert!(e.to_string().contains("out of reach") || e.to_string().contains("singularity"), "{e}");
        s.protocol.trajectory.centre_m = crate::model::math::Vec2::new(0.35, 0.16);
        s.protocol.mech_stiffness_n_per_m = 500.0;
        assert!(matches!(HeadlessRunner::new(s).map(|_| ()), Err(RunError::InfeasibleMechStiffness { .. })));
        for d in [-1.0, 0.0, 0.0004, 1e30, f64::NAN] {
            let mut s = setup(Stage::Passive, 1, "none");
            s.duration_secs = d;
            assert!(matches!(HeadlessRunner::new(s).map(|_| ()), Err(RunError::BadDuration(_))), "{d}");
        }
    }

    #[test]
    fn events_record_start_stage_changes_and_end() {
        let mut r = HeadlessRunner::new(setup(Stage::Passive, 1, "none")).expect("runner");
        for _ in 0..100 {
            r.step();
        }
        r.set_stage(Stage::Resistive);
        let events = r.finish();
        assert!(matches!(events[0].kind, EventKind::Started));
        assert!(matches!(events[1].kind, EventKind::StageChange { from: Stage::Passive, to: Stage::Resistive, .. }));
        assert!((events[1].t_secs - 0.1).abs() < 1e-9);
        assert!(matches!(events[2].kind, EventKind::Ended { .. }));
    }

    /// Seed 001's simulation result with the default protocol: the arm at rest 150 mm off the
    /// circle, the healthy virtual patient. Measured (seeds 1–8, 20 s): on the path within
    /// 30 mm after 0.69–0.70 s, α after it 0.083–0.084 (`α_min` 0.05), `F_r − F_d′` RMSE 3.0 N,
    /// position RMSE 13 mm, the patient's force against `F_d` 7.7–8.0 N, peak force 47 N.
    #[test]
    fn force_training_reproduces_seed_001() {
        use crate::model::math::Vec2;
        for seed in [1, 2] {
            let mut s = setup(Stage::ForceTraining, seed, "healthy");
            s.duration_secs = 10.0;
            // Seed 001's start far off the circle: the law, not an approach, brings the arm there.
            s.protocol.no_approach = true;
            let session = HeadlessRunner::new(s).expect("runner").run(|_, _| {});
            assert_eq!(session.samples.len(), 10_000, "seed {seed}: a trip cut the session short");
            let m = crate::session::metrics::segment_metrics_within(&session.samples, Vec2::new(0.0, 1.0), 0.001, 0.03);
            let f = m[0].force_training.expect("a force-training segment");
            let converged = f.position_converged_secs.expect("the position converges");
            assert!(converged < 3.0, "seed {seed}: converged after {converged} s");
            let alpha = f.alpha_mean_after_convergence.expect("α");
            assert!(alpha < 0.12 && (f.alpha_min - 0.05).abs() < 1e-9, "seed {seed}: α {alpha}, min {}", f.alpha_min);
            assert!(f.force_rmse_n.expect("F_r") < 4.0, "{f:?}");
            assert!(f.position_rmse_m.expect("e") < 0.02, "{f:?}");
            assert!(f.patient_force_rmse_n.expect("F_h") < 10.0, "{f:?}");
            // The desired force is the seed's: 30 N turning, (0, 30) N at the start.
            let last = session.samples.last().expect("samples");
            assert!((last.desired_force_n.norm() - 30.0).abs() < 1e-9);
        }
    }

    #[test]
    fn switching_into_and_out_of_force_training_never_steps_the_force() {
        use crate::model::math::Vec2;
        // Passive → force training at 3 s → passive at 7 s: the feedback force changes by
        // less than 1 N per tick around both changes (the force-training law moves its command
        // fast, 0.2 m/s relative to the circle at most, but continuously), and nothing trips;
        // switched at once it steps by more and trips on the speed limit.
        // Without the approach (with it, see control-core/tests/approach.rs: the change moves
        // the hand to the circle at the approach speed first).
        let worst = |ramp_secs: f64| -> f64 {
            let mut s = setup(Stage::Passive, 3, "healthy");
            s.duration_secs = 9.0;
            s.protocol.stage_ramp_secs = ramp_secs;
            s.protocol.no_approach = true;
            let mut r = HeadlessRunner::new(s).expect("runner");
            let mut last: Option<Vec2> = None;
            let mut worst: f64 = 0.0;
            while let Some(sample) = r.step() {
                match r.ticks_done() {
                    3000 => r.set_stage(Stage::ForceTraining),
                    7000 => r.set_stage(Stage::Passive),
                    _ => {}
                }
                // Ramped, the changes run within every limit; at once, the arm may well trip.
                assert!(ramp_secs == 0.0 || r.trip().is_none(), "tripped at {} s: {:?}", sample.t_secs, r.trip());
                let out = *r.last_output();
                let near = (2.9..4.5).contains(&sample.t_secs) || (6.9..8.5).contains(&sample.t_secs);
                if near {
                    if let Some(l) = last {
                        worst = worst.max((out.feedback_force_n - l).norm());
                    }
                    last = Some(out.feedback_force_n);
                } else {
                    last = None;
                }
            }
            worst
        };
        let ramped = worst(1.0);
        let instant = worst(0.0);
        assert!(ramped < 1.0, "a ramped change stepped the feedback force by {ramped} N in one tick");
        // Measured: 0.67 N ramped; at once 1.45 N before the arm trips on its speed limit.
        assert!(instant > 2.0 * ramped, "an instant change ({instant} N) should step more than a ramp ({ramped} N)");
    }

    #[test]
    fn a_desired_force_above_the_cap_is_refused_not_clamped() {
        // Cap: 2/3 of the 60 N force limit = 40 N.
        let mut s = setup(Stage::ForceTraining, 1, "healthy");
        s.protocol.force_training.desired_force = crate::config::ForceProfile::Rotating { amplitude_n: 45.0 };
        let err = HeadlessRunner::new(s.clone()).map(|_| ()).expect_err("45 N is above the cap");
        assert!(
            matches!(&err, RunError::DesiredForceTooHigh(m) if m.to_string().contains("45.0 N") && m.to_string().contains("40.0 N")),
            "{err}"
        );
        // The same check on a running controller: refused, the settings in force unchanged.
        let mut c = Controller::new(&s.robot, &Protocol::seed000(), Stage::ForceTraining);
        let before = *c.force_training();
        assert!(c.set_force_training(s.protocol.force_training).is_err());
        assert_eq!(*c.force_training(), before);
        s.protocol.force_training.desired_force = crate::config::ForceProfile::Constant { x_n: 24.0, y_n: 32.0 };
        assert!(c.set_force_training(s.protocol.force_training).is_ok(), "40 N is at the cap");
    }

    #[test]
    fn a_trip_in_force_training_ends_the_session_as_in_the_other_stages() {
        let mut s = setup(Stage::ForceTraining, 1, "healthy");
        s.faults = vec![crate::device::Fault { kind: crate::device::FaultKind::SensorNan, at_secs: 2.0 }];
        let mut r = HeadlessRunner::new(s).expect("runner");
        let mut n = 0;
        while r.step().is_some() {
            n += 1;
        }
        let trip = r.trip().expect("the NaN force trips");
        assert!((trip.at_secs - 2.0).abs() < 0.01, "{trip:?}");
        assert_eq!(n, 2001);
    }
}
