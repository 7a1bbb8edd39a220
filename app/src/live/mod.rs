//! A live session: the control thread (`tonus-control`, the runtime's `ControlLoop` over the
//! simulator or the UDP device link) and the recorder thread (`tonus-recorder`, writing every
//! sample to the session file). The one session start of the console and of `tonus run`; the
//! loop benchmark builds its loop here too. The caller talks to the threads only through bounded
//! channels: commands in with `try_send`, telemetry and events out, drained with `try_recv` for
//! a bounded time. Nothing here blocks the control thread.

pub mod events;

use crate::disk::dates::unix_now;
use crate::disk::files::SessionFile;
use crate::live::events::EventLog;
use anyhow::{Context, Result};
use control_core::control::controller::Controller;
use control_core::device::Device;
use control_core::device::link::UdpDevice;
use control_core::runtime::safety::SafetySupervisor;
use control_core::runtime::tick::TickCore;
use control_core::runtime::{
    Clock, ControlLoop, LoopChannels, LoopEvent, LoopReport, LoopSettings, MonotonicClock, OnTrip, Priority,
    RuntimeCommand, Telemetry, request_realtime_priority,
};
use control_core::session::runner::SessionSetup;
use control_core::session::{Event, Sample};
use crossbeam_channel::{Receiver, Sender, TryRecvError, bounded};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Telemetry the console can fall behind by before messages are dropped (8 s at 1 kHz).
pub const TELEMETRY_CAPACITY: usize = 8192;
/// Samples the recorder can fall behind by before they are dropped (16 s at 1 kHz).
const SAMPLE_CAPACITY: usize = 16_384;
/// Events in flight from the control thread, and from the caller to the recorder.
const EVENT_CAPACITY: usize = 1024;

/// Where the robot is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DeviceChoice {
    /// The built-in simulator, in real time.
    Simulator,
    /// A robot (or `tonus emulate`) over the UDP device link.
    Udp(SocketAddr),
}

impl DeviceChoice {
    /// How the status bar names it.
    #[must_use]
    pub fn label(&self) -> String {
        match self {
            Self::Simulator => "simulator".into(),
            Self::Udp(a) => format!("udp://{a}"),
        }
    }
}

/// Who drives a live session: what a trip does, and whether the loop must hear heartbeats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Driver {
    /// The therapist console: it drains the telemetry for its views and sends heartbeats (the
    /// loop trips without them); a trip latches and the loop runs on until a reset or a stop.
    Console,
    /// `tonus run`: nobody watches the telemetry and no heartbeats come; a trip ends the
    /// session.
    Command,
}

impl Driver {
    /// Commands that can wait for the loop.
    const fn command_capacity(self) -> usize {
        match self {
            Self::Console => 256,
            Self::Command => 64,
        }
    }

    /// Telemetry that can wait for the driver (a command line reads none of it).
    const fn telemetry_capacity(self) -> usize {
        match self {
            Self::Console => TELEMETRY_CAPACITY,
            Self::Command => 1,
        }
    }
}

/// How a live session starts: on which device, recording where, driven by whom.
#[derive(Clone, Copy, Debug)]
pub struct LiveStart<'a> {
    /// The robot.
    pub device: &'a DeviceChoice,
    /// The session file to create.
    pub out: &'a Path,
    /// The console or `tonus run`.
    pub driver: Driver,
    /// The device link as the session file names it, when not [`DeviceChoice::label`]
    /// (`tonus run` keeps its `--device` as typed).
    pub device_name: Option<&'a str>,
}

/// Why a session is stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The planned duration was reached: the loop ended by itself.
    DurationReached,
    /// `tonus run` got SIGINT or SIGTERM.
    Interrupted,
    /// The therapist pressed Stop.
    Therapist,
    /// The console was closed.
    ConsoleClosed,
    /// The therapy plan's last block ended (the console).
    PlanFinished,
}

