//! The console's session: the mode it is in (idle, a live session, a replay), the protocol as
//! edited, the data the views read (traces, trail, metrics, the latest telemetry), the plans and
//! the data folder, and the per-frame work that feeds them. The views read it; only the
//! console's one handler changes it, through the actions in `live` (start, stop, stage, safety,
//! notes), `assess`, `playback`, `plan`, `folder` and `edit`, each returning an
//! [`Outcome`](super::notice::Outcome).

mod assess;
mod edit;
mod folder;
mod live;
mod patients;
mod plan;
mod plans;
mod playback;

pub use folder::FolderView;
pub use plans::{PlanChoice, clock_text};

use super::config::GuiConfig;
use super::notice::{Notice, Refusal};
use super::replay::Replay;
use super::traces::Traces;
use crate::live::{Ended, LiveSession, StopReason};
use anyhow::Result;
use control_core::Vec2;
use control_core::config::{PatientConfig, Protocol};
use control_core::model::impedance::perturbation::PerturbationPlan;
use control_core::model::stage::Stage;
use control_core::runtime::safety::Trip;
use control_core::runtime::{LoopEvent, LoopStats, RuntimeCommand, Telemetry};
use control_core::session::metrics::{SegmentMetrics, SegmentTracker};
use control_core::session::movement::{LiveMovements, MovementMetrics};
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

/// What the console is doing: at most one session, live or replayed.
enum Mode {
    /// Neither: ready to start a session or open a recording.
    Idle,
    /// A live session runs (boxed, like the replay: the idle console stays small).
    Live(Box<LiveSession>),
    /// A saved session is replayed.
    Replay(Box<Replay>),
}

/// How a session's registration in the data folder went: its file, and the index's name for
/// it or why it failed.
type Registration = (PathBuf, Result<String, String>);

/// The console's session and everything the views read.
pub struct Session {
    cfg: GuiConfig,
    /// The protocol as edited (applied to the next session, and live edits to this one).
    protocol: Protocol,
    stage: Stage,
    duration_secs: f64,
    patient: String,
    /// Idle, live or replaying.
    mode: Mode,
    ended: Option<Ended>,
    notice: Option<Notice>,
    /// A trip (or an emergency stop) waiting for a reset; start is refused until then.
    latched: Option<Trip>,
    /// An emergency stop pressed with no session running (latched the same way).
    estop_idle: bool,
    traces: Traces,
    trail: VecDeque<Vec2>,
    last: Option<Telemetry>,
    metrics: SegmentTracker,
    /// The clinical metrics of this session's whole movements, scored as each ends.
    movements: LiveMovements,
    /// Telemetry lag from the control tick to the frame that drew it.
    lag: LoopStats,
    /// Period error of the control loop, from the telemetry.
    lateness: LoopStats,
    rate: RateMeter,
    /// The latest impedance assessment made here.
    assessment: Option<AssessmentResult>,
    /// An assessment running over the device link: its pulses and posture, fitted when the
    /// session ends.
    pending_assessment: Option<(PerturbationPlan, Vec2)>,
    /// Registrations in the data folder, done on their own thread: each sends the session's
    /// file and the index's name for it (or why it failed) back here.
    registered: (crossbeam_channel::Sender<Registration>, crossbeam_channel::Receiver<Registration>),
    /// The plans offered, the one chosen, the one running and this frame's telemetry for it.
    plans: plans::Plans,
    /// The data folder's patients and the chosen one's progress (with `--data`).
    folder: Option<FolderView>,
}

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
    pub file: PathBuf,
}

