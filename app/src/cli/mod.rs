//! The `tonus` command line. Every subcommand has `--help`, exits 2 with a message naming the
//! problem on bad input, and prints machine-readable results with `--json`.

mod args;
mod assess;
mod bench;
mod bench_gui;
mod bench_record;
mod bench_registry;
mod damping;
pub mod data;
mod ellipse;
mod emulate;
mod exit;
mod experiment;
pub(crate) mod export;
mod identify;
mod output;
mod patient;
pub mod patient_progress;
mod plan;
mod progress;
mod progress_html;
mod progress_report;
mod registry;
mod report;
mod rerun;
mod run;
mod scratch;
mod simulate;

use crate::signals;
use args::{bounded_count, check_pseudonym, parse_device};
use clap::{Parser, Subcommand};
pub use exit::{EXIT_BAD_INPUT, EXIT_RECORDING_FAILED, EXIT_TRIPPED};
use std::ffi::OsString;
use std::process::ExitCode;

/// Tonus: therapist console and control core for robot-assisted upper-limb exercise therapy.
#[derive(Debug, Parser)]
// The console's options go before no subcommand: `tonus --seed 7 simulate …` is refused, not
// silently dropped.
#[command(name = "tonus", version, about, allow_negative_numbers = true, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// What to do. With none, the therapist console opens.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The console's options (used when no subcommand is given).
    #[command(flatten)]
    pub console: ConsoleArgs,
}

/// Options of the therapist console (`tonus` with no subcommand).
#[derive(Debug, clap::Args)]
pub struct ConsoleArgs {
    /// Device: `sim` (the built-in simulator) or `udp://HOST:PORT`.
    #[arg(long, default_value = "sim")]
    pub device: String,
    /// Virtual patient of the simulator: none, healthy (the default), impaired. Only with
    /// `--device sim`.
    #[arg(long)]
    pub patient: Option<String>,
    /// Patient pseudonym for the recordings (no control characters). Default `P-000`; with
    /// `--data`, the console opens its patient picker instead.
    #[arg(long)]
    pub pseudonym: Option<String>,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<std::path::PathBuf>,
    /// Folder the sessions are saved to (without `--data`).
    #[arg(long, default_value = "sessions")]
    pub sessions: std::path::PathBuf,
    /// A data folder (see `tonus patient`): sessions are saved in its `sessions/` and
    /// registered for the patient chosen in the console's picker (or `--pseudonym`, who must
    /// have been added); its `plans/*.ron` are offered in the plan chooser (not with
    /// `--sessions`).
    #[arg(long, value_name = "DIR")]
    pub data: Option<std::path::PathBuf>,
    /// File holding the device link's pairing key (64 hexadecimal digits), shared with the
    /// device; it replaces the robot config's `pairing_key`.
    #[arg(long)]
    pub pairing_key_file: Option<std::path::PathBuf>,
    /// A therapy plan (RON) offered first in the console's plan chooser and chosen: Start runs
    /// it block by block.
    #[arg(long, value_name = "FILE")]
    pub plan: Option<std::path::PathBuf>,
    /// Simulator seed (default 1). Only with `--device sim`.
    #[arg(long, value_parser = bounded_count::<u64>("--seed"))]
    pub seed: Option<u64>,
}

/// Arguments of `tonus replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The session file.
    pub file: std::path::PathBuf,
}

fn replay(a: &ReplayArgs) -> anyhow::Result<ExitCode> {
    // Refuse a bad file here, with exit 2, before a window opens.
    crate::disk::files::load_session(&a.file)?;
    crate::gui::run_with(crate::gui::GuiConfig::simulator(), Some(a.file.clone()))?;
    Ok(ExitCode::SUCCESS)
}