impl StopReason {
    /// The reason as the `Ended` event and the console say it.
    #[must_use]
    pub const fn text(self) -> &'static str {
        match self {
            Self::DurationReached => "duration reached",
            Self::Interrupted => "interrupted",
            Self::Therapist => "stopped by the therapist",
            Self::ConsoleClosed => "console closed",
            Self::PlanFinished => "plan finished",
        }
    }

    /// Whether a trip latched at the end names the end instead (`safety trip: force_limit`):
    /// it does unless a person chose to stop.
    const fn yields_to_trip(self) -> bool {
        matches!(self, Self::DurationReached | Self::Interrupted | Self::PlanFinished)
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.text())
    }
}

/// How a session ended.
#[derive(Clone, Debug)]
pub struct Ended {
    /// The file it was saved to.
    pub out: PathBuf,
    /// The loop's report.
    pub report: LoopReport,
    /// Whether the control thread got real-time priority.
    pub priority: Priority,
    /// The events recorded.
    pub events: Vec<Event>,
    /// Samples written.
    pub samples: u64,
    /// The recording failed (a full disk, …): why, with what was kept. The recorder stopped
    /// the loop at once when it failed — the normal safe stop — so the session is shorter than
    /// asked.
    pub recording_error: Option<String>,
}

/// Why a session without the approach is refused on a device link.
pub const NO_APPROACH_ON_A_DEVICE: &str = "--no-approach (a protocol's no_approach) is for the simulator only: on a \
     device the robot always brings the patient's hand to the stage's path first, at the protocol's approach speed, \
     instead of jumping the target up to 150 mm away (use --device sim to reproduce seed 001's start)";

/// A running session.
pub struct LiveSession {
    commands: Sender<RuntimeCommand>,
    telemetry: Receiver<Telemetry>,
    events: Receiver<LoopEvent>,
    control: Option<JoinHandle<(LoopReport, Priority)>>,
    /// Events to the recorder, as they happen.
    recorder_events: Sender<Event>,
    recorder: Option<JoinHandle<Recorded>>,
    log: EventLog,
    clock: MonotonicClock,
    out: PathBuf,
    started: Instant,
    disconnected: bool,
    /// Events the recorder could not take at once, written at the end.
    unsent: Vec<Event>,
}

impl LiveSession {
    /// Starts the control and recorder threads for `setup` as `how` says.
    ///
    /// # Errors
    /// A setup the runner refuses (path, stiffness, duration), an unreachable device, a file
    /// that cannot be created, or a thread that cannot be started.
    pub fn start(setup: &SessionSetup, how: &LiveStart<'_>) -> Result<Self> {
        let clock = MonotonicClock::new();
        let (cmd_tx, cmd_rx) = bounded(how.driver.command_capacity());
        let (tel_tx, tel_rx) = bounded(how.driver.telemetry_capacity());
        let (sample_tx, sample_rx) = bounded::<Sample>(SAMPLE_CAPACITY);
        let (event_tx, event_rx) = bounded(EVENT_CAPACITY);
        let channels = LoopChannels { commands: cmd_rx, telemetry: tel_tx, samples: Some(sample_tx), events: event_tx };
        let mut header = setup.header();
        header.started_unix_secs = unix_now();
        // The file is created once the device is ready and before the loop runs, so neither a
        // failed connection leaves a file nor a failed file leaves the robot running.
        let (file, control) = match how.device {
            DeviceChoice::Simulator => {
                let core = setup.sim_core().context("cannot start the session")?;
                let file = SessionFile::create(how.out, &header)?;
                (file, spawn_control(control_loop(core, clock, setup, how.driver, channels))?)
            }
            DeviceChoice::Udp(peer) => {
                if setup.protocol.no_approach {
                    anyhow::bail!("{NO_APPROACH_ON_A_DEVICE}");
                }
                let core = udp_core(setup, *peer)?;
                header.device = how.device_name.map_or_else(|| how.device.label(), str::to_owned);
                header.patient = None;
                let file = SessionFile::create(how.out, &header)?;
                (file, spawn_control(control_loop(core, clock, setup, how.driver, channels))?)
            }
        };
        let (rec_event_tx, rec_event_rx) = bounded::<Event>(EVENT_CAPACITY);
        let recorder = spawn_recorder(file, sample_rx, rec_event_rx, cmd_tx.clone())?;
        if how.driver == Driver::Console {
            // The console is attached: from now on it must send heartbeats.
            let _ = cmd_tx.try_send(RuntimeCommand::RequireHeartbeat);
        }
        Ok(Self {
            commands: cmd_tx,
            telemetry: tel_rx,
            events: event_rx,
            control: Some(control),
            recorder_events: rec_event_tx,
            recorder: Some(recorder),
            log: EventLog::new(setup.stage, setup.protocol.stage_stiffness, setup.protocol.stage_ramp_secs),
            clock,
            out: how.out.to_owned(),
            started: Instant::now(),
            disconnected: false,
            unsent: Vec::new(),
        })
    }

