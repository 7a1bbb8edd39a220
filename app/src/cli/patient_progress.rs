//! `tonus progress PSEUDONYM [--json] [--html OUT]`: a patient's registered sessions in time
//! order with their metrics per stage, and per stage the trend (the model and its method are in
//! [`crate::disk::registry::progress`]).

use super::data::DataArgs;
use super::output::print_json;
use crate::disk::dates;
pub use crate::disk::registry::progress::{ProgressJson, SessionJson, TREND_METRIC, Trend, progress_of, trend};
use crate::text::printable;
use anyhow::Result;
use clap::Args;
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

/// Runs `tonus progress`.
///
/// # Errors
/// An unknown patient, or a data folder that cannot be read.
pub fn run(a: &ProgressArgs) -> Result<ExitCode> {
    if let Some(out) = &a.html {
        super::output::check_out("--html", out, a.overwrite)?;
    }
    let folder = a.data.open_existing()?;
    let p = progress_of(&folder, &a.pseudonym)?;
    if let Some(out) = &a.html {
        let generated = dates::utc_minute(dates::unix_now().unwrap_or(0));
        crate::disk::output::write_whole(out, a.overwrite, &super::progress_html::html(&p, &generated))?;
        if !a.json {
            crate::outln!("wrote {}", crate::text::shown(out));
        }
    }
    if a.json {
        print_json(&p);
        return Ok(ExitCode::SUCCESS);
    }
    say_progress(&p, folder.dir());
    Ok(ExitCode::SUCCESS)
}

/// What `progress` without `--json` says: the patient, each session's error along the
/// movement per stage, and the trend per stage; of the data folder `dir`.
fn say_progress(p: &ProgressJson, dir: &std::path::Path) {
    crate::outln!(
        "progress of \"{}\" ({} side) in {}: {} session(s){}",
        printable(&p.pseudonym),
        p.affected_side.unwrap_or("unknown"),
        dir.display(),
        p.sessions.len(),
        match (&p.first_session, &p.last_session) {
            (Some(a), Some(b)) => format!(", {a} to {b}"),
            _ => String::new(),
        }
    );
    crate::outln!(
        "  {:<16} {:>7}  error along the movement per stage, mm (± movement-to-movement s.d.)",
        "date",
        "secs"
    );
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
        crate::outln!("  {:<16} {:>7.0}  {}", s.date, s.duration_secs, stages.join(", "));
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
        crate::outln!(
            "  trend {stage}: {:.2} → {:.2} mm over {} session(s) (first and last {}), change {:+.2} mm, {verdict}{assistance}",
            t.first_m * 1e3,
            t.last_m * 1e3,
            t.sessions,
            t.compared_sessions,
            t.change_m * 1e3
        );
    }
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
