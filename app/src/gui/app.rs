//! The therapist console's state: the mode it is in (idle, a live session, a replay), the
//! parameters, the data it keeps for its views, and the per-frame logic that feeds them. The
//! actions are in `actions` (live) and `playback` (replay), the drawing in `panels`, `header`,
//! `plots` and `timeline`; all of them work on [`TherapistApp`].

use super::replay::Replay;
use super::traces::Traces;
use crate::live::{DeviceChoice, Ended, LiveSession, StopReason};
use anyhow::Result;
use control_core::Vec2;
use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::model::stage::Stage;
use control_core::runtime::safety::Trip;
use control_core::runtime::{LoopEvent, LoopStats, RuntimeCommand, Telemetry};
use control_core::session::metrics::{SegmentMetrics, SegmentTracker};
use control_core::session::runner::SessionSetup;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Samples the traces keep: 60 s at 1 kHz.
pub const TRACE_CAPACITY: usize = 60_000;
/// Trail points, one every 10 ms: 4 s of the hand's path.
const TRAIL_LEN: usize = 400;
/// The longest movement the metrics panel scores live, samples (two minutes at 1 kHz; a
/// seed-000 half-cycle is 31 s).
const MOVEMENT_SAMPLES: usize = 120_000;
/// Time the console spends per frame receiving telemetry, at most.
const DRAIN_BUDGET: Duration = Duration::from_millis(3);

/// How the console starts.
#[derive(Clone, Debug)]
pub struct GuiConfig {
    /// The robot.
    pub device: DeviceChoice,
    /// Its config.
    pub robot: RobotConfig,
    /// The protocol to start from.
    pub protocol: Protocol,
    /// Virtual patient (simulator only): `none`, `healthy`, `impaired`.
    pub patient: String,
    /// Simulator seed.
    pub seed: u64,
    /// Patient pseudonym.
    pub pseudonym: String,
    /// Where sessions are saved.
    pub sessions_dir: PathBuf,
    /// The data folder (`--data`): sessions are saved in its `sessions/` (then `sessions_dir`)
    /// and registered in its index when their files are closed.
    pub data_dir: Option<PathBuf>,
    /// A plan to offer first and choose (`--plan FILE`): its label and the plan.
    pub plan: Option<(String, control_core::config::Plan)>,
}

impl GuiConfig {
    /// The simulator with a healthy virtual patient, the seed-000 protocol, saving to `sessions/`.
    #[must_use]
    pub fn simulator() -> Self {
        Self {
            device: DeviceChoice::Simulator,
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: "healthy".into(),
            seed: 1,
            pseudonym: "P-000".into(),
            sessions_dir: PathBuf::from("sessions"),
            data_dir: None,
            plan: None,
        }
    }
}

/// A message for the therapist.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Notice {
    /// Information.
    Info(String),
    /// Something went wrong or was refused.
    Error(String),
}

/// What the console is doing: at most one session, live or replayed.
pub(super) enum Mode {
    /// Neither: ready to start a session or open a recording.
    Idle,
    /// A live session runs (boxed, like the replay: the idle console stays small).
    Live(Box<LiveSession>),
    /// A saved session is replayed.
    Replay(Box<Replay>),
}