    /// Sends a command without waiting; a command the loop cannot take (its queue is full or
    /// it has ended) is dropped — the next heartbeat or edit will follow.
    pub fn send(&self, cmd: RuntimeCommand) {
        let _ = self.commands.try_send(cmd);
    }

    /// Receives telemetry for at most `budget` (or until none is waiting), handing each message
    /// to `sink`; then the events, which go to the log and are returned.
    pub fn drain(&mut self, budget: Duration, mut sink: impl FnMut(&Telemetry)) -> Vec<LoopEvent> {
        let until = Instant::now() + budget;
        loop {
            match self.telemetry.try_recv() {
                Ok(t) => sink(&t),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    self.disconnected = true;
                    break;
                }
            }
            if Instant::now() >= until {
                break;
            }
        }
        let new: Vec<LoopEvent> = self.events.try_iter().collect();
        for e in &new {
            self.log.push(e);
        }
        self.record_new_events();
        new
    }

    /// Hands the events not yet recorded to the recorder (kept for the end if it is full).
    fn record_new_events(&mut self) {
        for e in self.log.take_new() {
            if self.recorder_events.try_send(e.clone()).is_err() {
                self.unsent.push(e);
            }
        }
    }

    /// True once the control loop has ended by itself (duration reached).
    #[must_use]
    pub fn finished(&self) -> bool {
        self.disconnected || self.control.as_ref().is_some_and(JoinHandle::is_finished)
    }

    /// The loop clock's reading now, s (compare with [`Telemetry::clock_secs`] for the lag).
    #[must_use]
    pub fn clock_secs(&self) -> f64 {
        self.clock.now_secs()
    }

    /// The file being recorded.
    #[must_use]
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Wall time since the start.
    #[must_use]
    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// The events so far.
    #[must_use]
    pub fn events(&self) -> &[Event] {
        self.log.events()
    }

    /// Adds a therapist note at loop time `at_secs`.
    pub fn note(&mut self, at_secs: f64, text: &str) {
        self.log.note(at_secs, text);
        self.record_new_events();
    }

    /// Stops the loop (if it still runs), waits for both threads and finishes the file with the
    /// `Ended` event: `reason`, or the trip latched at the end if the reason yields to it.
    ///
    /// # Errors
    /// When a thread panicked or the file could not be written.
    pub fn stop(mut self, reason: StopReason) -> Result<Ended> {
        let _ = self.commands.try_send(RuntimeCommand::Stop);
        let (report, priority) = self
            .control
            .take()
            .map(JoinHandle::join)
            .transpose()
            .map_err(|_| anyhow::anyhow!("the control thread panicked"))?
            .context("the control thread is gone")?;
        let recorded = self
            .recorder
            .take()
            .map(JoinHandle::join)
            .transpose()
            .map_err(|_| anyhow::anyhow!("the recorder thread panicked"))?
            .context("the recorder thread is gone")?;
        for e in self.events.try_iter() {
            self.log.push(&e);
        }
        let reason = match report.trip {
            Some(t) if reason.yields_to_trip() => format!("safety trip: {}", t.cause().name()),
            _ => reason.text().to_owned(),
        };
        self.log.end(report.ticks as f64 / report.rate_hz, &reason);
        let (samples, recording_error) = match recorded {
            Ok(file) => {
                let samples = file.samples();
                let mut tail = std::mem::take(&mut self.unsent);
                tail.extend(self.log.take_new());
                (
                    samples,
                    file.finish_counted(&tail, report.dropped_samples, report.dropped_events)
                        .err()
                        .map(|e| format!("{e:#}")),
                )
            }
            Err(failure) => (failure.samples, Some(format!("{:#}", failure.error))),
        };
        let events = self.log.events().to_vec();
        Ok(Ended { out: self.out.clone(), report, priority, events, samples, recording_error })
    }
}

