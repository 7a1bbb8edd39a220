//! The `tonus` command line. Every subcommand has `--help`, exits 2 with a message naming the
//! problem on bad input, and prints machine-readable results with `--json`.

mod assess;
mod bench;
mod bench_gui;
mod bench_registry;
mod damping;
pub mod data;
mod ellipse;
mod emulate;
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
mod simulate;

use crate::signals;
use clap::{Parser, Subcommand};
use control_core::config::ranges::{self, Range, Source};
use output::print_json;
use std::ffi::OsString;
use std::process::ExitCode;

/// Exit code for bad input (arguments, files).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when a safety trip ended the session (the session is still saved).
pub const EXIT_TRIPPED: u8 = 3;
/// Exit code when the recording failed (a full disk): the session was stopped at once, and
/// what was recorded before is kept.
pub const EXIT_RECORDING_FAILED: u8 = 4;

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

/// How a session command ends: 4 when its recording failed, else 3 when a trip ended the
/// session, else 0.
fn session_exit(recording_failed: bool, tripped: bool) -> ExitCode {
    if recording_failed {
        ExitCode::from(EXIT_RECORDING_FAILED)
    } else if tripped {
        ExitCode::from(EXIT_TRIPPED)
    } else {
        ExitCode::SUCCESS
    }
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

/// The flag that SIGINT, SIGTERM and SIGHUP set: the calling command polls it and ends
/// cleanly (see [`signals`]).
fn interrupt_flag() -> &'static std::sync::atomic::AtomicBool {
    signals::cooperate()
}

/// Refuses an output (given by `option`, e.g. `--csv`) that is not a regular file (a folder, a
/// device, a fifo, a link), a file of a data folder, or an existing file without `--overwrite`
/// (see [`crate::disk::output::check_output`]).
///
/// # Errors
/// Naming the path and what to do.
fn check_out(option: &str, out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    crate::disk::output::check_output(option, out, overwrite)
}

/// Parses `--device`: `sim` (`None`) or `udp://HOST:PORT`.
///
/// # Errors
/// Naming the value and the two forms it may take.
pub(super) fn parse_device(device: &str) -> anyhow::Result<Option<std::net::SocketAddr>> {
    match device {
        "sim" => Ok(None),
        d => match d.strip_prefix("udp://") {
            Some(host_port) => resolve(host_port).map(Some).map_err(|e| anyhow::anyhow!("--device {d}: {e}")),
            None => anyhow::bail!("--device {d}: expected `sim` or `udp://HOST:PORT`"),
        },
    }
}

/// `HOST:PORT` as one address: an IP address, or a name (`localhost`) looked up, its first
/// address taken (IPv4 before IPv6, as the emulator's usual `127.0.0.1` listens there).
fn resolve(host_port: &str) -> Result<std::net::SocketAddr, String> {
    use std::net::ToSocketAddrs;
    if let Ok(addr) = host_port.parse::<std::net::SocketAddr>() {
        return if addr.port() == 0 { Err("port 0 is no device's port".into()) } else { Ok(addr) };
    }
    if host_port.ends_with(":0") {
        return Err("port 0 is no device's port".into());
    }
    let addrs: Vec<std::net::SocketAddr> =
        host_port.to_socket_addrs().map_err(|e| format!("not a HOST:PORT address ({e})"))?.collect();
    addrs
        .iter()
        .find(|a| a.is_ipv4())
        .or_else(|| addrs.first())
        .copied()
        .ok_or_else(|| format!("{host_port} names no address"))
}