/// Ticks per second from the telemetry.
#[derive(Clone, Copy, Debug, Default)]
struct RateMeter {
    window_start: Option<Instant>,
    count: u64,
    /// The last measured rate, Hz.
    hz: f64,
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

impl Session {
    /// A session, idle, with `cfg`.
    pub fn new(cfg: GuiConfig) -> Self {
        let protocol = cfg.protocol.clone();
        let dir = protocol.trajectory.movement_dir();
        let dt_secs = 1.0 / cfg.robot.rate_hz;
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
            traces: Traces::new(TRACE_CAPACITY, dir),
            trail: VecDeque::with_capacity(TRAIL_LEN),
            last: None,
            metrics: SegmentTracker::new(dir, dt_secs),
            movements: LiveMovements::new(dir, dt_secs, MOVEMENT_SAMPLES),
            lag: LoopStats::default(),
            lateness: LoopStats::default(),
            rate: RateMeter::default(),
            assessment: None,
            pending_assessment: None,
            registered: crossbeam_channel::bounded(16),
            plans: plans::Plans::new(&cfg),
            folder: cfg.data_dir.as_deref().map(|d| FolderView::open(d, &cfg.pseudonym)),
            cfg,
        }
    }

    /// Shows `r` as an error notice: the one place an error reaches the therapist.
    pub fn report(&mut self, r: Refusal) {
        self.notice = Some(Notice::Error(r.0));
    }

    /// Shows `text` as information.
    fn inform(&mut self, text: String) {
        self.notice = Some(Notice::Info(text));
    }

    /// How the console started.
    pub const fn cfg(&self) -> &GuiConfig {
        &self.cfg
    }

    /// True while a session runs.
    pub const fn is_running(&self) -> bool {
        matches!(self.mode, Mode::Live(_))
    }

    /// The live session, if one runs.
    pub fn live(&self) -> Option<&LiveSession> {
        match &self.mode {
            Mode::Live(live) => Some(live.as_ref()),
            Mode::Idle | Mode::Replay(_) => None,
        }
    }

    /// The replay, if one is open.
    pub fn replay(&self) -> Option<&Replay> {
        match &self.mode {
            Mode::Replay(r) => Some(r.as_ref()),
            Mode::Idle | Mode::Live(_) => None,
        }
    }

    /// Takes the live session out (the console is idle after).
    fn take_live(&mut self) -> Option<LiveSession> {
        match std::mem::replace(&mut self.mode, Mode::Idle) {
            Mode::Live(live) => Some(*live),
            other => {
                self.mode = other;
                None
            }
        }
    }

    /// The latest impedance assessment made in this console.
    pub const fn assessment(&self) -> Option<&AssessmentResult> {
        self.assessment.as_ref()
    }

    /// The stage selected (the one in force, or the one the next session starts in).
    pub const fn stage(&self) -> Stage {
        self.stage
    }

    /// The newest telemetry from the control thread (or the replay's latest sample).
    pub const fn telemetry(&self) -> Option<&Telemetry> {
        self.last.as_ref()
    }

    /// The trip or emergency stop waiting for a reset.
    pub const fn latched(&self) -> Option<Trip> {
        self.latched
    }

    /// True while an emergency stop pressed with no session running is latched.
    pub const fn estop_idle(&self) -> bool {
        self.estop_idle
    }

    /// True while an emergency stop or trip is latched (start refused).
    pub const fn is_latched(&self) -> bool {
        self.latched.is_some() || self.estop_idle
    }

    /// True while the running session is paused.
    pub fn is_paused(&self) -> bool {
        self.last.is_some_and(|t| t.paused)
    }

    /// The last message shown to the therapist.
    pub const fn notice(&self) -> Option<&Notice> {
        self.notice.as_ref()
    }

    /// How the last session ended.
    pub const fn ended(&self) -> Option<&Ended> {
        self.ended.as_ref()
    }

    /// The protocol as edited.
    pub const fn protocol(&self) -> &Protocol {
        &self.protocol
    }

    /// The session duration for the next session, s.
    pub const fn duration_secs(&self) -> f64 {
        self.duration_secs
    }

    /// The virtual patient of the next session.
    pub fn patient(&self) -> &str {
        &self.patient
    }

    /// The plotted series.
    pub const fn traces(&self) -> &Traces {
        &self.traces
    }

    /// The hand's recent path, oldest first.
    pub const fn trail(&self) -> &VecDeque<Vec2> {
        &self.trail
    }

