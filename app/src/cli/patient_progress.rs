//! `tonus progress PSEUDONYM [--json]`: a patient's registered sessions in time order with
//! their metrics per stage, and per stage the trend of the tracking error and whether the
//! change from the first sessions to the last exceeds the measurement's own noise.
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

use super::data::DataArgs;
use super::print_json;
use crate::disk::dates;
use crate::disk::registry::{AffectedSide, DataFolder, SessionEntry, index::StageSummary};
use crate::text::printable;
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use std::collections::BTreeMap;
use std::process::ExitCode;

/// Arguments of `tonus progress`.
#[derive(Debug, Args)]
pub struct ProgressArgs {
    /// The patient's pseudonym.
    pub pseudonym: String,
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also write the progress as one self-contained, printable HTML file (inline SVG plots,
    /// the table, no external assets).
    #[arg(long, value_name = "OUT")]
    pub html: Option<std::path::PathBuf>,
    /// Replace `--html` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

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
    let entries = folder.registry().sessions_of(pseudonym)?;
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

/// Runs `tonus progress`.
///
/// # Errors
/// An unknown patient, or a data folder that cannot be read.
pub fn run(a: &ProgressArgs) -> Result<ExitCode> {
    if let Some(out) = &a.html {
        super::check_out("--html", out, a.overwrite)?;
    }
    let folder = a.data.open()?;
    let p = progress_of(&folder, &a.pseudonym)?;
    if let Some(out) = &a.html {
        let generated = dates::utc_minute(dates::unix_now().unwrap_or(0));
        crate::disk::output::write_whole(out, a.overwrite, &super::progress_html::html(&p, &generated))?;
        if !a.json {
            println!("wrote {}", out.display());
        }
    }
    if a.json {
        print_json(&p);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "progress of \"{}\" ({} side) in {}: {} session(s){}",
        printable(&p.pseudonym),
        p.affected_side.unwrap_or("unknown"),
        folder.dir().display(),
        p.sessions.len(),
        match (&p.first_session, &p.last_session) {
            (Some(a), Some(b)) => format!(", {a} to {b}"),
            _ => String::new(),
        }
    );
    println!("  {:<16} {:>7}  error along the movement per stage, mm (± movement-to-movement s.d.)", "date", "secs");
    for s in &p.sessions {
        let stages: Vec<String> = s
            .stages
            .values()
            .map(|st| {
                let k = st.dead_band_end_n.map_or_else(String::new, |d| format!(" (dead band {d:.2} N)"));
                match st.movement.error_movement_m_sd {
                    Some(sd) => format!("{} {:.2} ± {:.2}{k}", st.stage, st.mean_abs_error_movement_m * 1e3, sd * 1e3),
                    None => format!("{} {:.2}{k}", st.stage, st.mean_abs_error_movement_m * 1e3),
                }
            })
            .collect();
        println!("  {:<16} {:>7.0}  {}", s.date, s.duration_secs, stages.join(", "));
    }
    for (stage, t) in &p.trend {
        let verdict = match t.exceeds_noise {
            Some(true) => "exceeds the measurement noise",
            Some(false) => "within the measurement noise",
            None => "noise unknown",
        };
        let assistance = match (t.dead_band_first_n, t.dead_band_last_n) {
            (Some(a), Some(b)) if (a - b).abs() > 1e-9 => format!("; dead band {a:.2} → {b:.2} N"),
            _ => String::new(),
        };
        println!(
            "  trend {stage}: {:.2} → {:.2} mm over {} session(s) (first and last {}), change {:+.2} mm, {verdict}{assistance}",
            t.first_m * 1e3,
            t.last_m * 1e3,
            t.sessions,
            t.compared_sessions,
            t.change_m * 1e3
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trend_of_worked_values() {
        // Six sessions, errors 6, 5, 5, 4, 3, 3 mm; k = 2: first 5.5, last 3.0, Δ = −2.5 mm.
        // Slope: x̄ = 2.5, ȳ = 4.333; Σ dx·dy = (−2.5)(1.667) + (−1.5)(0.667) + (−0.5)(0.667)
        // + (0.5)(−0.333) + (1.5)(−1.333) + (2.5)(−1.333) = −11.0 (×1e-3); Σ dx² = 17.5 → −0.629 mm.
        let v = [6.0, 5.0, 5.0, 4.0, 3.0, 3.0].map(|x: f64| x * 1e-3);
        let se = [Some(0.5e-3); 6];
        let t = trend(&v, &se).expect("trend");
        assert_eq!(t.compared_sessions, 2);
        assert!((t.change_m + 2.5e-3).abs() < 1e-12);
        assert!((t.slope_per_session_m.expect("slope") + 11.0e-3 / 17.5).abs() < 1e-12);
        // σ_Δ = √(4 × 0.25)/2 = 0.5 mm; 2.5 > 1.0: exceeds.
        assert!((t.noise_sd_m.expect("noise") - 0.5e-3).abs() < 1e-12);
        assert_eq!(t.exceeds_noise, Some(true));
        // The same change with a noisy measurement (se 2 mm: σ_Δ 2 mm) does not.
        let t = trend(&v, &[Some(2e-3); 6]).expect("trend");
        assert_eq!(t.exceeds_noise, Some(false));
        // A session without a spread: the noise is unknown.
        let mut se = [Some(0.5e-3); 6];
        se[0] = None;
        assert_eq!(trend(&v, &se).expect("trend").exceeds_noise, None);
        // One session: no slope, no verdict.
        let one = trend(&v[..1], &se[1..2]).expect("one");
        assert_eq!((one.slope_per_session_m, one.exceeds_noise), (None, None));
        assert!(trend(&[], &[]).is_none());
    }
}
