//! `tonus rerun FILE --out NEW [--mech-stiffness N_PER_M] [--stage S]`: re-runs a simulated
//! session from its recorded configuration, seed, faults and stage changes. With no change the
//! new file's samples are bit for bit the recorded ones; with changes it is a session that
//! `tonus report` can compare with the original.

use super::output::TripJson;
use super::progress::Progress;
use super::simulate::{Driving, Pace, Recorded, parse_stage, record};
use crate::disk::files;
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::model::stage::Stage;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use control_core::session::{EventKind, SafetyState, Session};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus rerun`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct RerunArgs {
    /// A session recorded on the simulator.
    pub file: PathBuf,
    /// Where to write the new session. Without it the re-run is recorded in the data folder
    /// (`--data`, or the platform's) for the recorded patient and registered.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The data folder to record into and register the re-run in (not with `--out`).
    #[command(flatten)]
    pub data: super::data::DataArgs,
    /// Another mechanical stiffness, N/m.
    #[arg(long, value_parser = super::args::bounded("--mech-stiffness"))]
    pub mech_stiffness: Option<f64>,
    /// Run the whole session in this stage (the recorded stage changes are dropped).
    #[arg(long, value_parser = parse_stage)]
    pub stage: Option<Stage>,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Print a JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// `rerun --json`.
#[derive(Debug, serde::Serialize)]
struct RerunJson {
    /// The new session.
    out: String,
    /// The file's name in the data folder's index (null with `--out`).
    registered: Option<String>,
    /// The session re-run.
    from: String,
    ticks: u64,
    trips: Vec<TripJson>,
    /// Why the recording failed (the re-run was stopped at once), or null.
    recording_error: Option<String>,
}

/// Runs `tonus rerun`.
///
/// # Errors
/// A file that is not a simulated session, or an output that cannot be written.
pub fn run(a: &RerunArgs) -> Result<ExitCode> {
    crate::disk::output::check_paths(&[("FILE", Some(&a.file))], &[("--out", a.out.as_deref())])?;
    if let Some(out) = &a.out {
        super::output::check_out("--out", out, a.overwrite)?;
    }
    let old = files::load_session(&a.file)?;
    let (setup, switches) = replan(&old, a)?;
    let mut destination = super::data::Destination::choose(a.out.as_deref(), &a.data, &old.header.patient_pseudonym)?;
    let runner = HeadlessRunner::new(setup).context("cannot re-run the session")?;
    // The re-run keeps the recorded session's start time: it reproduces that session (without
    // changes, byte for byte); the new file's own time says when the re-run happened.
    let mut header = runner.header();
    header.started_unix_secs = old.header.started_unix_secs;
    // A re-run interrupted by a signal leaves nothing: it can be made again.
    let out = destination.path()?;
    crate::signals::register_partial(&out);
    let writer = files::SessionFile::create(&out, &header)?;
    let progress = Progress::new(runner.total_ticks(), "re-running", a.json);
    let never = std::sync::atomic::AtomicBool::new(false);
    let driving = Driving { pace: Pace::Fast, interrupted: &never, progress: &progress };
    let Recorded { ticks, trip, recording_error } = record(runner, switches, writer, &driving, "the re-run");
    crate::signals::unregister_partial(&out);
    let registered = destination.register()?;
    if a.json {
        super::output::print_json(&RerunJson {
            out: out.display().to_string(),
            registered: registered.clone(),
            from: a.file.display().to_string(),
            ticks,
            trips: TripJson::list(trip.as_ref()),
            recording_error: recording_error.clone(),
        });
    } else if recording_error.is_none() {
        crate::outln!("re-ran {} into {} ({ticks} ticks)", crate::text::shown(&a.file), crate::text::shown(&out));
        if let Some(file) = &registered {
            crate::outln!("registered as {file}");
        }
    }
    Ok(super::exit::session_exit(recording_error.is_some(), trip.is_some()))
}

/// The recorded session's setup with the changes `a` asks for, and its stage changes (none
/// when `--stage` sets one stage for the whole run).
///
/// # Errors
/// When the session was not recorded on the simulator.
fn replan(old: &Session, a: &RerunArgs) -> Result<(SessionSetup, Vec<(Stage, f64)>)> {
    let h = &old.header;
    let Some(patient) = h.patient.clone() else {
        bail!("{}: recorded on {}, not on the simulator: there is nothing to re-run", a.file.display(), h.device);
    };
    if let Some([x, y]) = old.events.iter().find_map(|e| match e.kind {
        EventKind::Assessment { posture_m, .. } => Some(posture_m),
        _ => None,
    }) {
        bail!(
            "{}: an impedance assessment; its pulses are not in the recording's setup, so it cannot be re-run: \
             run `tonus assess --device sim --posture {},{} --seed {}` again",
            a.file.display(),
            x,
            y,
            h.seed
        );
    }
    let mut protocol = h.protocol.clone();
    if let Some(k) = a.mech_stiffness {
        protocol.mech_stiffness_n_per_m = k;
    }
    // An interrupted session re-runs only what was recorded. One that a safety trip ended
    // re-runs its whole planned length: unchanged, the same trip ends it at the same tick; with
    // changes, it may not trip at all and then runs to the end, to compare.
    let tripped = old.samples.last().is_some_and(|s| s.safety == SafetyState::Tripped);
    // Recorded up to the last sample's tick (a file recovered past a gap lacks some samples in
    // the middle, not its end).
    let ticks_recorded = old.samples.last().map_or(0.0, |s| (s.t_secs / h.dt_secs).round() + 1.0);
    let recorded_secs = if tripped { h.duration_secs } else { ticks_recorded * h.dt_secs };
    let setup = SessionSetup {
        robot: h.robot.clone(),
        protocol,
        patient,
        stage: a.stage.unwrap_or(h.initial_stage),
        duration_secs: recorded_secs.min(h.duration_secs).max(h.dt_secs),
        seed: h.seed,
        patient_pseudonym: h.patient_pseudonym.clone(),
        faults: h.faults.clone(),
    };
    let switches = if a.stage.is_some() {
        Vec::new()
    } else {
        old.events
            .iter()
            .filter_map(|e| match e.kind {
                EventKind::StageChange { to, .. } => Some((to, e.t_secs)),
                _ => None,
            })
            .collect()
    };
    Ok((setup, switches))
}
