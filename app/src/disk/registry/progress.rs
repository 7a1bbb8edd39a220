//! A patient's progress (`tonus progress`, the console's progress view): the registered
//! sessions in time order with their metrics per stage, and per stage the trend of the tracking
//! error and whether the change from the first sessions to the last exceeds the measurement's
//! own noise.
//!
//! The trend of a stage, over the sessions that have it (n of them, at least two): the
//! least-squares slope of the session's mean |error along the movement| against the session's
//! number; and the change `Δ` from the mean of the first `k` sessions to the mean of the last `k`
//! (`k = max(1, ⌊n/3⌋)`). The noise is the movement-to-movement spread within sessions: a
//! session's mean over its `m` movements has the standard error `s/√m` (`s` the sample s.d. of
//! the movements' errors); `σ_Δ = √(Σ_first se² + Σ_last se²)/k`, and the change exceeds the noise
//! when `|Δ| > 2 σ_Δ` (about 95 %, two-sided). Errors of neighbouring movements are correlated,
//! so `σ_Δ` is a lower bound of the true noise and the test leans to calling change real: read
//! `exceeds_noise` with the sessions' count.

use super::{AffectedSide, DataFolder, SessionEntry, index::StageSummary};
use crate::disk::dates;
use anyhow::Result;
use serde::Serialize;
use std::collections::BTreeMap;

/// `progress --json`.
#[derive(Debug, Serialize, PartialEq)]
pub struct ProgressJson {
    /// The patient.
    pub pseudonym: String,
    /// `left`, `right` or null.
    pub affected_side: Option<&'static str>,
    /// The patient's notes.
    pub notes: String,
    /// First and last session, UTC `YYYY-MM-DD HH:MM` (null without sessions).
    pub first_session: Option<String>,
    /// The last session's date.
    pub last_session: Option<String>,
    /// The sessions in time order.
    pub sessions: Vec<SessionJson>,
    /// Per stage (by name), the trend over the sessions that have it.
    pub trend: BTreeMap<String, Trend>,
}

/// One session of `progress --json`.
#[derive(Debug, Serialize, PartialEq)]
pub struct SessionJson {
    /// The file, relative to the data folder.
    pub file: String,
    /// Start, seconds since 1970.
    pub started_unix_secs: u64,
    /// Start, UTC `YYYY-MM-DD HH:MM`.
    pub date: String,
    /// Length, s.
    pub duration_secs: f64,
    /// SHA-256 of the file.
    pub content_hash: String,
    /// Metrics per stage, by name.
    pub stages: BTreeMap<String, StageSummary>,
    /// The impedance assessments in it.
    pub assessments: Vec<crate::disk::registry::index::AssessmentEntry>,
}

/// The trend of one stage (see the module doc).
#[derive(Debug, Serialize, PartialEq)]
pub struct Trend {
    /// The metric followed.
    pub metric: &'static str,
    /// Sessions with the stage.
    pub sessions: usize,
    /// Least-squares slope of the metric per session, m.
    pub slope_per_session_m: Option<f64>,
    /// Sessions in each of the first and last groups (`k`).
    pub compared_sessions: usize,
    /// Mean of the first `k` sessions, m.
    pub first_m: f64,
    /// Mean of the last `k` sessions, m.
    pub last_m: f64,
    /// `last − first`, m (negative: the error went down).
    pub change_m: f64,
    /// `σ_Δ` from the movement-to-movement spread, m (null when a session has fewer than two
    /// movements in the stage).
    pub noise_sd_m: Option<f64>,
    /// `|Δ| > 2 σ_Δ` (null when the noise is unknown or there are fewer than two sessions).
    pub exceeds_noise: Option<bool>,
    /// The force dead band (the assistance: lower is more help) at the end of the stage in
    /// the first session with it, N.
    pub dead_band_first_n: Option<f64>,
    /// In the last, N: where a plan's progression brought it.
    pub dead_band_last_n: Option<f64>,
}

