//! The therapist console's state and logic: the session it drives, the parameters, the data it
//! keeps for its views, and the actions (start, pause, stop, stage, emergency stop, reset). The
//! drawing is in `panels`; both work on [`TherapistApp`].

use super::traces::Traces;
use crate::live::{DeviceChoice, Driver, Ended, LiveSession, LiveStart, StopReason, session_path};
use anyhow::Result;
use control_core::Vec2;
use control_core::config::{PatientConfig, Protocol, RobotConfig};
use control_core::control::stage::Stage;
use control_core::runtime::safety::Trip;
use control_core::runtime::{LoopEvent, LoopStats, RuntimeCommand, Telemetry};
use control_core::session::metrics::{SegmentMetrics, SegmentTracker};
use control_core::session::runner::SessionSetup;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Samples the traces keep: 60 s at 1 kHz.
pub const TRACE_CAPACITY: usize = 60_000;
/// Trail of the hand cursor, samples (1.5 s at 1 kHz, every 10th kept).
/// Trail points, one every 10 ms: 4 s of the hand's path.
const TRAIL_LEN: usize = 400;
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

/// The console.
pub struct TherapistApp {
    pub(super) cfg: GuiConfig,
    /// The protocol as edited (applied to the next session, and live edits to this one).
    pub(super) protocol: Protocol,
    pub(super) stage: Stage,
    pub(super) duration_secs: f64,
    pub(super) patient: String,
    pub(super) live: Option<LiveSession>,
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
    /// A saved session being replayed (instead of a live one).
    pub(super) replay: Option<super::replay::Replay>,
    /// The path typed into File → Open.
    pub(super) open_path: String,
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
        Self {
            stage: Stage::Passive,
            duration_secs: 100.0,
            patient: cfg.patient.clone(),
            protocol,
            live: None,
            ended: None,
            notice: None,
            latched: None,
            estop_idle: false,
            confirm_reset: false,
            traces: Traces::new(TRACE_CAPACITY, dir),
            trail: VecDeque::with_capacity(TRAIL_LEN),
            last: None,
            metrics: SegmentTracker::new(dir, 1.0 / cfg.robot.rate_hz),
            lag: LoopStats::default(),
            lateness: LoopStats::default(),
            frame_times: LoopStats::default(),
            window_secs: 10.0,
            patient_window: PatientWindow::default(),
            rate: RateMeter::default(),
            note_text: String::new(),
            replay: None,
            open_path: String::new(),
            cfg,
        }
    }

    /// True while a session runs.
    #[must_use]
    pub const fn is_running(&self) -> bool {
        self.live.is_some()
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

    /// Per-frame work that does not draw: receive telemetry and events, send the heartbeat,
    /// notice a session that ended by itself. Called every frame (and by eframe while hidden).
    pub fn logic(&mut self) {
        let Some(live) = self.live.as_mut() else { return };
        // (A replay is fed from `ui`, which knows the frame time.)
        let mut newest = None;
        let mut n = 0_u64;
        let (traces, trail, metrics, lateness) =
            (&mut self.traces, &mut self.trail, &mut self.metrics, &mut self.lateness);
        let events = live.drain(DRAIN_BUDGET, |t| {
            traces.push(&t.sample);
            metrics.push(&t.sample);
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
        if self.live.as_ref().is_some_and(LiveSession::finished) {
            self.finish(StopReason::DurationReached);
        }
    }

    fn on_event(&mut self, e: &LoopEvent) {
        match *e {
            LoopEvent::Tripped(t) => {
                self.latched = Some(t);
                self.notice = Some(Notice::Error(format!("{}: {}", t.cause.plain_words(), t.detail())));
            }
            LoopEvent::Reset { .. } => self.latched = None,
            LoopEvent::StageChanged { .. }
            | LoopEvent::ParameterChanged { .. }
            | LoopEvent::Paused { .. }
            | LoopEvent::Resumed { .. } => {}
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

    /// Starts a session (refused while a trip is latched or one already runs).
    pub fn start(&mut self) {
        if self.live.is_some() {
            return;
        }
        if self.replay.is_some() {
            self.close_replay();
        }
        if self.is_latched() {
            self.notice = Some(Notice::Error("Start refused: reset the safety trip first.".into()));
            return;
        }
        let out = session_path(&self.cfg.sessions_dir, &self.cfg.pseudonym);
        let how = LiveStart { device: &self.cfg.device, out: &out, driver: Driver::Console, device_name: None };
        match self.setup().and_then(|s| LiveSession::start(&s, &how)) {
            Ok(live) => {
                let dir = self.protocol.trajectory.movement_dir();
                self.clear_views(dir, 1.0 / self.cfg.robot.rate_hz);
                self.last = None;
                self.lag = LoopStats::default();
                self.lateness = LoopStats::default();
                self.ended = None;
                self.notice = Some(Notice::Info(format!("Recording to {}", out.display())));
                self.live = Some(live);
            }
            Err(e) => self.notice = Some(Notice::Error(format!("Cannot start: {e:#}"))),
        }
    }

    /// Pauses or resumes the running session.
    pub fn toggle_pause(&mut self) {
        if self.is_latched() {
            return;
        }
        let paused = self.last.is_some_and(|t| t.paused);
        if let Some(live) = &self.live {
            live.send(if paused { RuntimeCommand::Resume } else { RuntimeCommand::Pause });
        }
    }

    /// Stops the running session and saves it.
    pub fn stop(&mut self) {
        self.finish(StopReason::Therapist);
    }

    fn finish(&mut self, reason: StopReason) {
        let Some(live) = self.live.take() else { return };
        // The last messages before the loop ended.
        let mut live = live;
        let (traces, metrics) = (&mut self.traces, &mut self.metrics);
        let _ = live.drain(Duration::from_millis(50), |t| {
            traces.push(&t.sample);
            metrics.push(&t.sample);
        });
        match live.stop(reason) {
            Ok(ended) => {
                self.notice = Some(Notice::Info(format!(
                    "Saved {} ({} samples, {})",
                    ended.out.display(),
                    ended.samples,
                    reason
                )));
                if let Some(t) = ended.report.trip {
                    self.latched = Some(t);
                }
                self.ended = Some(ended);
            }
            Err(e) => self.notice = Some(Notice::Error(format!("Saving failed: {e:#}"))),
        }
    }

    /// Selects a stage: at once (bumpless) in a running session, or for the next one.
    pub fn select_stage(&mut self, stage: Stage) {
        if self.replay.is_some() {
            return; // a recording's stages are what they were
        }
        self.stage = stage;
        if let Some(live) = &self.live {
            live.send(RuntimeCommand::SetStage(stage));
        }
    }

    /// The emergency stop: latches in the control loop within one tick (or in the console when
    /// idle); start is refused until a confirmed reset.
    pub fn emergency_stop(&mut self) {
        match &self.live {
            Some(live) => {
                live.send(RuntimeCommand::EmergencyStop);
            }
            None => self.estop_idle = true,
        }
        if self.latched.is_none() {
            self.notice = Some(Notice::Error("EMERGENCY STOP: the robot is in its safe state.".into()));
        }
    }

    /// Asks for the reset confirmation.
    pub const fn request_reset(&mut self) {
        self.confirm_reset = true;
    }

    /// The confirmed reset: clears the latch here and in the control loop.
    pub fn confirm_reset(&mut self) {
        self.confirm_reset = false;
        self.estop_idle = false;
        self.latched = None;
        if let Some(live) = &self.live {
            live.send(RuntimeCommand::Reset);
        }
        self.notice = Some(Notice::Info("Safety trip reset.".into()));
    }

    /// Sends a parameter change to the running session (the protocol is already updated).
    pub(super) fn send(&self, cmd: RuntimeCommand) {
        if let Some(live) = &self.live {
            live.send(cmd);
        }
    }

    /// Adds a therapist note to the running session.
    pub fn add_note(&mut self, text: &str) {
        let t = self.last.map_or(0.0, |t| t.sample.t_secs);
        if let Some(live) = self.live.as_mut() {
            live.note(t, text);
        }
    }

    /// Opens or closes the patient window.
    pub const fn set_patient_window(&mut self, open: bool) {
        self.patient_window.open = open;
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
    fn clear_views(&mut self, movement_dir: control_core::Vec2, dt_secs: f64) {
        self.traces.clear(movement_dir);
        self.trail.clear();
        self.metrics = SegmentTracker::new(movement_dir, dt_secs);
    }

    fn push_recorded(&mut self, s: &control_core::session::Sample, i: usize, to_metrics: bool) {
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

    fn set_last_recorded(&mut self, s: &control_core::session::Sample, k: control_core::Mat2, mech: f64) {
        self.last = Some(Telemetry {
            sample: *s,
            lateness_secs: 0.0,
            clock_secs: 0.0,
            control_stiffness_n_per_m: k,
            mech_stiffness_n_per_m: mech,
            stage_blend: 1.0,
            paused: false,
            trip: None,
            missed_periods: 0,
            overruns: 0,
        });
    }

    /// Opens a saved session for replay (refused while a live session runs).
    pub fn open_replay(&mut self, path: &std::path::Path) {
        if self.live.is_some() {
            self.notice = Some(Notice::Error("Stop the live session before opening a recording.".into()));
            return;
        }
        match crate::disk::files::load_session(path) {
            Ok(session) => {
                let dir = session.header.protocol.trajectory.movement_dir();
                self.clear_views(dir, session.header.dt_secs);
                self.last = None;
                self.protocol = session.header.protocol.clone();
                self.notice = Some(Notice::Info(format!("Replaying {}", path.display())));
                self.replay = Some(super::replay::Replay::new(path.to_owned(), session));
            }
            Err(e) => self.notice = Some(Notice::Error(format!("Cannot open: {e:#}"))),
        }
    }

    /// The replay, if one is open.
    #[must_use]
    pub const fn replay(&self) -> Option<&super::replay::Replay> {
        self.replay.as_ref()
    }

    /// Closes the replay; the console is ready for a live session again.
    pub fn close_replay(&mut self) {
        self.replay = None;
        self.last = None;
        self.protocol = self.cfg.protocol.clone();
        self.clear_views(self.protocol.trajectory.movement_dir(), 1.0 / self.cfg.robot.rate_hz);
    }

    /// Plays or pauses the replay.
    pub fn toggle_replay(&mut self) {
        if let Some(r) = self.replay.as_mut() {
            r.playing = !r.playing;
        }
    }

    /// Sets the replay speed (0.25–8).
    pub fn set_replay_speed(&mut self, speed: f64) {
        if let Some(r) = self.replay.as_mut() {
            r.speed = speed.clamp(0.25, 8.0);
        }
    }

    /// Moves the replay to `t_secs`; the views show the data up to there.
    pub fn seek(&mut self, t_secs: f64) {
        let Some(mut r) = self.replay.take() else { return };
        let (t0, t1) = r.span_secs();
        let t = t_secs.clamp(t0, t1);
        if t < r.t_secs {
            let dir = r.session.header.protocol.trajectory.movement_dir();
            self.clear_views(dir, r.session.header.dt_secs);
            let upto = r.index_after(t);
            let from = r.index_after(t - super::app::TRACE_CAPACITY as f64 * r.session.header.dt_secs);
            for s in &r.session.samples[..from] {
                self.metrics.push(s);
            }
            for (i, s) in r.session.samples[from..upto].iter().enumerate() {
                self.push_recorded(s, i, true);
            }
            r.next = upto;
        }
        r.t_secs = t;
        self.replay = Some(r);
        self.replay_logic(0.0);
    }

    /// Advances the replay by `dt_secs` of wall time and feeds the views.
    pub(super) fn replay_logic(&mut self, dt_secs: f64) {
        let Some(mut r) = self.replay.take() else { return };
        let (_, end) = r.span_secs();
        if r.playing {
            r.t_secs = (r.t_secs + dt_secs * r.speed).min(end);
            if r.t_secs >= end {
                r.playing = false;
            }
        }
        let upto = r.index_after(r.t_secs);
        for i in r.next..upto {
            let s = r.session.samples[i];
            self.push_recorded(&s, i, true);
        }
        r.next = r.next.max(upto);
        if upto > 0 {
            let s = r.session.samples[upto - 1];
            let k = r.control_stiffness(upto - 1);
            self.set_last_recorded(&s, k, r.session.header.protocol.mech_stiffness_n_per_m);
        }
        self.replay = Some(r);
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
