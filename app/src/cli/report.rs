//! `tonus report`: metrics per stage segment of a saved session.

use super::print_json;
use crate::disk::files;
use anyhow::Result;
use clap::Args;
use control_core::session::EventKind;
use control_core::session::metrics::segment_metrics;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Session file, or a folder of them (a progress table, one row per session).
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `tonus report`.
///
/// # Errors
/// When the file cannot be read or is not a session.
pub fn run(a: &ReportArgs) -> Result<ExitCode> {
    if a.file.is_dir() {
        return super::progress_report::run(&a.file, a.json);
    }
    let session = files::load_session(&a.file)?;
    let h = &session.header;
    let segments = segment_metrics(&session.samples, h.protocol.trajectory.movement_dir(), h.dt_secs);
    let trips: Vec<(f64, String, String)> = session
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Trip { cause, detail } => Some((e.t_secs, cause.clone(), detail.clone())),
            _ => None,
        })
        .collect();
    if a.json {
        let segs: Vec<_> = segments
            .iter()
            .map(|m| {
                serde_json::json!({
                    "stage": m.stage.name(),
                    "start_secs": m.start_secs,
                    "duration_secs": m.duration_secs,
                    "mean_distance_m": m.mean_distance_m,
                    "mean_abs_error_movement_m": m.mean_abs_error_movement_m,
                    "mean_abs_error_cross_m": m.mean_abs_error_cross_m,
                    "mean_abs_force_movement_n": m.mean_abs_force_movement_n,
                    "mean_abs_force_cross_n": m.mean_abs_force_cross_n,
                    "samples": m.samples,
                })
            })
            .collect();
        let trips: Vec<_> =
            trips.iter().map(|(t, c, d)| serde_json::json!({"cause": c, "at_secs": t, "detail": d})).collect();
        print_json(&serde_json::json!({
            "file": a.file.display().to_string(),
            "format_version": h.format_version,
            "software_version": h.software_version,
            "patient_pseudonym": h.patient_pseudonym,
            "device": h.device,
            "virtual_patient": h.patient.as_ref().map(|p| p.name.clone()),
            "seed": h.seed,
            "mech_stiffness_n_per_m": h.protocol.mech_stiffness_n_per_m,
            "samples": session.samples.len(),
            "segments": segs,
            "trips": trips,
        }));
        return Ok(ExitCode::SUCCESS);
    }
    println!("session {}", a.file.display());
    println!(
        "  patient {} | device {}{} | seed {} | mechanical stiffness {} N/m | {} samples",
        h.patient_pseudonym,
        h.device,
        h.patient.as_ref().map(|p| format!(" ({})", p.name)).unwrap_or_default(),
        h.seed,
        h.protocol.mech_stiffness_n_per_m,
        session.samples.len()
    );
    println!();
    println!(
        "  {:<17} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "stage", "start s", "length s", "dist mm", "err mov mm", "err crs mm", "|F| mov N", "|F| crs N"
    );
    for m in &segments {
        println!(
            "  {:<17} {:>8.1} {:>8.1} {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>10.2}",
            m.stage.name(),
            m.start_secs,
            m.duration_secs,
            m.mean_distance_m * 1e3,
            m.mean_abs_error_movement_m * 1e3,
            m.mean_abs_error_cross_m * 1e3,
            m.mean_abs_force_movement_n,
            m.mean_abs_force_cross_n
        );
    }
    println!();
    if trips.is_empty() {
        println!("  no safety trips");
    } else {
        for (t, c, d) in &trips {
            println!("  trip {c} at {t:.3} s: {d}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