/// The console.
pub struct TherapistApp {
    pub(super) cfg: GuiConfig,
    /// The protocol as edited (applied to the next session, and live edits to this one).
    pub(super) protocol: Protocol,
    pub(super) stage: Stage,
    pub(super) duration_secs: f64,
    pub(super) patient: String,
    /// Idle, live or replaying.
    pub(super) mode: Mode,
    pub(super) ended: Option<Ended>,
    pub(super) notice: Option<Notice>,
    /// A trip (or an emergency stop) waiting for a reset; start is refused until then.
    pub(super) latched: Option<Trip>,
    /// An emergency stop pressed with no session running (latched the same way).
    pub(super) estop_idle: bool,
    pub(super) confirm_reset: bool,
    pub(super) traces: Traces,
    pub(super) trail: VecDeque<Vec2>,
    pub(super) last: Option<Telemetry>,
    pub(super) metrics: SegmentTracker,
    /// The clinical metrics of this session's whole movements, scored as each ends.
    pub(super) movements: control_core::session::movement::LiveMovements,
    /// Telemetry lag from the control tick to the frame that drew it.
    pub(super) lag: LoopStats,
    /// Period error of the control loop, from the telemetry.
    pub(super) lateness: LoopStats,
    /// CPU time of each frame.
    pub(super) frame_times: LoopStats,
    pub(super) window_secs: f64,
    pub(super) patient_window: PatientWindow,
    pub(super) rate: RateMeter,
    pub(super) note_text: String,
    /// The path typed into File → Open.
    pub(super) open_path: String,
    /// The posture the next impedance assessment holds, m.
    pub(super) assess_posture_m: Vec2,
    /// The latest impedance assessment made here.
    pub(super) assessment: Option<AssessmentResult>,
    /// Rounds of the eight pulses of the next assessment.
    pub(super) assess_rounds: u32,
    /// The query into seed 002's Table I that the damping settings can take a patient's
    /// impedance from: subject, condition, distance (cm), force (N).
    pub(super) table_query: (char, control_core::model::impedance::table::Condition, f64, f64),
    /// An assessment running over the device link: its pulses and posture, fitted when the
    /// session ends.
    pub(super) pending_assessment: Option<(control_core::model::impedance::perturbation::PerturbationPlan, Vec2)>,
    /// Registrations in the data folder, done on their own thread: each sends the session's
    /// file and the index's name for it (or why it failed) back here.
    pub(super) registered: (crossbeam_channel::Sender<Registration>, crossbeam_channel::Receiver<Registration>),
    /// The plans offered (`--plan`'s, the shipped one, then the data folder's and the chosen
    /// patient's own).
    pub(super) plans: Vec<super::plan_run::PlanChoice>,
    /// The plan chosen for the next session (`None`: stages by hand).
    pub(super) plan_choice: Option<usize>,
    /// The plan of the session running (or of the last one).
    pub(super) plan_run: Option<super::plan_run::PlanRun>,
    /// Telemetry of this frame for the plan (kept to reuse its room).
    pub(super) plan_buf: Vec<Telemetry>,
    /// The data folder's patients, the picker and the progress view (with `--data`).
    pub(super) folder: Option<super::patients::FolderView>,
}

/// How a session's registration in the data folder went: its file, and the index's name for
/// it or why it failed.
pub(super) type Registration = (PathBuf, Result<String, String>);

/// An impedance assessment made in the console (seed 002).
#[derive(Clone, Debug, PartialEq)]
pub struct AssessmentResult {
    /// The posture held, m.
    pub posture_m: Vec2,
    /// The estimate.
    pub fit: control_core::model::impedance::estimate::ImpedanceFit,
    /// The virtual patient's true impedance (simulator), to compare.
    pub truth: Option<control_core::model::impedance::EndpointImpedance>,
    /// The session it was recorded to.
    pub file: std::path::PathBuf,
}

impl TherapistApp {
    /// Sets the rounds of the eight pulses of the next assessment (1–50).
    pub fn set_assess_rounds(&mut self, rounds: u32) {
        self.assess_rounds = rounds.clamp(1, 50);
    }
}

/// The patient window's settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PatientWindow {
    /// Shown.
    pub open: bool,
    /// With the force feedback circle.
    pub force_feedback: bool,
    /// Full screen on monitor `monitor`.
    pub fullscreen: bool,
    /// Monitor index for full screen.
    pub monitor: usize,
}

/// Ticks per second from the telemetry.
#[derive(Clone, Copy, Debug, Default)]
pub struct RateMeter {
    window_start: Option<Instant>,
    count: u64,
    /// The last measured rate, Hz.
    pub hz: f64,
}

