//! `tonus run`: a real-time session — the control thread at 1 kHz over a device, the
//! recorder on its own thread, the session saved at the end (also after a trip or Ctrl-C).

use super::output::RunJson;
use super::{EXIT_TRIPPED, non_negative, positive, print_json};
use crate::disk::files;
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::control::controller::Controller;
use control_core::control::stage::Stage;
use control_core::device::link::UdpDevice;
use control_core::device::{Device, Fault};
use control_core::runtime::safety::SafetySupervisor;
use control_core::runtime::tick::TickCore;
use control_core::runtime::{
    ControlLoop, LoopChannels, LoopEvent, MonotonicClock, Priority, RuntimeCommand, request_realtime_priority,
};
use control_core::session::Sample;
use control_core::session::SessionHeader;
use control_core::session::runner::SessionSetup;
use crossbeam_channel::bounded;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Arguments of `tonus run`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Device: `sim` (the simulator in real time) or `udp://HOST:PORT` (the device link).
    #[arg(long)]
    pub device: String,
    /// Stage: passive, active-assistive, active or resistive.
    #[arg(long, value_parser = super::simulate::parse_stage)]
    pub stage: Stage,
    /// Session length, seconds.
    #[arg(long, value_parser = positive)]
    pub duration: f64,
    /// Session file to write (taken as given). An existing file needs `--overwrite`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Device-link timeout, ms (default: the robot config's).
    #[arg(long, value_parser = positive)]
    pub watchdog_ms: Option<f64>,
    /// Virtual patient of the simulator: none, healthy, impaired.
    #[arg(long, default_value = "healthy")]
    pub patient: String,
    /// Random seed of the simulator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Mechanical stiffness, N/m (default: the protocol's).
    #[arg(long, value_parser = non_negative)]
    pub mech_stiffness: Option<f64>,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Inject a fault into the simulator, e.g. `--fault link-drop@2` (repeatable).
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
    /// Patient pseudonym stored in the session.
    #[arg(long, default_value = "P-000")]
    pub pseudonym: String,
    /// Print a JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs `tonus run`.
///
/// # Errors
/// Bad input, a device that cannot be used, or a file that cannot be written.
pub fn run(a: &RunArgs) -> Result<ExitCode> {
    let interrupted = super::interrupt_flag()?;
    let udp_peer = super::parse_device(&a.device)?;
    if udp_peer.is_some() && !a.faults.is_empty() {
        bail!("--fault injects faults into the built-in simulator: use it with --device sim");
    }
    if let Some(f) = a.faults.iter().find(|f| f.at_secs >= a.duration) {
        bail!(
            "--fault at {} s is not before the end of the session ({} s): it would never happen",
            f.at_secs,
            a.duration
        );
    }
    super::check_out(&a.out, a.overwrite)?;
    let mut robot = files::robot_config(a.robot.as_deref())?;
    if let Some(ms) = a.watchdog_ms {
        robot.timing.link_timeout_secs = ms / 1000.0;
    }
    let mut protocol = files::protocol(None)?;
    if let Some(k) = a.mech_stiffness {
        protocol.mech_stiffness_n_per_m = k;
    }
    let setup = SessionSetup {
        robot: robot.clone(),
        protocol,
        patient: files::patient(&a.patient)?,
        stage: a.stage,
        duration_secs: a.duration,
        seed: a.seed,
        patient_pseudonym: a.pseudonym.clone(),
        faults: a.faults.clone(),
    };
    control_core::session::runner::check_path(
        &robot,
        &setup.protocol.trajectory,
        setup.protocol.mech_stiffness_n_per_m,
    )
    .context("cannot start the session")?;
    match udp_peer {
        None => {
            let core = setup.sim_core().context("cannot start the session")?;
            let mut header = setup.header();
            header.started_unix_secs = crate::live::unix_now();
            drive(core, &setup, &header, a, &interrupted)
        }
        Some(peer) => {
            let mut device = UdpDevice::connect(peer, Duration::from_secs(2)).context("cannot reach the device")?;
            device.configure(&robot).and_then(|()| device.activate()).context("device lifecycle")?;
            let controller = Controller::new(&robot, &setup.protocol, setup.stage);
            let core = TickCore::new(device, controller, SafetySupervisor::new(&robot, 0.0), 1.0 / robot.rate_hz);
            let mut header = setup.header();
            header.started_unix_secs = crate::live::unix_now();
            header.device.clone_from(&a.device);
            header.patient = None;
            drive(core, &setup, &header, a, &interrupted)
        }
    }
}

