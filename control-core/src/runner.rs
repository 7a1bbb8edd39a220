//! The headless session runner: device (simulator) → controller → device at the control rate
//! on a simulated clock, yielding samples and events.

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::controller::{ControlInput, ControlOutput, Controller};
use crate::kinematics::IkError;
use crate::session::{Event, EventKind, FORMAT_VERSION, SafetyState, Sample, Session, SessionHeader};
use crate::sim::Simulator;
use crate::stage::Stage;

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
}

/// A session that cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// Part of the target path is out of reach or too near a singular posture.
    #[error("the target path cannot be followed: {0}")]
    Unreachable(#[from] IkError),
    /// The duration is not a positive finite number.
    #[error("duration must be a positive number of seconds, got {0}")]
    BadDuration(f64),
}

/// Steps a simulated session tick by tick.
#[derive(Debug)]
pub struct HeadlessRunner {
    setup: SessionSetup,
    sim: Simulator,
    controller: Controller,
    tick: u64,
    total_ticks: u64,
    events: Vec<Event>,
}

/// Points along the path checked for reachability before a session starts.
const PATH_CHECK_POINTS: u32 = 64;

impl HeadlessRunner {
    /// Prepares a session: checks the path, places the arm on the start of the path and
    /// pre-charges the muscles with the controller's first command.
    ///
    /// # Errors
    /// [`RunError`] when the path is out of reach or the duration is bad.
    pub fn new(setup: SessionSetup) -> Result<Self, RunError> {
        if !(setup.duration_secs.is_finite() && setup.duration_secs > 0.0) {
            return Err(RunError::BadDuration(setup.duration_secs));
        }
        let tr = setup.protocol.trajectory;
        let robot = &setup.robot;
        for i in 0..=PATH_CHECK_POINTS {
            let phase = f64::from(i) / f64::from(PATH_CHECK_POINTS) * std::f64::consts::TAU;
            let p = tr.centre_m + tr.movement_dir() * (tr.amplitude_m * phase.sin());
            robot.arm.inverse(p, robot.elbow, robot.singularity_margin)?;
        }
        let mut sim = Simulator::new(robot, setup.patient.clone(), tr, setup.seed)?;
        let mut controller = Controller::new(robot, &setup.protocol, setup.stage);
        let frame = sim.read();
        let first = Controller::new(robot, &setup.protocol, setup.stage)
            .update(&ControlInput { t_secs: 0.0, joints: frame.joints, force_n: frame.force_n }, sim.dt_secs());
        sim.precharge(first.pressure.pressures_pa);
        sim.instruct_patient(setup.stage);
        let _ = &mut controller;
        let total_ticks = (setup.duration_secs * robot.rate_hz).round() as u64;
        let events = vec![Event { t_secs: 0.0, kind: EventKind::Started }];
        Ok(Self { setup, sim, controller, tick: 0, total_ticks, events })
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

    /// Changes stage (bumpless) and records the event.
    pub fn set_stage(&mut self, stage: Stage) {
        let from = self.controller.stage();
        self.controller.set_stage(stage);
        self.sim.instruct_patient(stage);
        let s = self.setup.protocol.stage_stiffness.get(stage);
        self.events.push(Event {
            t_secs: self.sim.t_secs(),
            kind: EventKind::StageChange {
                from,
                to: stage,
                movement_n_per_m: s.movement_n_per_m,
                cross_n_per_m: s.cross_n_per_m,
                ramp_secs: self.setup.protocol.stage_ramp_secs,
            },
        });
    }

    /// Runs one tick: read → control → write → physics. Returns `None` once the session is over.
    pub fn step(&mut self) -> Option<(Sample, ControlOutput)> {
        if self.tick >= self.total_ticks {
            return None;
        }
        let frame = self.sim.read();
        let input = ControlInput { t_secs: frame.t_secs, joints: frame.joints, force_n: frame.force_n };
        let out = self.controller.update(&input, self.sim.dt_secs());
        self.sim.write(out.pressure.pressures_pa);
        self.sim.step();
        self.tick += 1;
        let sample = Sample {
            t_secs: frame.t_secs,
            stage: out.stage,
            safety: SafetyState::Ok,
            target_m: out.target.position_m,
            command_m: out.command.position_m,
            tip_m: out.tip_m,
            tip_velocity_m_per_s: out.tip_velocity_m_per_s,
            joints: frame.joints,
            force_n: frame.force_n,
            pressures_pa: frame.pressures_pa,
            alpha: 0.0,
        };
        Some((sample, out))
    }

    /// Runs to the end, calling `progress(done, total)` every 1000 ticks, and returns the
    /// whole session in memory.
    pub fn run(mut self, mut progress: impl FnMut(u64, u64)) -> Session {
        let mut samples = Vec::with_capacity(usize::try_from(self.total_ticks).unwrap_or(0));
        while let Some((s, _)) = self.step() {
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
        let s = &self.setup;
        SessionHeader {
            format_version: FORMAT_VERSION,
            software_version: env!("CARGO_PKG_VERSION").to_owned(),
            patient_pseudonym: s.patient_pseudonym.clone(),
            device: "simulator".into(),
            robot: s.robot.clone(),
            protocol: s.protocol.clone(),
            patient: Some(s.patient.clone()),
            seed: s.seed,
            initial_stage: s.stage,
            duration_secs: s.duration_secs,
            dt_secs: self.sim.dt_secs(),
        }
    }

    /// Ends the session and returns its events (the last one says why it ended).
    #[must_use]
    pub fn finish(mut self) -> Vec<Event> {
        let reason = if self.tick >= self.total_ticks { "duration reached" } else { "stopped" };
        self.events.push(Event { t_secs: self.sim.t_secs(), kind: EventKind::Ended { reason: reason.into() } });
        self.events
    }
}