/// The control loop of `setup` over `core`, timed by `clock`: it ends after the setup's
/// duration, on [`RuntimeCommand::Stop`], or — driven by a command — after a trip.
pub fn control_loop<D: Device>(
    core: TickCore<D>,
    clock: MonotonicClock,
    setup: &SessionSetup,
    driver: Driver,
    channels: LoopChannels,
) -> ControlLoop<D, MonotonicClock> {
    let robot = &setup.robot;
    let max_ticks = (setup.duration_secs * robot.rate_hz).round() as u64;
    let on_trip = if driver == Driver::Command { OnTrip::EndRun } else { OnTrip::KeepRunning };
    let settings = LoopSettings { max_ticks: Some(max_ticks), on_trip, ..LoopSettings::for_robot(robot) };
    ControlLoop::new(core, clock, settings, channels)
}

/// Connects to the device at `peer` with the robot config's pairing key (a link without one,
/// allowed on the loopback address only, gets a warning on stderr).
///
/// # Errors
/// When the device cannot be reached or refuses.
pub fn connect_device(robot: &control_core::config::RobotConfig, peer: SocketAddr) -> Result<UdpDevice> {
    let key = control_core::device::link::LinkKey::from_config(robot.pairing_key.as_ref());
    // Warned only where a keyless link is allowed; elsewhere `connect` refuses it.
    if !key.is_paired() && peer.ip().is_loopback() {
        crate::errln!(
            "warning: the device link to udp://{peer} has no pairing key: any process on this machine can talk to \
             the device (allowed on the loopback address only)"
        );
    }
    UdpDevice::connect(peer, key, Duration::from_secs(2)).context("cannot connect to the device")
}

/// The tick core over the robot at `peer`: path checked, link connected, lifecycle run.
fn udp_core(setup: &SessionSetup, peer: SocketAddr) -> Result<TickCore<UdpDevice>> {
    let robot = &setup.robot;
    control_core::session::runner::check_path(robot, &setup.protocol.trajectory, setup.protocol.mech_stiffness_n_per_m)
        .and_then(|()| control_core::session::runner::check_force_training(robot, &setup.protocol))
        .context("cannot start the session")?;
    let mut dev = connect_device(robot, peer)?;
    dev.configure(robot).and_then(|()| dev.activate()).context("device lifecycle")?;
    let controller = Controller::new(robot, &setup.protocol, setup.stage);
    Ok(TickCore::new(dev, controller, SafetySupervisor::new(robot, 0.0), 1.0 / robot.rate_hz))
}

fn spawn_control<D: Device + Send + 'static>(
    l: ControlLoop<D, MonotonicClock>,
) -> Result<JoinHandle<(LoopReport, Priority)>> {
    std::thread::Builder::new()
        .name("tonus-control".into())
        .spawn(move || {
            let priority = request_realtime_priority();
            let (report, _) = l.run();
            (report, priority)
        })
        .context("cannot start the control thread")
}

/// What the recorder thread ends with: the file to finish, or why it failed.
type Recorded = std::result::Result<SessionFile, RecorderFailure>;

/// A recorder that could not write.
#[derive(Debug)]
struct RecorderFailure {
    /// Why (the OS's reason, and what of the file is kept).
    error: anyhow::Error,
    /// Samples written before.
    samples: u64,
}