impl RateMeter {
    fn add(&mut self, n: u64) {
        let now = Instant::now();
        let start = *self.window_start.get_or_insert(now);
        self.count += n;
        let dt = now.duration_since(start).as_secs_f64();
        if dt >= 1.0 {
            self.hz = self.count as f64 / dt;
            self.count = 0;
            self.window_start = Some(now);
        }
    }
}

impl TherapistApp {
    /// A console, idle, with `cfg`.
    #[must_use]
    pub fn new(cfg: GuiConfig) -> Self {
        let protocol = cfg.protocol.clone();
        let dir = protocol.trajectory.movement_dir();
        let protocol_centre = protocol.trajectory.centre_m;
        Self {
            stage: Stage::Passive,
            duration_secs: 100.0,
            patient: cfg.patient.clone(),
            protocol,
            mode: Mode::Idle,
            ended: None,
            notice: None,
            latched: None,
            estop_idle: false,
            confirm_reset: false,
            traces: Traces::new(TRACE_CAPACITY, dir),
            trail: VecDeque::with_capacity(TRAIL_LEN),
            last: None,
            metrics: SegmentTracker::new(dir, 1.0 / cfg.robot.rate_hz),
            movements: control_core::session::movement::LiveMovements::new(
                dir,
                1.0 / cfg.robot.rate_hz,
                MOVEMENT_SAMPLES,
            ),
            lag: LoopStats::default(),
            lateness: LoopStats::default(),
            frame_times: LoopStats::default(),
            window_secs: 10.0,
            patient_window: PatientWindow::default(),
            rate: RateMeter::default(),
            note_text: String::new(),
            open_path: String::new(),
            assess_posture_m: protocol_centre,
            assessment: None,
            assess_rounds: control_core::model::impedance::perturbation::PerturbationPlan::standard().rounds,
            table_query: ('A', control_core::model::impedance::table::Condition::I, 85.0, 20.0),
            pending_assessment: None,
            registered: crossbeam_channel::bounded(16),
            plans: super::plan_run::plan_choices(
                cfg.data_dir.as_deref(),
                cfg.plan.clone(),
                Some(cfg.pseudonym.as_str()).filter(|p| !p.is_empty()),
            ),
            plan_choice: cfg.plan.as_ref().map(|_| 0),
            plan_run: None,
            plan_buf: Vec::new(),
            folder: cfg.data_dir.as_deref().map(|d| super::patients::FolderView::open(d, &cfg.pseudonym)),
            cfg,
        }
    }

    /// True while a session runs.
    #[must_use]
    pub const fn is_running(&self) -> bool {
        matches!(self.mode, Mode::Live(_))
    }

    /// The live session, if one runs.
    pub(super) fn live(&self) -> Option<&LiveSession> {
        match &self.mode {
            Mode::Live(live) => Some(live.as_ref()),
            Mode::Idle | Mode::Replay(_) => None,
        }
    }

    /// The latest impedance assessment made in this console.
    #[must_use]
    pub const fn assessment(&self) -> Option<&AssessmentResult> {
        self.assessment.as_ref()
    }

    /// The replay, if one is open.
    #[must_use]
    pub fn replay(&self) -> Option<&Replay> {
        match &self.mode {
            Mode::Replay(r) => Some(r.as_ref()),
            Mode::Idle | Mode::Live(_) => None,
        }
    }

    /// Takes the live session out (the console is idle after).
    pub(super) fn take_live(&mut self) -> Option<LiveSession> {
        match std::mem::replace(&mut self.mode, Mode::Idle) {
            Mode::Live(live) => Some(*live),
            other => {
                self.mode = other;
                None
            }
        }
    }

    /// Takes the replay out (the console is idle until it is put back).
    pub(super) fn take_replay(&mut self) -> Option<Box<Replay>> {
        match std::mem::replace(&mut self.mode, Mode::Idle) {
            Mode::Replay(r) => Some(r),
            other => {
                self.mode = other;
                None
            }
        }
    }

