//! A live session behind the console: the control thread (`tonus-control`, the runtime's
//! `ControlLoop` over the simulator or the UDP device link) and the recorder thread
//! (`tonus-recorder`, writing every sample to the session file). The console talks to them only
//! through bounded channels: commands in with `try_send`, telemetry and events out, drained with
//! `try_recv` for a bounded time per frame. Nothing here blocks the control thread.

pub mod events;

pub use crate::disk::dates::{session_path, unix_now};
use crate::disk::files::SessionFile;
use crate::live::events::EventLog;
use anyhow::{Context, Result};
use control_core::control::controller::Controller;
use control_core::device::Device;
use control_core::device::link::UdpDevice;
use control_core::runtime::safety::SafetySupervisor;
use control_core::runtime::tick::TickCore;
use control_core::runtime::{
    Clock, ControlLoop, LoopChannels, LoopEvent, LoopReport, MonotonicClock, Priority, RuntimeCommand, Telemetry,
    request_realtime_priority,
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

/// How a session ended.
#[derive(Clone, Debug)]
pub struct Ended {
    /// The file it was saved to.
    pub out: PathBuf,
    /// The loop's report.
    pub report: LoopReport,
    /// The events recorded.
    pub events: Vec<Event>,
    /// Samples written.
    pub samples: u64,
}

/// A running session.
pub struct LiveSession {
    commands: Sender<RuntimeCommand>,
    telemetry: Receiver<Telemetry>,
    events: Receiver<LoopEvent>,
    control: Option<JoinHandle<(LoopReport, Priority)>>,
    /// Events to the recorder, as they happen.
    recorder_events: Sender<Event>,
    recorder: Option<JoinHandle<Result<SessionFile>>>,
    log: EventLog,
    clock: MonotonicClock,
    out: PathBuf,
    started: Instant,
    disconnected: bool,
    priority: Option<Priority>,
    /// Events the recorder could not take at once, written at the end.
    unsent: Vec<Event>,
}

impl LiveSession {
    /// Starts the control and recorder threads for `setup` on `device`, recording to `out`.
    ///
    /// # Errors
    /// A setup the runner refuses (path, stiffness, duration), an unreachable device, or a file
    /// that cannot be created.
    pub fn start(setup: &SessionSetup, device: &DeviceChoice, out: &Path) -> Result<Self> {
        let robot = &setup.robot;
        let clock = MonotonicClock::new();
        let (cmd_tx, cmd_rx) = bounded(256);
        let (tel_tx, tel_rx) = bounded(TELEMETRY_CAPACITY);
        let (sample_tx, sample_rx) = bounded::<Sample>(16_384);
        let (event_tx, event_rx) = bounded(1024);
        let channels = LoopChannels { commands: cmd_rx, telemetry: tel_tx, samples: Some(sample_tx), events: event_tx };
        let max_ticks = (setup.duration_secs * robot.rate_hz).round() as u64;
        let mut header = setup.header();
        header.started_unix_secs = unix_now();
        let control = match device {
            DeviceChoice::Simulator => {
                let core = setup.sim_core().context("cannot start the session")?;
                let l = ControlLoop::new(core, clock, &robot.timing, robot.rate_hz, Some(max_ticks), false, channels);
                spawn_control(l)?
            }
            DeviceChoice::Udp(peer) => {
                control_core::session::runner::check_path(
                    robot,
                    &setup.protocol.trajectory,
                    setup.protocol.mech_stiffness_n_per_m,
                )
                .context("cannot start the session")?;
                let mut dev = UdpDevice::connect(*peer, Duration::from_secs(2)).context("cannot reach the device")?;
                dev.configure(robot).and_then(|()| dev.activate()).context("device lifecycle")?;
                let controller = Controller::new(robot, &setup.protocol, setup.stage);
                let core = TickCore::new(dev, controller, SafetySupervisor::new(robot, 0.0), 1.0 / robot.rate_hz);
                header.device = device.label();
                header.patient = None;
                let l = ControlLoop::new(core, clock, &robot.timing, robot.rate_hz, Some(max_ticks), false, channels);
                spawn_control(l)?
            }
        };
        let mut file = SessionFile::create(out, &header)?;
        let (rec_event_tx, rec_event_rx) = bounded::<Event>(1024);
        let recorder = std::thread::Builder::new()
            .name("tonus-recorder".into())
            .spawn(move || {
                // Samples from the control thread and events from the console, as they come.
                loop {
                    crossbeam_channel::select! {
                        recv(sample_rx) -> s => match s {
                            Ok(s) => file.push(&s)?,
                            Err(_) => break,
                        },
                        recv(rec_event_rx) -> e => {
                            if let Ok(e) = e {
                                file.event(&e)?;
                            }
                        }
                    }
                }
                for e in rec_event_rx.try_iter() {
                    file.event(&e)?;
                }
                Ok(file)
            })
            .context("cannot start the recorder thread")?;
        // The console is attached: from now on it must send heartbeats.
        let _ = cmd_tx.try_send(RuntimeCommand::RequireHeartbeat);
        Ok(Self {
            commands: cmd_tx,
            telemetry: tel_rx,
            events: event_rx,
            control: Some(control),
            recorder_events: rec_event_tx,
            recorder: Some(recorder),
            log: EventLog::new(setup.stage, setup.protocol.stage_stiffness, setup.protocol.stage_ramp_secs),
            clock,
            out: out.to_owned(),
            started: Instant::now(),
            disconnected: false,
            priority: None,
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

    /// Whether the control thread got real-time priority (known once it ended).
    #[must_use]
    pub const fn priority(&self) -> Option<&Priority> {
        self.priority.as_ref()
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

    /// Stops the loop (if it still runs), waits for both threads and finishes the file.
    ///
    /// # Errors
    /// When a thread panicked or the file could not be written.
    pub fn stop(mut self, reason: &str) -> Result<Ended> {
        let _ = self.commands.try_send(RuntimeCommand::Stop);
        let (report, priority) = self
            .control
            .take()
            .map(JoinHandle::join)
            .transpose()
            .map_err(|_| anyhow::anyhow!("the control thread panicked"))?
            .context("the control thread is gone")?;
        self.priority = Some(priority);
        let file = self
            .recorder
            .take()
            .map(JoinHandle::join)
            .transpose()
            .map_err(|_| anyhow::anyhow!("the recorder thread panicked"))?
            .context("the recorder thread is gone")??;
        for e in self.events.try_iter() {
            self.log.push(&e);
        }
        let reason = match report.trip {
            Some(t) if reason == "duration reached" => format!("safety trip: {}", t.cause.name()),
            _ => reason.to_owned(),
        };
        let samples = file.samples();
        self.log.end(report.ticks as f64 / report.rate_hz, &reason);
        let mut tail = std::mem::take(&mut self.unsent);
        tail.extend(self.log.take_new());
        file.finish(&tail, report.dropped_samples)?;
        let events = self.log.events().to_vec();
        Ok(Ended { out: self.out.clone(), report, events, samples })
    }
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
