//! The `tonus` command line. Every subcommand has `--help`, exits 2 with a message naming the
//! problem on bad input, and prints machine-readable results with `--json`.

mod bench;
mod bench_gui;
mod ellipse;
mod emulate;
mod experiment;
mod export;
mod identify;
mod output;
mod progress;
mod progress_report;
mod report;
mod rerun;
mod run;
mod simulate;

use clap::{Parser, Subcommand};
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
#[command(name = "tonus", version, about, allow_negative_numbers = true)]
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
    /// Virtual patient of the simulator: none, healthy, impaired.
    #[arg(long, default_value = "healthy")]
    pub patient: String,
    /// Patient pseudonym for the recordings (no control characters).
    #[arg(long, default_value = "P-000", value_parser = pseudonym)]
    pub pseudonym: String,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<std::path::PathBuf>,
    /// Folder the sessions are saved to.
    #[arg(long, default_value = "sessions")]
    pub sessions: std::path::PathBuf,
    /// File holding the device link's pairing key (64 hexadecimal digits), shared with the
    /// device; it replaces the robot config's `pairing_key`.
    #[arg(long)]
    pub pairing_key_file: Option<std::path::PathBuf>,
    /// Simulator seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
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
    control_core::config::PatientConfig::builtin(&a.patient).context("--patient")?;
    let cfg = crate::gui::GuiConfig {
        device,
        robot: crate::disk::files::robot_config_with_key(a.robot.as_deref(), a.pairing_key_file.as_deref())?,
        protocol: control_core::config::Protocol::seed000(),
        patient: a.patient.clone(),
        seed: a.seed,
        pseudonym: a.pseudonym.clone(),
        sessions_dir: a.sessions.clone(),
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
}

/// Parses `args` (the first is the program name), runs the command and returns the exit code.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout (exit 0) and errors to stderr (exit 2).
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(EXIT_BAD_INPUT));
        }
    };
    let result = match cli.command {
        None => console(&cli.console),
        Some(Command::Simulate(a)) => simulate::run(&a),
        Some(Command::Report(a)) => report::run(&a),
        Some(Command::Ellipse(a)) => ellipse::run(&a),
        Some(Command::Experiment(a)) => experiment::run(&a),
        Some(Command::Run(a)) => run::run(&a),
        Some(Command::Emulate(a)) => emulate::run(&a),
        Some(Command::Identify(a)) => identify::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Export(a)) => export::run(&a),
        Some(Command::Rerun(a)) => rerun::run(&a),
        Some(Command::Replay(a)) => replay(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("tonus: error: {e:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

/// A flag that SIGINT and SIGTERM set: long commands poll it and end cleanly.
///
/// # Errors
/// When the handler cannot be installed.
fn interrupt_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use anyhow::Context;
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&flag)).context("cannot install the signal handler")?;
    }
    Ok(flag)
}

/// Refuses an output (given by `option`, e.g. `--csv`) that is a folder, or an existing file
/// without `--overwrite`.
///
/// # Errors
/// Naming the path and what to do.
fn check_out(option: &str, out: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    if out.is_dir() {
        anyhow::bail!("{option} {} is a folder; give a file name", out.display());
    }
    if out.exists() && !overwrite {
        anyhow::bail!("{} exists; pass --overwrite to replace it", out.display());
    }
    Ok(())
}

/// Parses `--device`: `sim` (`None`) or `udp://HOST:PORT`.
///
/// # Errors
/// Naming the value and the two forms it may take.
fn parse_device(device: &str) -> anyhow::Result<Option<std::net::SocketAddr>> {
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
    if let Ok(addr) = host_port.parse() {
        return Ok(addr);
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

/// Parses a comma-separated list of exactly `N` numbers (`6,1.3,6`).
fn parse_list<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {N} comma-separated numbers, got {} in '{s}'", parts.len()));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p.parse().map_err(|_| format!("'{p}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{p}' is not a finite number"));
        }
        *o = v;
    }
    Ok(out)
}

/// Parses a finite number.
fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() { Ok(v) } else { Err(format!("'{s}' is not a finite number")) }
}

/// A pseudonym as given, refused when it holds a control character (a newline or an escape
/// would forge lines or colours wherever it is printed) or is empty.
fn pseudonym(s: &str) -> Result<String, String> {
    if s.trim().is_empty() {
        return Err("must not be empty".into());
    }
    match s.chars().find(|c| c.is_control()) {
        Some(c) => Err(format!("must not hold control characters, got {c:?} in {s:?}")),
        None => Ok(s.to_owned()),
    }
}

/// Parses a finite number greater than zero.
fn positive(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v > 0.0 { Ok(v) } else { Err(format!("must be greater than zero, got {s}")) }
}

/// Parses a finite number not below zero.
fn non_negative(s: &str) -> Result<f64, String> {
    let v = finite(s)?;
    if v >= 0.0 { Ok(v) } else { Err(format!("must not be negative, got {s}")) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn list_parsing() {
        assert_eq!(parse_list::<3>("1, 2.5,-3"), Ok([1.0, 2.5, -3.0]));
        assert!(parse_list::<3>("1,2").is_err());
        assert!(parse_list::<2>("1,x").is_err());
        assert!(parse_list::<1>("inf").is_err());
        assert!(positive("0").is_err() && positive("-1").is_err() && positive("2").is_ok());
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