/// Runs the control thread over `core` and records the session.
fn drive<D: Device + Send + 'static>(
    core: TickCore<D>,
    setup: &SessionSetup,
    header: &SessionHeader,
    a: &RunArgs,
    interrupted: &Arc<AtomicBool>,
) -> Result<ExitCode> {
    let robot = &setup.robot;
    let mut file = files::SessionFile::create(&a.out, header)?;
    let (cmd_tx, cmd_rx) = bounded::<RuntimeCommand>(64);
    let (tel_tx, _tel_rx) = bounded(1);
    let (sample_tx, sample_rx) = bounded::<Sample>(16_384);
    let (event_tx, event_rx) = bounded::<LoopEvent>(1024);
    let channels = LoopChannels { commands: cmd_rx, telemetry: tel_tx, samples: Some(sample_tx), events: event_tx };
    let max_ticks = (a.duration * robot.rate_hz).round() as u64;
    let control_loop =
        ControlLoop::new(core, MonotonicClock::new(), &robot.timing, robot.rate_hz, Some(max_ticks), true, channels);
    let control = std::thread::Builder::new()
        .name("tonus-control".into())
        .spawn(move || {
            let priority = request_realtime_priority();
            let (report, _core) = control_loop.run();
            (report, priority)
        })
        .context("cannot start the control thread")?;
    // The recorder: this thread writes every sample and event the control thread hands over.
    let mut log =
        crate::live::events::EventLog::new(setup.stage, setup.protocol.stage_stiffness, setup.protocol.stage_ramp_secs);
    let write_error = record(&sample_rx, &event_rx, &mut log, &mut file, interrupted, &cmd_tx);
    let (report, priority) = control.join().map_err(|_| anyhow::anyhow!("the control thread panicked"))?;
    end_events(&event_rx, &mut log, &report, interrupted.load(Ordering::Relaxed));
    if let Some(e) = write_error {
        return Err(e);
    }
    file.finish(&log.take_new(), report.dropped_samples)?;
    print_summary(a, &report, &priority);
    Ok(if report.trip.is_some() { ExitCode::from(EXIT_TRIPPED) } else { ExitCode::SUCCESS })
}

/// Writes every sample until the control thread hangs up; asks it to stop on a signal.
fn record(
    samples: &crossbeam_channel::Receiver<Sample>,
    events: &crossbeam_channel::Receiver<LoopEvent>,
    log: &mut crate::live::events::EventLog,
    file: &mut files::SessionFile,
    interrupted: &AtomicBool,
    commands: &crossbeam_channel::Sender<RuntimeCommand>,
) -> Option<anyhow::Error> {
    let mut write_error = None;
    loop {
        if interrupted.load(Ordering::Relaxed) {
            let _ = commands.try_send(RuntimeCommand::Stop);
        }
        for e in events.try_iter() {
            log.push(&e);
        }
        for e in log.take_new() {
            if write_error.is_none()
                && let Err(err) = file.event(&e)
            {
                write_error = Some(err);
            }
        }
        match samples.recv_timeout(Duration::from_millis(20)) {
            Ok(s) => {
                if write_error.is_none()
                    && let Err(e) = file.push(&s)
                {
                    write_error = Some(e);
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return write_error,
        }
    }
}

/// The last events the control thread reported, and the end of the session.
fn end_events(
    event_rx: &crossbeam_channel::Receiver<LoopEvent>,
    log: &mut crate::live::events::EventLog,
    report: &control_core::runtime::LoopReport,
    interrupted: bool,
) {
    for e in event_rx.try_iter() {
        log.push(&e);
    }
    let end_time = report.ticks as f64 / report.rate_hz;
    let reason = match (report.trip, interrupted) {
        (Some(t), _) => format!("safety trip: {}", t.cause.name()),
        (None, true) => "interrupted".into(),
        (None, false) => "duration reached".into(),
    };
    log.end(end_time, &reason);
}

/// Prints the run's summary (JSON with `--json`).
fn print_summary(a: &RunArgs, report: &control_core::runtime::LoopReport, priority: &Priority) {
    let priority_text = match &priority {
        Priority::RealTime => "SCHED_FIFO".to_owned(),
        Priority::Normal(why) => format!("normal (real-time priority refused: {why})"),
    };
    // On stderr in both modes, so a JSON reader's stdout stays clean.
    if let Priority::Normal(why) = &priority {
        eprintln!("tonus: warning: the control thread runs without real-time priority: {why}");
    }
    if a.json {
        print_json(&RunJson::of(report, priority_text, a.out.display().to_string()));
    } else {
        println!(
            "ran {} ticks at {} Hz on the simulator; period error p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; {} overruns, {} missed periods; saved to {}",
            report.ticks,
            report.rate_hz,
            report.period_error_p50_us,
            report.period_error_p99_us,
            report.period_error_max_us,
            report.overruns,
            report.missed_periods,
            a.out.display()
        );
        if let Some(t) = report.trip {
            println!("safety trip {} at {:.3} s: {}", t.cause, t.at_secs, t.detail());
        }
    }
}