/// The recorder thread: writes the samples from the control thread and the events from the
/// driver as they come, until the control thread hangs up; then the events still waiting. When
/// a write fails it stops the loop at once through `commands` (the normal safe stop: a session
/// that cannot be recorded does not go on) and ends with the failure.
fn spawn_recorder(
    mut file: SessionFile,
    samples: Receiver<Sample>,
    events: Receiver<Event>,
    commands: Sender<RuntimeCommand>,
) -> Result<JoinHandle<Recorded>> {
    std::thread::Builder::new()
        .name("tonus-recorder".into())
        .spawn(move || {
            let written = record(&mut file, &samples, &events);
            match written {
                Ok(()) => Ok(file),
                Err(error) => {
                    // Blocks only this thread, and only while the loop's queue is full.
                    let _ = commands.send(RuntimeCommand::Stop);
                    Err(RecorderFailure { error, samples: file.samples_kept() })
                }
            }
        })
        .context("cannot start the recorder thread")
}

/// The recorder's work until the control thread hangs up.
fn record(file: &mut SessionFile, samples: &Receiver<Sample>, events: &Receiver<Event>) -> Result<()> {
    loop {
        crossbeam_channel::select! {
            recv(samples) -> s => match s {
                Ok(s) => file.push(&s)?,
                Err(_) => break,
            },
            recv(events) -> e => {
                if let Ok(e) = e {
                    file.event(&e)?;
                }
            }
        }
    }
    for e in events.try_iter() {
        file.event(&e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trip_names_the_end_unless_a_person_stopped() {
        assert!(StopReason::DurationReached.yields_to_trip());
        assert!(StopReason::Interrupted.yields_to_trip());
        assert!(!StopReason::Therapist.yields_to_trip());
        assert!(!StopReason::ConsoleClosed.yields_to_trip());
        assert_eq!(StopReason::Interrupted.to_string(), "interrupted");
        assert_eq!(StopReason::Therapist.to_string(), "stopped by the therapist");
    }

    /// A command-driven session on the simulator, stopped early as `tonus run` does on a
    /// signal: the file holds every sample the loop ran, and the log ends "interrupted".
    #[test]
    fn a_command_session_stopped_early_is_saved_as_interrupted() {
        let dir = std::env::temp_dir().join(format!("tonus-live-{}", std::process::id()));
        let out = dir.join("stopped.session");
        let setup = SessionSetup {
            robot: control_core::config::RobotConfig::simulator_default(),
            protocol: control_core::config::Protocol::seed000(),
            patient: control_core::config::PatientConfig::builtin("healthy").expect("patient"),
            stage: control_core::model::stage::Stage::Passive,
            duration_secs: 30.0,
            seed: 1,
            patient_pseudonym: "P-test".into(),
            faults: Vec::new(),
        };
        let how = LiveStart { device: &DeviceChoice::Simulator, out: &out, driver: Driver::Command, device_name: None };
        let mut session = LiveSession::start(&setup, &how).expect("start");
        std::thread::sleep(Duration::from_millis(100));
        session.send(RuntimeCommand::Stop);
        while !session.finished() {
            let _ = session.drain(Duration::ZERO, |_| {});
            std::thread::sleep(Duration::from_millis(5));
        }
        let ended = session.stop(StopReason::Interrupted).expect("stop");
        assert!(ended.report.ticks > 0 && ended.report.ticks < 30_000, "{}", ended.report.ticks);
        assert!(matches!(&ended.events.last().expect("events").kind,
            control_core::session::EventKind::Ended { reason } if reason == "interrupted"));
        let saved = crate::disk::files::load_session(&out).expect("the file opens");
        assert_eq!(saved.samples.len() as u64, ended.samples);
        assert_eq!(saved.events, ended.events);
        assert!(ended.samples + 1 >= ended.report.ticks, "{} samples, {} ticks", ended.samples, ended.report.ticks);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
