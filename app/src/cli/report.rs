//! `tonus report`: metrics per stage segment of a saved session.

use super::output::TripJson;
use super::output::print_json;
use crate::disk::files;
use crate::text::printable;
use anyhow::Result;
use clap::Args;
use control_core::session::metrics::{SegmentMetrics, segment_metrics_within};
use control_core::session::movement::{self, MovementMetrics, MovementSummary};
use control_core::session::{EventKind, Session};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `tonus report`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct ReportArgs {
    /// Session file, or a folder of them (a progress table, one row per session).
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `report --json`.
#[derive(Debug, Serialize)]
struct ReportJson<'a> {
    file: String,
    format_version: u32,
    software_version: &'a str,
    patient_pseudonym: &'a str,
    device: &'a str,
    /// The simulator's virtual patient, by name (none on a robot).
    virtual_patient: Option<&'a str>,
    seed: u64,
    mech_stiffness_n_per_m: f64,
    samples: usize,
    segments: Vec<SegmentJson>,
    trips: &'a [TripJson],
    /// Time ranges lost to damage in the file (empty when it read whole).
    gaps: Vec<GapJson>,
    /// The impedance assessments recorded (seed 002), in time order.
    assessments: Vec<AssessmentJson>,
    /// Samples the recorder was too slow to take (null: the file was not closed).
    dropped_samples: Option<u64>,
    /// Loop events (parameter changes, trips, pauses) the control loop dropped because their
    /// consumer was behind (null: the file was not closed, or is older than the count).
    dropped_events: Option<u64>,
    /// The approaches to a stage's path, in time order (the guide's runtime chapter, "The approach").
    approaches: Vec<ApproachJson>,
}

/// `report --json`: an approach to a stage's path — the robot bringing the hand there before
/// the stage's own course starts — with the hand's peak speed and the handle's peak force
/// while it ran.
#[derive(Debug, Serialize)]
pub(super) struct ApproachJson {
    pub stage: &'static str,
    pub start_secs: f64,
    /// When it ended (null: the session ended first).
    pub end_secs: Option<f64>,
    pub from_m: [f64; 2],
    pub to_m: [f64; 2],
    pub distance_m: f64,
    /// How long it was planned to take (pauses not counted), s.
    pub duration_secs: f64,
    /// It reached the path (false: a change or a trip cut it short, or the session ended).
    pub completed: bool,
    /// The hand's peak speed while it ran, m/s.
    pub peak_speed_m_per_s: f64,
    /// The handle force's peak while it ran, N.
    pub peak_force_n: f64,
    /// The hand's speed and the handle force when it began (its first sample): what the stage
    /// left gave the hand (force training's circle runs at 157 mm/s against a 30 N push), which
    /// the approach brakes and fades out.
    pub entry_speed_m_per_s: f64,
    pub entry_force_n: f64,
    /// The peaks once what the stage left has faded: after two stage ramps from its start (null
    /// when it ended sooner). These are what the approach bounds hold to (the guide's runtime chapter).
    pub settled_peak_speed_m_per_s: Option<f64>,
    pub settled_peak_force_n: Option<f64>,
}

/// The session's approaches, each with the peaks of its samples.
pub(super) fn approaches(session: &Session) -> Vec<ApproachJson> {
    let mut out: Vec<ApproachJson> = Vec::new();
    for e in &session.events {
        match e.kind {
            EventKind::ApproachStarted { stage, from_m, to_m, duration_secs } => out.push(ApproachJson {
                stage: stage.name(),
                start_secs: e.t_secs,
                end_secs: None,
                from_m,
                to_m,
                distance_m: (to_m[0] - from_m[0]).hypot(to_m[1] - from_m[1]),
                duration_secs,
                completed: false,
                peak_speed_m_per_s: 0.0,
                peak_force_n: 0.0,
                entry_speed_m_per_s: 0.0,
                entry_force_n: 0.0,
                settled_peak_speed_m_per_s: None,
                settled_peak_force_n: None,
            }),
            EventKind::ApproachEnded { completed, .. } => {
                if let Some(a) = out.last_mut().filter(|a| a.end_secs.is_none()) {
                    a.end_secs = Some(e.t_secs);
                    a.completed = completed;
                }
            }
            _ => {}
        }
    }
    let settles_after_secs = 2.0 * session.header.protocol.stage_ramp_secs;
    let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
    for a in &mut out {
        let end = a.end_secs.unwrap_or(f64::INFINITY);
        let settled_from = a.start_secs + settles_after_secs;
        let mut first = true;
        for s in session.samples.iter().filter(|s| s.t_secs >= a.start_secs && s.t_secs <= end) {
            let (v, f) = (finite(s.tip_velocity_m_per_s.norm()), finite(s.force_n.norm()));
            if first {
                (a.entry_speed_m_per_s, a.entry_force_n, first) = (v, f, false);
            }
            a.peak_speed_m_per_s = a.peak_speed_m_per_s.max(v);
            a.peak_force_n = a.peak_force_n.max(f);
            if s.t_secs >= settled_from {
                a.settled_peak_speed_m_per_s = Some(a.settled_peak_speed_m_per_s.unwrap_or(0.0).max(v));
                a.settled_peak_force_n = Some(a.settled_peak_force_n.unwrap_or(0.0).max(f));
            }
        }
    }
    out
}

