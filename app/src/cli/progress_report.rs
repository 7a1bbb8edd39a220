//! `tonus report FOLDER`: progress across sessions — one row per session file in the folder
//! (told by content, whatever the file names), in time order (the session's recorded start; the
//! file's modification time only for files from before `simulate` recorded it), with its
//! stages and key metrics over the whole session.

use super::output::print_json;
use crate::disk::{dates, files};
use crate::text::printable;
use anyhow::{Context, Result};
use control_core::session::metrics::{SegmentMetrics, segment_metrics};
use control_core::session::{EventKind, Session};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::UNIX_EPOCH;

/// One row of the table.
struct Row {
    file: PathBuf,
    started_unix_secs: u64,
    session: Session,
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
                crate::errln!("tonus: warning: skipped {}: {e:#}", path.display());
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
        crate::errln!(
            "tonus: note: {} file(s) in {} are not sessions: {}",
            others.len(),
            dir.display(),
            others.join(", ")
        );
    }
    out.sort_by(|a, b| a.started_unix_secs.cmp(&b.started_unix_secs).then_with(|| a.file.cmp(&b.file)));
    Ok(out)
}

/// `report FOLDER --json`.
#[derive(Debug, Serialize)]
struct ProgressJson<'a> {
    folder: String,
    /// One per session, in time order.
    sessions: &'a [SessionJson<'a>],
}

/// `report FOLDER --json`: one session, its metrics over the whole session.
#[derive(Debug, Serialize)]
struct SessionJson<'a> {
    file: String,
    /// When it started, UTC, `YYYY-MM-DD HH:MM`.
    date: String,
    patient_pseudonym: &'a str,
    /// The stages it went through, each once, in the order first seen.
    stages: Vec<&'static str>,
    duration_secs: f64,
    samples: usize,
    mean_distance_m: f64,
    mean_abs_error_movement_m: f64,
    mean_abs_error_cross_m: f64,
    mean_abs_force_movement_n: f64,
    /// How many safety trips it recorded.
    trips: usize,
}

impl<'a> SessionJson<'a> {
    fn of(r: &'a Row) -> Self {
        let h = &r.session.header;
        let segs = segment_metrics(&r.session.samples, h.protocol.trajectory.movement_dir(), h.dt_secs);
        let n = r.session.samples.len().max(1) as f64;
        let weighted = |f: fn(&SegmentMetrics) -> f64| segs.iter().map(|s| f(s) * s.samples as f64).sum::<f64>() / n;
        let mut stages: Vec<&str> = Vec::new();
        for s in &segs {
            if !stages.contains(&s.stage.name()) {
                stages.push(s.stage.name());
            }
        }
        Self {
            file: r.file.display().to_string(),
            date: dates::utc_minute(r.started_unix_secs),
            patient_pseudonym: &h.patient_pseudonym,
            stages,
            duration_secs: r.session.samples.len() as f64 * h.dt_secs,
            samples: r.session.samples.len(),
            mean_distance_m: weighted(|s| s.mean_distance_m),
            mean_abs_error_movement_m: weighted(|s| s.mean_abs_error_movement_m),
            mean_abs_error_cross_m: weighted(|s| s.mean_abs_error_cross_m),
            mean_abs_force_movement_n: weighted(|s| s.mean_abs_force_movement_n),
            trips: r.session.events.iter().filter(|e| matches!(e.kind, EventKind::Trip { .. })).count(),
        }
    }
}

/// Runs the folder report.
///
/// # Errors
/// When the folder cannot be read.
pub fn run(dir: &Path, json: bool) -> Result<ExitCode> {
    let rows = rows(dir)?;
    let out: Vec<SessionJson> = rows.iter().map(SessionJson::of).collect();
    if json {
        print_json(&ProgressJson { folder: dir.display().to_string(), sessions: &out });
        return Ok(ExitCode::SUCCESS);
    }
    crate::outln!("progress in {} ({} sessions)", crate::text::shown(dir), out.len());
    crate::outln!(
        "  {:<16} {:<8} {:>7} {:>9} {:>10} {:>10} {:>9} {:>5}  stages",
        "date",
        "patient",
        "secs",
        "dist mm",
        "err mov mm",
        "err crs mm",
        "|F| mov N",
        "trips"
    );
    for v in &out {
        // The trip count unpadded, as the table has always printed it.
        crate::outln!(
            "  {:<16} {:<8} {:>7.0} {:>9.2} {:>10.2} {:>10.2} {:>9.2} {}  {}",
            v.date,
            printable(v.patient_pseudonym),
            v.duration_secs,
            v.mean_distance_m * 1e3,
            v.mean_abs_error_movement_m * 1e3,
            v.mean_abs_error_cross_m * 1e3,
            v.mean_abs_force_movement_n,
            v.trips,
            v.stages.join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