fn console(a: &ConsoleArgs) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    let device = match parse_device(&a.device)? {
        None => crate::gui::DeviceChoice::Simulator,
        Some(addr) => crate::gui::DeviceChoice::Udp(addr),
    };
    if matches!(device, crate::gui::DeviceChoice::Udp(_)) && (a.patient.is_some() || a.seed.is_some()) {
        anyhow::bail!(
            "--patient and --seed set the built-in simulator's virtual patient: on --device {} a person holds the \
             handle; leave them out",
            a.device
        );
    }
    if let Some(p) = &a.pseudonym {
        check_pseudonym(p)?;
    }
    if a.data.is_some() && a.sessions != std::path::Path::new("sessions") {
        anyhow::bail!(
            "--sessions and --data: with --data the sessions are saved in the data folder; leave --sessions out"
        );
    }
    // The patient is looked up before the window opens: an unknown one is refused here.
    let sessions_dir = match &a.data {
        Some(dir) => {
            let folder = crate::disk::registry::DataFolder::open(dir)?;
            if let Some(p) = &a.pseudonym {
                folder.known_patient(p)?;
            }
            folder.sessions_dir()
        }
        None => a.sessions.clone(),
    };
    let patient = a.patient.clone().unwrap_or_else(|| "healthy".to_owned());
    control_core::config::PatientConfig::builtin(&patient).context("--patient")?;
    let cfg = crate::gui::GuiConfig {
        device,
        robot: crate::disk::files::robot_config_with_key(a.robot.as_deref(), a.pairing_key_file.as_deref())?,
        protocol: control_core::config::Protocol::seed000(),
        patient,
        seed: a.seed.unwrap_or(1),
        // On a data folder without `--pseudonym`, the picker chooses.
        pseudonym: a.pseudonym.clone().unwrap_or_else(|| if a.data.is_some() { String::new() } else { "P-000".into() }),
        sessions_dir,
        data_dir: a.data.clone(),
        // Read (and refused, exit 2) before the window opens.
        plan: a
            .plan
            .as_deref()
            .map(|p| {
                let label = p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
                crate::disk::files::plan(p).map(|plan| (label, plan))
            })
            .transpose()?,
    };
    crate::gui::run(cfg)?;
    Ok(ExitCode::SUCCESS)
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a session on the simulator (pneumatic arm + virtual patient) and save it.
    Simulate(simulate::SimulateArgs),
    /// Metrics of a saved session per stage segment, or of every session in a folder (a
    /// progress table in time order).
    Report(report::ReportArgs),
    /// Endpoint stiffness from muscle stiffness, or muscle stiffness (and feasibility) from an
    /// endpoint stiffness.
    Ellipse(ellipse::EllipseArgs),
    /// A patient's endpoint impedance (M, B, K) from a perturbation recording (seed 002).
    Assess(assess::AssessArgs),
    /// The robot damping for a chosen damping ratio of patient and robot (seed 002, eq. 4).
    Damping(damping::DampingArgs),
    /// Re-run a published experiment on the simulator and check its findings.
    Experiment(experiment::ExperimentArgs),
    /// A real-time session: the 1 kHz control thread over a device, recorded.
    Run(run::RunArgs),
    /// The simulator behind the UDP device-link protocol, as its own process.
    Emulate(emulate::EmulateArgs),
    /// Identify the pressure map (eq. 9) of a robot and write a robot config with it.
    Identify(identify::IdentifyArgs),
    /// Benchmarks: `loop` (the control loop's jitter against a bare loop), `gui` (console frame
    /// time and telemetry lag), `record` (a 30-minute session file: size and report time).
    Bench(bench::BenchArgs),
    /// Export a session for other tools: `--csv` (a row per tick) or `--c3d` (biomechanics).
    Export(export::ExportArgs),
    /// Re-run a simulated session from its recording (optionally with changes).
    Rerun(rerun::RerunArgs),
    /// Replay a saved session in the console.
    Replay(ReplayArgs),
    /// The patients of a data folder: `add`, `list`.
    Patient(patient::PatientArgs),
    /// The therapy plans a data folder keeps, for every patient or for one: `add`, `list`.
    Plan(plan::PlanArgs),
    /// A patient's sessions in time order with their metrics, and the trend per stage.
    Progress(patient_progress::ProgressArgs),
    /// The data folder's index: `rebuild` from the files, `import` session files, `check`.
    Registry(registry::RegistryArgs),
}

/// Parses `args` (the first is the program name), runs the command and returns the exit code.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    if let Err(e) = signals::install() {
        crate::errln!("tonus: error: {e:#}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout (exit 0) and errors to stderr (exit 2).
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(EXIT_BAD_INPUT));
        }
    };
    // Standard output that cannot be written (a full disk, a closed pipe) makes `println!`
    // panic: that is an error of the command's output, said as one, not a crash.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !panic_text(info.payload()).is_some_and(is_stdout_failure) {
            default_hook(info);
        }
    }));
    let run = std::panic::AssertUnwindSafe(move || run_command(cli));
    match std::panic::catch_unwind(run) {
        Ok(code) => code,
        Err(payload) => match panic_text(payload.as_ref()).filter(|t| is_stdout_failure(t)) {
            // The reader went away (`tonus report … | head -1`): the output it wanted was
            // had; ended quietly as SIGPIPE ends a command (141), not as an error.
            Some(text) if text.contains("Broken pipe") => ExitCode::from(128 + 13),
            Some(text) => {
                let reason = text.rsplit(": ").next().unwrap_or(text);
                crate::errln!("tonus: error: cannot write to standard output: {reason}");
                ExitCode::from(EXIT_BAD_INPUT)
            }
            None => std::panic::resume_unwind(payload),
        },
    }
}

/// The text of a panic's payload, when it has one.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
    payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied())
}

/// Whether a panic is `println!` failing to write standard output.
fn is_stdout_failure(text: &str) -> bool {
    text.starts_with("failed printing to stdout")
}

/// Runs the parsed command; its exit code.
fn run_command(cli: Cli) -> ExitCode {
    let result = match cli.command {
        None => console(&cli.console),
        Some(Command::Simulate(a)) => simulate::run(&a),
        Some(Command::Report(a)) => report::run(&a),
        Some(Command::Ellipse(a)) => ellipse::run(&a),
        Some(Command::Assess(a)) => assess::run(&a),
        Some(Command::Damping(a)) => damping::run(&a),
        Some(Command::Experiment(a)) => experiment::run(&a),
        Some(Command::Run(a)) => run::run(&a),
        Some(Command::Emulate(a)) => emulate::run(&a),
        Some(Command::Identify(a)) => identify::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Export(a)) => export::run(&a),
        Some(Command::Rerun(a)) => rerun::run(&a),
        Some(Command::Replay(a)) => replay(&a),
        Some(Command::Patient(a)) => patient::run(&a),
        Some(Command::Plan(a)) => plan::run(&a),
        Some(Command::Progress(a)) => patient_progress::run(&a),
        Some(Command::Registry(a)) => registry::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            crate::errln!("tonus: error: {e:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