/// `report --json`: an impedance assessment recorded in the session (matrices by rows).
#[derive(Debug, Serialize)]
struct AssessmentJson {
    at_secs: f64,
    posture_m: [f64; 2],
    from_secs: f64,
    to_secs: f64,
    mass_kg: [[f64; 2]; 2],
    damping_ns_per_m: [[f64; 2]; 2],
    stiffness_n_per_m: [[f64; 2]; 2],
    r_squared: f64,
    residual_rms_n: f64,
}

/// The session's assessments.
fn assessments(session: &Session) -> Vec<AssessmentJson> {
    session
        .events
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::Assessment {
                posture_m,
                from_secs,
                to_secs,
                mass_kg,
                damping_ns_per_m,
                stiffness_n_per_m,
                r_squared,
                residual_rms_n,
            } => Some(AssessmentJson {
                at_secs: e.t_secs,
                posture_m,
                from_secs,
                to_secs,
                mass_kg,
                damping_ns_per_m,
                stiffness_n_per_m,
                r_squared,
                residual_rms_n,
            }),
            _ => None,
        })
        .collect()
}

/// `report --json`: a time range lost to damage, s.
#[derive(Debug, Serialize)]
struct GapJson {
    from_secs: f64,
    to_secs: f64,
}

/// `report --json`: one stage segment's metrics (SPEC §3.6).
#[derive(Debug, Serialize)]
pub(super) struct SegmentJson {
    stage: &'static str,
    start_secs: f64,
    duration_secs: f64,
    mean_distance_m: f64,
    mean_abs_error_movement_m: f64,
    mean_abs_error_cross_m: f64,
    mean_abs_force_movement_n: f64,
    mean_abs_force_cross_n: f64,
    samples: usize,
    /// A force-training segment only (seed 001's figures; the guide's force-training chapter).
    #[serde(skip_serializing_if = "Option::is_none")]
    force_training: Option<control_core::session::metrics::ForceTrainingMetrics>,
    /// A reach segment only (seed 002's `t_v` and `E`; the guide's impedance chapter).
    #[serde(skip_serializing_if = "Option::is_none")]
    reach: Option<control_core::session::metrics::ReachMetrics>,
    /// The clinical movement metrics' means over the segment's whole movements (the guide's
    /// "Clinical movement metrics"); left out where no movements were given (the experiment's
    /// per-run metrics).
    #[serde(skip_serializing_if = "Option::is_none")]
    movement: Option<MovementSummary>,
    /// Each whole movement's metrics.
    #[serde(skip_serializing_if = "Option::is_none")]
    movements: Option<Vec<MovementMetrics>>,
}

impl SegmentJson {
    /// `m` with the movements of `all` that start in it.
    fn with_movements(m: &SegmentMetrics, all: &[MovementMetrics]) -> Self {
        let end = m.start_secs + m.duration_secs;
        let mine: Vec<MovementMetrics> = all
            .iter()
            .filter(|v| v.stage == m.stage && v.start_secs >= m.start_secs && v.start_secs < end)
            .copied()
            .collect();
        Self { movement: Some(movement::summary(&mine, m.stage)), movements: Some(mine), ..Self::of(m) }
    }

    pub(super) fn of(m: &SegmentMetrics) -> Self {
        Self {
            stage: m.stage.name(),
            start_secs: m.start_secs,
            duration_secs: m.duration_secs,
            mean_distance_m: m.mean_distance_m,
            mean_abs_error_movement_m: m.mean_abs_error_movement_m,
            mean_abs_error_cross_m: m.mean_abs_error_cross_m,
            mean_abs_force_movement_n: m.mean_abs_force_movement_n,
            mean_abs_force_cross_n: m.mean_abs_force_cross_n,
            samples: m.samples,
            force_training: m.force_training,
            reach: m.reach,
            movement: None,
            movements: None,
        }
    }
}