    /// The stage selected (the one in force, or the one the next session starts in).
    #[must_use]
    pub const fn stage(&self) -> Stage {
        self.stage
    }

    /// The newest telemetry from the control thread.
    #[must_use]
    pub const fn telemetry(&self) -> Option<&Telemetry> {
        self.last.as_ref()
    }

    /// The trip or emergency stop waiting for a reset.
    #[must_use]
    pub const fn latched(&self) -> Option<Trip> {
        self.latched
    }

    /// True while an emergency stop or trip is latched (start refused).
    #[must_use]
    pub const fn is_latched(&self) -> bool {
        self.latched.is_some() || self.estop_idle
    }

    /// Whether the patient window is open.
    #[must_use]
    pub const fn patient_window_open(&self) -> bool {
        self.patient_window.open
    }

    /// The last message shown to the therapist.
    #[must_use]
    pub const fn notice(&self) -> Option<&Notice> {
        self.notice.as_ref()
    }

    /// How the last session ended.
    #[must_use]
    pub const fn ended(&self) -> Option<&Ended> {
        self.ended.as_ref()
    }

    /// The protocol as edited.
    #[must_use]
    pub const fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    /// Sets the rolling window of the plots, s.
    pub const fn set_window_secs(&mut self, secs: f64) {
        self.window_secs = secs;
    }

    /// Sets the session duration, s (for the next session).
    pub const fn set_duration_secs(&mut self, secs: f64) {
        self.duration_secs = secs;
    }

    /// Telemetry lag statistics (control tick → frame).
    #[must_use]
    pub const fn lag_stats(&self) -> &LoopStats {
        &self.lag
    }

    /// Per-stage metrics of this session so far.
    #[must_use]
    pub fn segments(&self) -> Vec<SegmentMetrics> {
        self.metrics.segments()
    }

    /// The clinical metrics of the whole movements so far: this session's, or in a replay the
    /// recording's up to the playback position.
    #[must_use]
    pub fn movement_metrics(&self) -> Vec<control_core::session::movement::MovementMetrics> {
        match self.replay() {
            Some(r) => {
                r.movements.iter().filter(|m| m.start_secs + m.movement_time_secs <= r.t_secs).copied().collect()
            }
            None => self.movements.metrics().to_vec(),
        }
    }

    /// Per-frame work that does not draw: receive telemetry and events, send the heartbeat,
    /// notice a session that ended by itself. Called every frame (and by eframe while hidden).
    pub fn logic(&mut self) {
        self.poll_registrations();
        let Mode::Live(live) = &mut self.mode else { return };
        // (A replay is fed from `ui`, which knows the frame time.)
        let mut newest = None;
        let mut n = 0_u64;
        let plan_on = self.plan_run.is_some();
        let (traces, trail, metrics, lateness, plan_buf, movements) = (
            &mut self.traces,
            &mut self.trail,
            &mut self.metrics,
            &mut self.lateness,
            &mut self.plan_buf,
            &mut self.movements,
        );
        let events = live.drain(DRAIN_BUDGET, |t| {
            if plan_on {
                plan_buf.push(*t);
            }
            traces.push(&t.sample);
            metrics.push(&t.sample);
            movements.push(&t.sample);
            lateness.record(t.lateness_secs);
            if n.is_multiple_of(10) {
                if trail.len() == TRAIL_LEN {
                    trail.pop_front();
                }
                trail.push_back(t.sample.tip_m);
            }
            n += 1;
            newest = Some(*t);
        });
        self.rate.add(n);
        if let Some(t) = newest {
            self.lag.record(live.clock_secs() - t.clock_secs);
            self.last = Some(t);
        }
        live.send(RuntimeCommand::Heartbeat);
        for e in events {
            self.on_event(&e);
        }
        if plan_on {
            let buf = std::mem::take(&mut self.plan_buf);
            self.drive_plan(&buf);
            self.plan_buf = buf;
            self.plan_buf.clear();
        }
        if self.live().is_some_and(LiveSession::finished) {
            self.finish(StopReason::DurationReached);
        }
    }

