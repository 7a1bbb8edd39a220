//! `tonus report FOLDER`: progress across sessions — one row per session file in the folder
//! (told by content, whatever the file names), in time order (the session's recorded start; the
//! file's modification time only for files from before `simulate` recorded it), with its
//! stages and key metrics over the whole session.

use super::print_json;
use crate::disk::files;
use anyhow::{Context, Result};
use control_core::session::Session;
use control_core::session::metrics::segment_metrics;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::UNIX_EPOCH;

/// One row of the table.
struct Row {
    file: PathBuf,
    started_unix_secs: u64,
    session: Session,
}

fn date(unix_secs: u64) -> String {
    let (d, rem) = (unix_secs / 86_400, unix_secs % 86_400);
    let (y, m, day) = crate::live::civil_from_days(d.cast_signed());
    format!("{y:04}-{m:02}-{day:02} {:02}:{:02}", rem / 3600, rem % 3600 / 60)
}

fn rows(dir: &Path) -> Result<Vec<Row>> {
    let mut out = Vec::new();
    let mut others = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read the folder {}", dir.display()))?;
    for e in entries {
        let path = e.with_context(|| format!("cannot read the folder {}", dir.display()))?.path();
        if !path.is_file() {
            continue;
        }
        // Sessions are told by their content, whatever their names (SPEC §8); exports and
        // notes next to them are left out, and said so once below.
        if !crate::disk::recording::looks_like_mcap(&path) {
            others.push(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
            continue;
        }
        // A file that is not a session is reported by name and skipped; the others still count.
        let session = match files::load_session(&path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("tonus: warning: skipped {}: {e:#}", path.display());
                continue;
            }
        };
        let mtime = std::fs::metadata(&path)
            .and_then(|m| m.modified())
            .ok()
            .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_secs());
        let started_unix_secs = session.header.started_unix_secs.unwrap_or(mtime);
        out.push(Row { file: path, started_unix_secs, session });
    }
    if !others.is_empty() {
        others.sort();
        eprintln!("tonus: note: {} file(s) in {} are not sessions: {}", others.len(), dir.display(), others.join(", "));
    }
    out.sort_by(|a, b| a.started_unix_secs.cmp(&b.started_unix_secs).then_with(|| a.file.cmp(&b.file)));
    Ok(out)
}

/// Runs the folder report.
///
/// # Errors
/// When the folder cannot be read.
pub fn run(dir: &Path, json: bool) -> Result<ExitCode> {
    let rows = rows(dir)?;
    let mut out = Vec::new();
    for r in &rows {
        let h = &r.session.header;
        let segs = segment_metrics(&r.session.samples, h.protocol.trajectory.movement_dir(), h.dt_secs);
        let n = r.session.samples.len().max(1) as f64;
        let weighted = |f: fn(&control_core::session::metrics::SegmentMetrics) -> f64| {
            segs.iter().map(|s| f(s) * s.samples as f64).sum::<f64>() / n
        };
        let mut stages: Vec<&str> = Vec::new();
        for s in &segs {
            if !stages.contains(&s.stage.name()) {
                stages.push(s.stage.name());
            }
        }
        out.push(serde_json::json!({
            "file": r.file.display().to_string(),
            "date": date(r.started_unix_secs),
            "patient_pseudonym": h.patient_pseudonym,
            "stages": stages,
            "duration_secs": r.session.samples.len() as f64 * h.dt_secs,
            "samples": r.session.samples.len(),
            "mean_distance_m": weighted(|s| s.mean_distance_m),
            "mean_abs_error_movement_m": weighted(|s| s.mean_abs_error_movement_m),
            "mean_abs_error_cross_m": weighted(|s| s.mean_abs_error_cross_m),
            "mean_abs_force_movement_n": weighted(|s| s.mean_abs_force_movement_n),
            "trips": r.session.events.iter().filter(|e| matches!(e.kind, control_core::session::EventKind::Trip { .. })).count(),
        }));
    }
    if json {
        print_json(&serde_json::json!({"folder": dir.display().to_string(), "sessions": out}));
        return Ok(ExitCode::SUCCESS);
    }
    println!("progress in {} ({} sessions)", dir.display(), out.len());
    println!(
        "  {:<16} {:<8} {:>7} {:>9} {:>10} {:>10} {:>9} {:>5}  stages",
        "date", "patient", "secs", "dist mm", "err mov mm", "err crs mm", "|F| mov N", "trips"
    );
    for v in &out {
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let stages: Vec<&str> =
            v["stages"].as_array().map(|a| a.iter().filter_map(|s| s.as_str()).collect()).unwrap_or_default();
        println!(
            "  {:<16} {:<8} {:>7.0} {:>9.2} {:>10.2} {:>10.2} {:>9.2} {:>5}  {}",
            v["date"].as_str().unwrap_or(""),
            v["patient_pseudonym"].as_str().unwrap_or(""),
            f("duration_secs"),
            f("mean_distance_m") * 1e3,
            f("mean_abs_error_movement_m") * 1e3,
            f("mean_abs_error_cross_m") * 1e3,
            f("mean_abs_force_movement_n"),
            v["trips"],
            stages.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