/// The documented range of the command-line option `option` (see
/// `control_core::config::ranges`).
fn option_range(option: &'static str) -> &'static Range {
    ranges::range(Source::CommandLine, option).unwrap_or(&UNDOCUMENTED)
}

/// What an option without a documented range gets: nothing passes (a test keeps it unused).
const UNDOCUMENTED: Range = Range {
    source: Source::CommandLine,
    field: "(undocumented)",
    min: 0.0,
    min_excluded: true,
    max: 0.0,
    unit: "",
    whole: false,
};

/// The parser of a number option: refused outside its documented range, with the same words
/// in every command.
fn bounded(option: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s| option_range(option).parse(s)
}

/// The parser of a count option (a whole number in its documented range).
fn bounded_count<T: TryFrom<u64>>(
    option: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
    move |s| {
        let v = option_range(option).parse(s)?;
        T::try_from(v as u64).map_err(|_| option_range(option).refusal(v))
    }
}

/// The parser of a list of exactly `N` numbers (`6,1.3,6`), each in the option's range.
fn bounded_list<const N: usize>(
    option: &'static str,
) -> impl Fn(&str) -> Result<[f64; N], String> + Clone + Send + Sync + 'static {
    move |s| {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != N {
            return Err(format!("expected {N} comma-separated numbers, got {} in '{s}'", parts.len()));
        }
        let mut out = [0.0; N];
        for (o, p) in out.iter_mut().zip(&parts) {
            *o = option_range(option).parse(p)?;
        }
        Ok(out)
    }
}

/// A pseudonym as given, refused when it holds a control character (a newline or an escape
/// would forge lines or colours wherever it is printed) or is empty.
fn pseudonym(s: &str) -> Result<String, String> {
    // One check for every way a pseudonym comes in (`patient add`, `--pseudonym`, import).
    match crate::disk::registry::pseudonym::refusal(s) {
        Some(why) => Err(format!("{why} (in \"{}\")", crate::text::printable(s))),
        None => Ok(crate::disk::registry::pseudonym::normalized(s)),
    }
}

/// `--pseudonym` checked after parsing, so that a refused one is never echoed raw (the parser's
/// own message would print it as typed, escapes and all).
///
/// # Errors
/// Naming the option and the pseudonym, escaped.
fn check_pseudonym(s: &str) -> anyhow::Result<()> {
    pseudonym(s).map(drop).map_err(|why| anyhow::anyhow!("--pseudonym {why}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_parsing_of_numbers_lists_and_counts() {
        let endpoint = bounded_list::<3>("--endpoint");
        assert_eq!(endpoint("1, 2.5,-3"), Ok([1.0, 2.5, -3.0]));
        assert!(endpoint("1,2").is_err());
        assert!(bounded_list::<2>("--endpoint")("1,x").is_err());
        assert!(bounded_list::<1>("--endpoint")("inf").is_err());
        assert_eq!(
            bounded_list::<3>("--muscle")("1,-2,3"),
            Err("must be from 0 to 10000 N·m/rad, got -2 N·m/rad".into())
        );
        let duration = bounded("--duration");
        assert!(duration("0").is_err() && duration("-1").is_err() && duration("2").is_ok());
        assert_eq!(
            bounded_count::<u32>("--frames")("0"),
            Err("must be from 1 to 1000000, a whole number, got 0".into())
        );
        assert_eq!(bounded_count::<u32>("--frames")("12"), Ok(12));
        // An option left out of the table refuses everything, so a test notices at once.
        assert!(option_range("--not-in-the-table").parse("1").is_err());
    }

    #[test]
    fn pseudonyms_hold_no_control_characters() {
        assert_eq!(pseudonym("P-014 ü"), Ok("P-014 ü".to_owned()));
        for bad in ["P-1\nforged line", "P\u{1b}[31m", "", "  "] {
            assert!(pseudonym(bad).is_err(), "{bad:?}");
        }
        assert!(pseudonym("a\tb").expect_err("tab").contains("control characters"));
    }

    #[test]
    fn a_device_address_may_be_a_name() {
        let local = std::net::SocketAddr::from(([127, 0, 0, 1], 9870));
        assert_eq!(parse_device("udp://127.0.0.1:9870").expect("ip"), Some(local));
        assert_eq!(parse_device("udp://localhost:9870").expect("localhost"), Some(local));
        assert_eq!(parse_device("sim").expect("sim"), None);
        let e = parse_device("udp://localhost").expect_err("no port").to_string();
        assert!(e.starts_with("--device udp://localhost: not a HOST:PORT address"), "{e}");
        assert!(parse_device("tcp://localhost:1").expect_err("scheme").to_string().contains("expected `sim`"));
    }
}