    fn on_event(&mut self, e: &LoopEvent) {
        match *e {
            LoopEvent::Tripped(t) => {
                self.latched = Some(t);
                self.notice = Some(Notice::Error(format!("{}: {}", t.cause().plain_words(), t.detail())));
            }
            LoopEvent::Reset { .. } => self.latched = None,
            LoopEvent::StageChanged { .. }
            | LoopEvent::ParameterChanged { .. }
            | LoopEvent::Paused { .. }
            | LoopEvent::Resumed { .. }
            | LoopEvent::Approach(_) => {}
        }
    }

    /// The session setup the console would start now.
    ///
    /// # Errors
    /// An unknown virtual patient.
    pub fn setup(&self) -> Result<SessionSetup> {
        Ok(SessionSetup {
            robot: self.cfg.robot.clone(),
            protocol: self.protocol.clone(),
            patient: PatientConfig::builtin(&self.patient)?,
            stage: self.stage,
            duration_secs: self.duration_secs,
            seed: self.cfg.seed,
            patient_pseudonym: self.cfg.pseudonym.clone(),
            faults: Vec::new(),
        })
    }

    /// Shows recorded samples as if they had just arrived (a benchmark, a snapshot, a replay):
    /// traces, trail, metrics and the latest state, with the given stiffness.
    pub fn show_samples(&mut self, samples: &[control_core::session::Sample], control_stiffness: control_core::Mat2) {
        for (i, s) in samples.iter().enumerate() {
            self.push_recorded(s, i, true);
        }
        if let Some(s) = samples.last() {
            self.set_last_recorded(s, control_stiffness, self.protocol.mech_stiffness_n_per_m);
        }
    }

    /// Empties the traces, the trail and the metrics for data along `movement_dir` sampled
    /// every `dt_secs` (a new session, a replay, a seek backwards).
    pub(super) fn clear_views(&mut self, movement_dir: control_core::Vec2, dt_secs: f64) {
        self.traces.clear(movement_dir);
        self.trail.clear();
        self.metrics = SegmentTracker::new(movement_dir, dt_secs);
        self.movements = control_core::session::movement::LiveMovements::new(movement_dir, dt_secs, MOVEMENT_SAMPLES);
    }

    pub(super) fn push_recorded(&mut self, s: &control_core::session::Sample, i: usize, to_metrics: bool) {
        self.traces.push(s);
        if to_metrics {
            self.metrics.push(s);
        }
        if i.is_multiple_of(10) {
            if self.trail.len() == TRAIL_LEN {
                self.trail.pop_front();
            }
            self.trail.push_back(s.tip_m);
        }
    }

    pub(super) fn set_last_recorded(&mut self, s: &control_core::session::Sample, k: control_core::Mat2, mech: f64) {
        self.last = Some(Telemetry {
            sample: *s,
            lateness_secs: 0.0,
            clock_secs: 0.0,
            control_stiffness_n_per_m: k,
            mech_stiffness_n_per_m: mech,
            stage_blend: 1.0,
            approach: None,
            paused: false,
            trip: None,
            missed_periods: 0,
            overruns: 0,
            dropped_events: 0,
            dropped_samples: 0,
        });
    }

    /// CPU time per frame so far.
    #[must_use]
    pub const fn frame_stats(&self) -> &LoopStats {
        &self.frame_times
    }

    /// Stops any running session (window closing).
    pub fn shutdown(&mut self) {
        self.finish(StopReason::ConsoleClosed);
    }
}

impl Drop for TherapistApp {
    fn drop(&mut self) {
        // Never lose a recording: a console that goes away saves its session.
        self.shutdown();
    }
}