/// The session's segment metrics and, on a second thread meanwhile, its movements' clinical
/// metrics.
///
/// # Errors
/// When the second thread cannot be started.
pub(super) fn metrics_of(session: &Session) -> Result<(Vec<SegmentMetrics>, Vec<MovementMetrics>)> {
    let h = &session.header;
    let u = h.protocol.trajectory.movement_dir();
    std::thread::scope(|scope| {
        let movements = std::thread::Builder::new()
            .name("movement-metrics".into())
            .spawn_scoped(scope, || movement::movement_metrics(&session.samples, u, h.dt_secs))?;
        let segments =
            segment_metrics_within(&session.samples, u, h.dt_secs, h.protocol.force_training.converged_error_m);
        let movements = movements.join().map_err(|_| anyhow::anyhow!("the movement metrics failed"))?;
        Ok((segments, movements))
    })
}

/// Runs `tonus report`.
///
/// # Errors
/// When the file cannot be read or is not a session.
pub fn run(a: &ReportArgs) -> Result<ExitCode> {
    if a.file.is_dir() {
        return super::progress_report::run(&a.file, a.json);
    }
    let recovered = files::load_recovered(&a.file)?;
    let session = recovered.session;
    let h = &session.header;
    let (segments, movements) = metrics_of(&session)?;
    // The trips as the session recorded them (their cause and sentence are text in the file).
    let trips: Vec<TripJson> = session
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Trip { cause, detail } => {
                Some(TripJson { cause: cause.clone(), at_secs: e.t_secs, detail: detail.clone() })
            }
            _ => None,
        })
        .collect();
    if a.json {
        print_json(&ReportJson {
            file: a.file.display().to_string(),
            format_version: h.format_version,
            software_version: &h.software_version,
            patient_pseudonym: &h.patient_pseudonym,
            device: &h.device,
            virtual_patient: h.patient.as_ref().map(|p| p.name.as_str()),
            seed: h.seed,
            mech_stiffness_n_per_m: h.protocol.mech_stiffness_n_per_m,
            samples: session.samples.len(),
            segments: segments.iter().map(|m| SegmentJson::with_movements(m, &movements)).collect(),
            trips: &trips,
            gaps: recovered.gaps.iter().map(|&(from_secs, to_secs)| GapJson { from_secs, to_secs }).collect(),
            assessments: assessments(&session),
            dropped_samples: recovered.dropped_samples,
            dropped_events: recovered.dropped_events,
            approaches: approaches(&session),
        });
    } else {
        print_table(&a.file, &session, &segments, &movements, &trips);
        print_drops(recovered.dropped_samples, recovered.dropped_events);
    }
    Ok(ExitCode::SUCCESS)
}

/// What the session lost on its way to the file, when it lost anything (a file not closed
/// says nothing: its summary was never written).
fn print_drops(samples: Option<u64>, events: Option<u64>) {
    let (samples, events) = (samples.unwrap_or(0), events.unwrap_or(0));
    if samples > 0 || events > 0 {
        crate::outln!(
            "  dropped: {samples} samples (the recorder was behind), {events} loop events (their consumer was behind)"
        );
    }
}

/// `v × k` with `d` decimals, `-` when there is none.
fn scaled(v: Option<f64>, k: f64, d: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{:.d$}", v * k))
}

/// The line of a segment's movements' clinical metrics (none without whole movements).
fn print_movements(m: &SegmentMetrics, movements: &[MovementMetrics]) {
    let mv = SegmentJson::with_movements(m, movements).movement.unwrap_or_default();
    if mv.movements > 0 {
        let v = scaled;
        crate::outln!(
            "    movements: {} | SPARC {} | LDLJ {} | path ratio {} | speed peaks {} | speed mean {} / peak {} mm/s | time {} s",
            mv.movements,
            v(mv.sparc_mean, 1.0, 2),
            v(mv.ldlj_mean, 1.0, 2),
            v(mv.path_length_ratio_mean, 1.0, 2),
            v(mv.speed_peaks_mean, 1.0, 1),
            v(mv.mean_speed_m_per_s, 1e3, 0),
            v(mv.peak_speed_m_per_s, 1e3, 0),
            v(mv.movement_time_secs_mean, 1.0, 2),
        );
    }
}