/// The metric the trend follows.
pub const TREND_METRIC: &str = "mean_abs_error_movement_m";

/// The trend of `values` (the metric per session) with `se` (each session's standard error).
#[must_use]
pub fn trend(values: &[f64], se: &[Option<f64>]) -> Option<Trend> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let k = (n / 3).max(1);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (first_m, last_m) = (mean(&values[..k]), mean(&values[n - k..]));
    let slope = (n >= 2).then(|| {
        let xm = (n as f64 - 1.0) / 2.0;
        let ym = mean(values);
        let (sxy, sxx) = values.iter().enumerate().fold((0.0, 0.0), |(sxy, sxx), (i, y)| {
            let dx = i as f64 - xm;
            (dx.mul_add(y - ym, sxy), dx.mul_add(dx, sxx))
        });
        sxy / sxx
    });
    let groups: Vec<Option<f64>> = se[..k].iter().chain(&se[n - k..]).copied().collect();
    let noise = (n >= 2)
        .then(|| groups.iter().try_fold(0.0, |acc, s| s.map(|s| s.mul_add(s, acc))))
        .flatten()
        .map(|sum| sum.sqrt() / k as f64);
    let change = last_m - first_m;
    Some(Trend {
        metric: TREND_METRIC,
        sessions: n,
        slope_per_session_m: slope,
        compared_sessions: k,
        first_m,
        last_m,
        change_m: change,
        noise_sd_m: noise,
        exceeds_noise: noise.map(|s| change.abs() > 2.0 * s),
        dead_band_first_n: None,
        dead_band_last_n: None,
    })
}

/// The progress of the patient `pseudonym` in `folder`.
///
/// # Errors
/// An unknown patient, or an index that cannot be read.
pub fn progress_of(folder: &DataFolder, pseudonym: &str) -> Result<ProgressJson> {
    let p = folder.known_patient(pseudonym)?;
    let entries = folder.registry().sessions_of(&p.pseudonym)?;
    Ok(progress_from(p.pseudonym, p.affected_side, p.notes, &entries))
}

fn progress_from(
    pseudonym: String,
    side: Option<AffectedSide>,
    notes: String,
    entries: &[SessionEntry],
) -> ProgressJson {
    let sessions: Vec<SessionJson> = entries
        .iter()
        .map(|e| SessionJson {
            file: e.file.clone(),
            started_unix_secs: e.started_unix_secs,
            date: dates::utc_minute(e.started_unix_secs),
            duration_secs: e.duration_secs,
            content_hash: e.content_hash.clone(),
            stages: e.stages.iter().map(|s| (s.stage.clone(), s.clone())).collect(),
            assessments: e.assessments.clone(),
        })
        .collect();
    let mut stage_names: Vec<&String> = sessions.iter().flat_map(|s| s.stages.keys()).collect();
    stage_names.sort();
    stage_names.dedup();
    let trend = stage_names
        .into_iter()
        .filter_map(|name| {
            let of: Vec<&StageSummary> = sessions.iter().filter_map(|s| s.stages.get(name)).collect();
            let values: Vec<f64> = of.iter().map(|s| s.mean_abs_error_movement_m).collect();
            let se: Vec<Option<f64>> = of
                .iter()
                .map(|s| s.movement.error_movement_m_sd.map(|sd| sd / (s.movement.movements.max(1) as f64).sqrt()))
                .collect();
            trend(&values, &se).map(|t| {
                let t = Trend {
                    dead_band_first_n: of.first().and_then(|s| s.dead_band_end_n),
                    dead_band_last_n: of.last().and_then(|s| s.dead_band_end_n),
                    ..t
                };
                (name.clone(), t)
            })
        })
        .collect();
    ProgressJson {
        pseudonym,
        affected_side: side.map(AffectedSide::name),
        notes,
        first_session: sessions.first().map(|s| s.date.clone()),
        last_session: sessions.last().map(|s| s.date.clone()),
        sessions,
        trend,
    }
}
