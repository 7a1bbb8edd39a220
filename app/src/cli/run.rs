//! `tonus run`: a real-time session — the control thread at 1 kHz over a device, the
//! recorder on its own thread, the session saved at the end (also after a trip or Ctrl-C).

use super::output::RunJson;
use super::output::print_json;
use crate::disk::files;
use crate::live::{DeviceChoice, Driver, LiveSession, LiveStart, StopReason};
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::device::Fault;
use control_core::model::stage::Stage;
use control_core::runtime::{Priority, RuntimeCommand};
use control_core::session::runner::SessionSetup;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// How often the command line looks for a signal and hands events to the recorder.
const POLL: Duration = Duration::from_millis(20);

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
    #[arg(long, value_parser = super::args::bounded("--duration"))]
    pub duration: f64,
    /// Session file to write (taken as given). An existing file needs `--overwrite`. Without
    /// it the session is recorded in the data folder (`--data`, or the platform's) for the
    /// patient `--pseudonym` and registered.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The data folder to record into and register the session in (not with `--out`).
    #[command(flatten)]
    pub data: super::data::DataArgs,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Device-link timeout, ms (default: the robot config's).
    #[arg(long, value_parser = super::args::bounded("--watchdog-ms"))]
    pub watchdog_ms: Option<f64>,
    /// Virtual patient of the simulator: none, healthy (the default), impaired, or a patient
    /// RON file. Only with `--device sim`: on a robot a person holds the handle.
    #[arg(long)]
    pub patient: Option<String>,
    /// Random seed of the simulator (default 1). Only with `--device sim`.
    #[arg(long, value_parser = super::args::bounded_count::<u64>("--seed"))]
    pub seed: Option<u64>,
    /// Mechanical stiffness, N/m (default: the protocol's).
    #[arg(long, value_parser = super::args::bounded("--mech-stiffness"))]
    pub mech_stiffness: Option<f64>,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// File holding the device link's pairing key (64 hexadecimal digits), shared with the
    /// device; it replaces the robot config's `pairing_key`.
    #[arg(long)]
    pub pairing_key_file: Option<PathBuf>,
    /// Inject a fault into the simulator, e.g. `--fault link-drop@2` (repeatable).
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
    /// Patient pseudonym stored in the session (no control characters).
    #[arg(long, default_value = "P-000")]
    pub pseudonym: String,
    /// No approach (seed 001's start far off the circle): only with `--device sim`. On a
    /// device the robot always brings the patient's hand to the stage's path first.
    #[arg(long)]
    pub no_approach: bool,
    /// Print a JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs `tonus run`.
///
/// # Errors
/// Bad input, a device that cannot be used, or a file that cannot be written.
pub fn run(a: &RunArgs) -> Result<ExitCode> {
    let interrupted = super::exit::interrupt_flag();
    super::args::check_pseudonym(&a.pseudonym)?;
    let udp_peer = super::args::parse_device(&a.device)?;
    refuse_what_a_device_cannot_do(a, udp_peer.is_some())?;
    let patient_name = a.patient.as_deref().unwrap_or("healthy");
    let patient_file = std::path::Path::new(patient_name);
    let inputs = [
        ("--robot", a.robot.as_deref()),
        ("--patient", Some(patient_file).filter(|p| p.is_file())),
        ("--pairing-key-file", a.pairing_key_file.as_deref()),
    ];
    crate::disk::output::check_paths(&inputs, &[("--out", a.out.as_deref())])?;
    if let Some(out) = &a.out {
        super::output::check_out("--out", out, a.overwrite)?;
    }
    let mut destination = super::data::Destination::choose(a.out.as_deref(), &a.data, &a.pseudonym)?;
    let setup = session_setup(a, patient_name)?;
    let device = udp_peer.map_or(DeviceChoice::Simulator, DeviceChoice::Udp);
    let out = destination.path()?;
    let start = LiveStart { device: &device, out: &out, driver: Driver::Command, device_name: Some(&a.device) };
    let mut session = LiveSession::start(&setup, &start)?;
    let reason = run_to_its_end(&mut session, interrupted);
    let ended = session.stop(reason)?;
    let report = &ended.report;
    // Registered once the file is closed; the summary is printed either way, then a failed
    // registration is the command's error.
    let registered = destination.register();
    let name = registered.as_ref().ok().cloned().flatten();
    print_summary(a, &out, &ended, reason == StopReason::Interrupted, name.as_deref());
    if let Some(file) = registered? {
        // On stderr, so that `--json`'s standard output stays one object.
        crate::errln!("tonus: registered as {file} for \"{}\"", crate::text::printable(&a.pseudonym));
    }
    Ok(super::exit::session_exit(ended.recording_error.is_some(), report.trip.is_some()))
}

/// Refuses the options that the device (`on_a_device`: not the built-in simulator) or the
/// session's length cannot honour.
///
/// # Errors
/// Naming the option and why.
fn refuse_what_a_device_cannot_do(a: &RunArgs, on_a_device: bool) -> Result<()> {
    if on_a_device && !a.faults.is_empty() {
        bail!("--fault injects faults into the built-in simulator: use it with --device sim");
    }
    if let Some(f) = a.faults.iter().find(|f| f.at_secs >= a.duration) {
        bail!(
            "--fault at {} s is not before the end of the session ({} s): it would never happen",
            f.at_secs,
            a.duration
        );
    }
    if on_a_device && a.no_approach {
        bail!("{}", crate::live::NO_APPROACH_ON_A_DEVICE);
    }
    if on_a_device && (a.patient.is_some() || a.seed.is_some()) {
        bail!(
            "--patient and --seed set the built-in simulator's virtual patient: on --device {} a person holds the \
             handle; leave them out",
            a.device
        );
    }
    Ok(())
}

/// The session's setup from the options: the robot (its pairing key, `--watchdog-ms`), the
/// protocol (`--mech-stiffness`, `--no-approach`), the patient `patient_name`; its path and
/// force training checked against the robot.
///
/// # Errors
/// A config that cannot be read, or a session the robot cannot run.
fn session_setup(a: &RunArgs, patient_name: &str) -> Result<SessionSetup> {
    let mut robot = files::robot_config_with_key(a.robot.as_deref(), a.pairing_key_file.as_deref())?;
    if let Some(ms) = a.watchdog_ms {
        robot.timing.link_timeout_secs = ms / 1000.0;
    }
    let mut protocol = files::protocol(None)?;
    if let Some(k) = a.mech_stiffness {
        protocol.mech_stiffness_n_per_m = k;
    }
    protocol.no_approach = a.no_approach;
    let setup = SessionSetup {
        robot: robot.clone(),
        protocol,
        patient: files::patient(patient_name)?,
        stage: a.stage,
        duration_secs: a.duration,
        seed: a.seed.unwrap_or(1),
        patient_pseudonym: a.pseudonym.clone(),
        faults: a.faults.clone(),
    };
    control_core::session::runner::check_path(
        &robot,
        &setup.protocol.trajectory,
        setup.protocol.mech_stiffness_n_per_m,
    )
    .and_then(|()| control_core::session::runner::check_force_training(&robot, &setup.protocol))
    .context("cannot start the session")?;
    Ok(setup)
}

/// Waits for the live `session` to end by itself (duration, trip), or asks it to stop when a
/// signal sets `interrupted`; why it ended.
fn run_to_its_end(session: &mut LiveSession, interrupted: &std::sync::atomic::AtomicBool) -> StopReason {
    // Until the loop ends by itself (duration, trip) or on Stop: a signal asks for it.
    while !session.finished() {
        if interrupted.load(Ordering::Relaxed) {
            session.send(RuntimeCommand::Stop);
        }
        let _ = session.drain(Duration::ZERO, |_| {});
        std::thread::sleep(POLL);
    }
    if interrupted.load(Ordering::Relaxed) { StopReason::Interrupted } else { StopReason::DurationReached }
}

/// Prints the run's summary (JSON with `--json`).
fn print_summary(
    a: &RunArgs,
    out: &std::path::Path,
    ended: &crate::live::Ended,
    interrupted: bool,
    registered: Option<&str>,
) {
    let (report, priority) = (&ended.report, &ended.priority);
    let priority_text = match &priority {
        Priority::RealTime => "SCHED_FIFO".to_owned(),
        Priority::Normal(why) => format!("normal (real-time priority refused: {why})"),
    };
    // On stderr in both modes, so a JSON reader's stdout stays clean.
    if let Priority::Normal(why) = &priority {
        crate::errln!("tonus: warning: the control thread runs without real-time priority: {why}");
    }
    if let Some(why) = &ended.recording_error {
        crate::errln!("tonus: error: the recording failed, so the session was stopped at once (safe stop): {why}");
    }
    if a.json {
        let json = RunJson {
            recording_error: ended.recording_error.clone(),
            interrupted,
            registered: registered.map(str::to_owned),
            ..RunJson::of(report, priority_text, out.display().to_string())
        };
        print_json(&json);
    } else {
        crate::outln!(
            "ran {} ticks at {} Hz on {}; period error p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; {} overruns, {} missed periods; saved to {}",
            report.ticks,
            report.rate_hz,
            if a.device == "sim" { "the simulator" } else { a.device.as_str() },
            report.period_error_p50_us,
            report.period_error_p99_us,
            report.period_error_max_us,
            report.overruns,
            report.missed_periods,
            out.display()
        );
        if let Some(t) = report.trip {
            crate::outln!("safety trip {} at {:.3} s: {}", t.cause(), t.at_secs, t.detail());
        }
        if interrupted {
            crate::outln!("interrupted: the session was saved up to {:.3} s", report.ticks as f64 / report.rate_hz);
        }
    }
}