/// A segment's row of the report, its movements, and its force training and reach lines.
fn print_segment(m: &SegmentMetrics, movements: &[MovementMetrics]) {
    crate::outln!(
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
    print_movements(m, movements);
    if let Some(f) = m.force_training {
        let mm = |v: Option<f64>| scaled(v, 1e3, 1);
        let n = |v: Option<f64>| scaled(v, 1.0, 2);
        let on_path = f.position_converged_secs.map_or_else(
            || format!("never on the path (< {:.0} mm)", f.converged_error_m * 1e3),
            |t| format!("on the path (< {:.0} mm) after {t:.2} s", f.converged_error_m * 1e3),
        );
        crate::outln!(
            "    force training: {on_path} | α min {:.3}, mean after {} | position RMSE {} mm | F_r−F_d′ RMSE {} N | F_h−F_d RMSE {} N",
            f.alpha_min,
            n(f.alpha_mean_after_convergence),
            mm(f.position_rmse_m),
            n(f.force_rmse_n),
            n(f.patient_force_rmse_n),
        );
    }
    if let Some(r) = m.reach {
        let v = scaled;
        crate::outln!(
            "    reach: {} trials | t_v {} s (s.d. {}) | E {} mm (s.d. {})",
            r.trials,
            v(r.t_v_secs_mean, 1.0, 3),
            v(r.t_v_secs_sd, 1.0, 3),
            v(r.error_m_mean, 1e3, 2),
            v(r.error_m_sd, 1e3, 2),
        );
    }
}

/// A line per impedance assessment recorded in `session`.
fn print_assessments(session: &Session) {
    for a in assessments(session) {
        let (m, b, k) = (a.mass_kg, a.damping_ns_per_m, a.stiffness_n_per_m);
        crate::outln!(
            "  impedance assessment at ({:.0}, {:.0}) mm, {:.1}–{:.1} s: K [[{:.0}, {:.0}], [{:.0}, {:.0}]] N/m, \
             B [[{:.1}, {:.1}], [{:.1}, {:.1}]] N·s/m, M [[{:.2}, {:.2}], [{:.2}, {:.2}]] kg, R² {:.3}",
            a.posture_m[0] * 1e3,
            a.posture_m[1] * 1e3,
            a.from_secs,
            a.to_secs,
            k[0][0],
            k[0][1],
            k[1][0],
            k[1][1],
            b[0][0],
            b[0][1],
            b[1][0],
            b[1][1],
            m[0][0],
            m[0][1],
            m[1][0],
            m[1][1],
            a.r_squared
        );
    }
}

/// The report as text: the session's header line, a row per segment, the trips.
fn print_table(
    file: &Path,
    session: &Session,
    segments: &[SegmentMetrics],
    movements: &[MovementMetrics],
    trips: &[TripJson],
) {
    let h = &session.header;
    crate::outln!("session {}", crate::text::shown(file));
    crate::outln!(
        "  patient {} | device {}{}{} | mechanical stiffness {} N/m | {} samples",
        printable(&h.patient_pseudonym),
        printable(&h.device),
        h.patient.as_ref().map(|p| format!(" ({})", printable(&p.name))).unwrap_or_default(),
        // A seed means something only for the simulator (it drew the virtual patient).
        if h.patient.is_some() { format!(" | seed {}", h.seed) } else { String::new() },
        h.protocol.mech_stiffness_n_per_m,
        session.samples.len()
    );
    crate::outln!();
    crate::outln!(
        "  {:<17} {:>8} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "stage",
        "start s",
        "length s",
        "dist mm",
        "err mov mm",
        "err crs mm",
        "|F| mov N",
        "|F| crs N"
    );
    for m in segments {
        print_segment(m, movements);
    }
    print_assessments(session);
    print_approaches(session);
    crate::outln!();
    if trips.is_empty() {
        crate::outln!("  no safety trips");
    } else {
        for t in trips {
            crate::outln!("  trip {} at {:.3} s: {}", printable(&t.cause), t.at_secs, printable(&t.detail));
        }
    }
}

/// The report's line per approach.
fn print_approaches(session: &Session) {
    for a in approaches(session) {
        crate::outln!(
            "  approach to the {} path at {:.1} s: {:.0} mm from ({:.0}, {:.0}) to ({:.0}, {:.0}) mm in {:.1} s{} | hand speed peak {:.0} mm/s | handle force peak {:.1} N | at its start {:.0} mm/s, {:.1} N{}",
            a.stage,
            a.start_secs,
            a.distance_m * 1e3,
            a.from_m[0] * 1e3,
            a.from_m[1] * 1e3,
            a.to_m[0] * 1e3,
            a.to_m[1] * 1e3,
            a.duration_secs,
            match (a.completed, a.end_secs) {
                (true, _) => String::new(),
                (false, Some(t)) => format!(", cut short at {t:.1} s"),
                (false, None) => ", not ended when the session did".to_owned(),
            },
            a.peak_speed_m_per_s * 1e3,
            a.peak_force_n,
            a.entry_speed_m_per_s * 1e3,
            a.entry_force_n,
            match (a.settled_peak_speed_m_per_s, a.settled_peak_force_n) {
                (Some(v), Some(f)) => format!(" | once that faded {:.0} mm/s, {f:.1} N", v * 1e3),
                _ => String::new(),
            },
        );
    }
}