    /// Telemetry lag statistics (control tick → frame).
    pub const fn lag_stats(&self) -> &LoopStats {
        &self.lag
    }

    /// Period error of the control loop.
    pub const fn lateness_stats(&self) -> &LoopStats {
        &self.lateness
    }

    /// The loop's rate from the telemetry, Hz.
    pub const fn rate_hz(&self) -> f64 {
        self.rate.hz
    }

    /// The data folder's view (with `--data`).
    pub const fn folder(&self) -> Option<&FolderView> {
        self.folder.as_ref()
    }

    /// True when a data folder is open and no patient is chosen in it.
    pub fn needs_patient(&self) -> bool {
        self.folder.as_ref().is_some_and(|f| f.chosen().is_none())
    }

    /// Per-stage metrics of this session so far.
    pub fn segments(&self) -> Vec<SegmentMetrics> {
        self.metrics.segments()
    }

    /// The clinical metrics of the whole movements so far: this session's, or in a replay the
    /// recording's up to the playback position.
    pub fn movement_metrics(&self) -> Vec<MovementMetrics> {
        match self.replay() {
            Some(r) => {
                r.movements.iter().filter(|m| m.start_secs + m.movement_time_secs <= r.t_secs).copied().collect()
            }
            None => self.movements.metrics().to_vec(),
        }
    }

    /// Per-frame work that does not draw: receive telemetry and events, send the heartbeat,
    /// notice a session that ended by itself.
    pub fn logic(&mut self) {
        self.poll_registrations();
        let Mode::Live(live) = &mut self.mode else { return };
        // (A replay is fed from the console's `ui`, which knows the frame time.)
        let mut newest = None;
        let mut n = 0_u64;
        let plan_on = self.plans.running();
        let (traces, trail, metrics, lateness, movements) =
            (&mut self.traces, &mut self.trail, &mut self.metrics, &mut self.lateness, &mut self.movements);
        let plan_buf = self.plans.buffer();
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
            self.drive_plan_buffer();
        }
        if self.live().is_some_and(LiveSession::finished) {
            self.finish(StopReason::DurationReached);
        }
    }

    fn on_event(&mut self, e: &LoopEvent) {
        match *e {
            LoopEvent::Tripped(t) => {
                self.latched = Some(t);
                self.report(Refusal(format!("{}: {}", t.cause().plain_words(), t.detail())));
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
            self.push_recorded(s, i);
        }
        if let Some(s) = samples.last() {
            self.set_last_recorded(s, control_stiffness, self.protocol.mech_stiffness_n_per_m);
        }
    }

    /// Empties the traces, the trail and the metrics for data along `movement_dir` sampled
    /// every `dt_secs` (a new session, a replay, a seek backwards).
    fn clear_views(&mut self, movement_dir: Vec2, dt_secs: f64) {
        self.traces.clear(movement_dir);
        self.trail.clear();
        self.metrics = SegmentTracker::new(movement_dir, dt_secs);
        self.movements = LiveMovements::new(movement_dir, dt_secs, MOVEMENT_SAMPLES);
    }

    /// The views as a new live session starts them.
    fn clear_for_live(&mut self) {
        let dir = self.protocol.trajectory.movement_dir();
        self.clear_views(dir, 1.0 / self.cfg.robot.rate_hz);
        self.last = None;
        self.ended = None;
    }

    fn push_recorded(&mut self, s: &control_core::session::Sample, i: usize) {
        self.traces.push(s);
        self.metrics.push(s);
        if i.is_multiple_of(10) {
            if self.trail.len() == TRAIL_LEN {
                self.trail.pop_front();
            }
            self.trail.push_back(s.tip_m);
        }
    }

    fn set_last_recorded(&mut self, s: &control_core::session::Sample, k: control_core::Mat2, mech: f64) {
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

    /// Stops any running session (window closing, a signal).
    pub fn shutdown(&mut self, reason: StopReason) {
        self.finish(reason);
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Never lose a recording: a console that goes away saves its session.
        self.finish(StopReason::ConsoleClosed);
    }
}
