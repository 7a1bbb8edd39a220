//! `tonus bench record`: the size per tick of a long simulated session's file, and the time to
//! read it back and report it.

use super::scratch::Scratch;
use anyhow::{Context, Result};
use clap::Args;
use control_core::config::{PatientConfig, Protocol};
use control_core::model::stage::Stage;
use control_core::session::runner::SessionSetup;
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `tonus bench record`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct RecordBenchArgs {
    /// Length of the simulated session, minutes.
    #[arg(long, default_value_t = 30.0, value_parser = super::args::bounded("--minutes"))]
    pub minutes: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `bench record --json`.
#[derive(Debug, Serialize)]
struct RecordBenchJson {
    minutes: f64,
    ticks: u64,
    /// The session file's size.
    bytes: u64,
    bytes_per_tick: f64,
    simulate_and_write_secs: f64,
    /// Reading the file back and computing its segment metrics.
    report_secs: f64,
    segments: usize,
    /// Whole movements whose clinical metrics the report computed.
    movements: usize,
    /// The movements' metrics alone on one thread (in `report_secs` they run beside the
    /// segments).
    movement_secs: f64,
    /// The most memory the process held while it read the file back and reported it, bytes
    /// (`null` where the system cannot say: no `/proc/self/clear_refs`).
    report_peak_rss_bytes: Option<u64>,
}

/// Runs `tonus bench record`: a simulated session of `--minutes` written to a scratch file, its
/// size, and the time to read it back and report it.
pub(super) fn bench_record(a: &RecordBenchArgs) -> Result<ExitCode> {
    let setup = SessionSetup {
        robot: crate::disk::files::robot_config(None)?,
        protocol: Protocol::seed000(),
        patient: PatientConfig::builtin("healthy")?,
        stage: Stage::ActiveAssistive,
        duration_secs: a.minutes * 60.0,
        seed: 1,
        patient_pseudonym: "bench".into(),
        faults: Vec::new(),
    };
    let path = std::env::temp_dir().join(format!("tonus-bench-record-{}.session", std::process::id()));
    let (scratch, ticks, write_secs) = write_session(setup, &path)?;
    let bytes = std::fs::metadata(&path).map(|m| m.len()).context("the file")?;
    // The peak from here on is the report's, not the simulation's.
    let peak_reset = reset_peak_rss();
    let (segments, movements, movement_secs, report_secs) = time_report(&path)?;
    let report_peak_rss_bytes = peak_reset.then(peak_rss_bytes).flatten();
    drop(scratch);
    let result = RecordBenchJson {
        minutes: a.minutes,
        ticks,
        bytes,
        bytes_per_tick: bytes as f64 / ticks.max(1) as f64,
        simulate_and_write_secs: write_secs,
        report_secs,
        segments,
        movements,
        movement_secs,
        report_peak_rss_bytes,
    };
    if a.json {
        super::output::print_json(&result);
    } else {
        print_record(&result);
    }
    Ok(ExitCode::SUCCESS)
}

/// Simulates the session of `setup` and records it at `path`: the scratch file (removed when
/// dropped), the ticks recorded, and the time it took, s.
fn write_session(setup: SessionSetup, path: &std::path::Path) -> Result<(Scratch, u64, f64)> {
    let start = Instant::now();
    let mut runner = control_core::session::runner::HeadlessRunner::new(setup).context("simulator")?;
    let scratch = Scratch::new(path.to_owned());
    // The scratch file is removed in every case; an error names the OS's reason only.
    let scratch_failed =
        |e: anyhow::Error| anyhow::anyhow!("cannot write the scratch session {}: {}", path.display(), e.root_cause());
    let mut file = crate::disk::recording::create(path, &runner.header()).map_err(scratch_failed)?;
    while let Some(s) = runner.step() {
        file.push(&s).map_err(scratch_failed)?;
    }
    let ticks = file.samples();
    file.finish(&runner.finish(), 0).map_err(scratch_failed)?;
    Ok((scratch, ticks, start.elapsed().as_secs_f64()))
}

/// Reads the session at `path` back and reports it as `report` does: the segments, and the
/// clinical metrics of every whole movement on a second thread meanwhile. The segments, the
/// movements, the movements' metrics alone (s), and the report without them (s).
fn time_report(path: &std::path::Path) -> Result<(usize, usize, f64, f64)> {
    let start = Instant::now();
    let session = crate::disk::files::load_session(path)?;
    // As `report` does: the segments, and the clinical metrics of every whole movement on a
    // second thread meanwhile (timed alone below).
    let (segs, _) = super::report::metrics_of(&session)?;
    let movements_from = Instant::now();
    let h = &session.header;
    let movements = control_core::session::movement::movement_metrics(
        &session.samples,
        h.protocol.trajectory.movement_dir(),
        h.dt_secs,
    )
    .len();
    let movement_secs = movements_from.elapsed().as_secs_f64();
    let report_secs = start.elapsed().as_secs_f64() - movement_secs;
    Ok((segs.len(), movements, movement_secs, report_secs))
}

/// Starts the process's peak resident memory over from what it holds now (Linux: `5` written
/// to `/proc/self/clear_refs`); whether it could.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The process's peak resident memory since it started or since [`reset_peak_rss`], bytes
/// (`VmHWM` of `/proc/self/status`), if the system says.
fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?;
    let kib: u64 = line.trim().strip_suffix("kB")?.trim().parse().ok()?;
    Some(kib * 1024)
}

/// The result of `bench record` as a line of text.
fn print_record(r: &RecordBenchJson) {
    let movements = r.movements;
    let movement_secs = r.movement_secs;
    let peak = r.report_peak_rss_bytes.map_or_else(|| "not known".to_owned(), |b| format!("{:.0} MB", b as f64 / 1e6));
    crate::outln!(
        "{:.0} min at 1 kHz: {} ticks, {:.1} MB, {:.1} bytes per tick (target ≤ 90, format 3: a protobuf message per tick); simulate+write {:.2} s; read + report {:.2} s (target ≤ 1 s; the clinical metrics of its {movements} movements, on a second thread, take {movement_secs:.2} s alone), peak memory while reporting {peak}",
        r.minutes,
        r.ticks,
        r.bytes as f64 / 1e6,
        r.bytes_per_tick,
        r.simulate_and_write_secs,
        r.report_secs
    );
}
