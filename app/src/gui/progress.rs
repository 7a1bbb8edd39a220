//! The progress view of the chosen patient: the same numbers as `tonus progress` (one model,
//! in [`crate::disk::registry::progress`]) as `egui_plot` trend plots — the tracking error per
//! session and stage with its standard error, the movements' smoothness (SPARC) and the force
//! dead band a plan's progression reached — under a summary per stage.

use super::action::{Action, PatientAction};
use super::session::Session;
use super::theme;
use crate::disk::registry::index::StageSummary;
use crate::disk::registry::progress::ProgressJson;
use egui::{Color32, RichText};
use egui_plot::{Line, Plot, PlotPoints, PlotUi, Points};

/// The progress window, while it is open.
pub fn progress_ui(ctx: &egui::Context, s: &Session, out: &mut Vec<Action>) {
    let Some(f) = s.folder() else { return };
    if !f.progress_open() {
        return;
    }
    let mut open = true;
    let title =
        format!("Progress — {}", f.chosen().map_or_else(String::new, |p| crate::text::printable(p).into_owned()));
    egui::Window::new(title)
        .id(egui::Id::unique("progress-view"))
        .open(&mut open)
        .default_size([880.0, 720.0])
        .default_pos([360.0, 70.0])
        .show(ctx, |ui| match f.progress() {
            Some(p) => progress_view_ui(ui, p),
            None => {
                ui.label(f.error().unwrap_or("no progress read yet"));
            }
        });
    if !open {
        out.push(Action::Patient(PatientAction::ShowProgress(false)));
    }
}

/// Colours per stage, by name (the order of [`control_core::Stage::ALL`]).
fn stage_colour(name: &str) -> Color32 {
    let i = control_core::Stage::ALL.iter().position(|s| s.name() == name).unwrap_or(0);
    [theme::CURSOR, theme::TARGET, theme::FORCE, theme::COMMANDED, theme::MECHANICAL, theme::DESIRED_FORCE, theme::LINK]
        [i % 7]
}

/// One patient's progress: the summary per stage, then three plots over the sessions.
fn progress_view_ui(ui: &mut egui::Ui, p: &ProgressJson) {
    summary_ui(ui, p);
    if p.sessions.is_empty() {
        return;
    }
    let stages: Vec<&String> = p.trend.keys().collect();
    // One legend for the three plots (over none of their data): each stage's colour and name.
    ui.horizontal(|ui| {
        ui.label("stages:");
        for stage in &stages {
            ui.label(RichText::new(format!("— {stage}")).color(stage_colour(stage)).strong());
        }
    });
    let height = ((ui.available_height() - 90.0) / 3.0).max(120.0);
    ui.label(RichText::new("mean |error along the movement| per session (mm), ± standard error").strong());
    trend_plot(ui, "progress-error", height, |plot| {
        for stage in &stages {
            let pts = series(p, &|s| Some(s.mean_abs_error_movement_m * 1e3), stage);
            line_and_points(plot, stage, pts);
            error_bars(plot, p, stage);
        }
    });
    ui.label(RichText::new("smoothness: mean SPARC of the movements (closer to 0 is smoother)").strong());
    trend_plot(ui, "progress-sparc", height, |plot| {
        for stage in &stages {
            line_and_points(plot, stage, series(p, &|s| s.movement.sparc_mean, stage));
        }
    });
    ui.label(RichText::new("force dead band at the stage's end (N): the assistance, lower is more help").strong());
    trend_plot(ui, "progress-dead-band", height, |plot| {
        for stage in &stages {
            let pts = series(p, &|s| s.dead_band_end_n, stage);
            if !pts.is_empty() {
                line_and_points(plot, stage, pts);
            }
        }
    });
}

/// The summary: the sessions' span, the affected side, and per stage the error's trend.
fn summary_ui(ui: &mut egui::Ui, p: &ProgressJson) {
    let range = match (&p.first_session, &p.last_session) {
        (Some(a), Some(b)) => format!("{} sessions, {a} – {b} (UTC)", p.sessions.len()),
        _ => "no sessions yet".to_owned(),
    };
    ui.label(RichText::new(range).size(15.0));
    if let Some(side) = p.affected_side {
        ui.label(format!("affected side: {side}"));
    }
    egui::Grid::new("progress-trend").num_columns(5).striped(true).show(ui, |ui| {
        for h in ["stage", "sessions", "error, first to last", "beyond noise", "dead band, first to last"] {
            ui.label(RichText::new(h).strong());
        }
        ui.end_row();
        for (stage, t) in &p.trend {
            ui.label(RichText::new(stage).color(stage_colour(stage)).strong());
            ui.label(t.sessions.to_string());
            ui.label(format!("{:.2} to {:.2} mm", t.first_m * 1e3, t.last_m * 1e3));
            ui.label(match t.exceeds_noise {
                Some(true) => {
                    format!("yes (Δ {:+.2} mm, 2σ {:.2})", t.change_m * 1e3, 2e3 * t.noise_sd_m.unwrap_or(0.0))
                }
                Some(false) => {
                    format!("no (Δ {:+.2} mm within 2σ {:.2})", t.change_m * 1e3, 2e3 * t.noise_sd_m.unwrap_or(0.0))
                }
                None => "not known".to_owned(),
            });
            ui.label(match (t.dead_band_first_n, t.dead_band_last_n) {
                (Some(a), Some(b)) => format!("{a:.2} to {b:.2} N"),
                _ => "—".to_owned(),
            });
            ui.end_row();
        }
    });
}

/// One trend plot over the sessions.
fn trend_plot<'a>(ui: &mut egui::Ui, id: &str, height: f32, lines: impl FnOnce(&mut PlotUi<'a>) + 'a) {
    Plot::new(id).height(height).x_axis_label("session").allow_drag(false).allow_scroll(false).show(ui, lines);
}

/// One stage's value per session (`f` of its summary), at session numbers from 1.
fn series(p: &ProgressJson, f: &dyn Fn(&StageSummary) -> Option<f64>, stage: &str) -> Vec<[f64; 2]> {
    p.sessions
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.stages.get(stage).and_then(f).map(|v| [(i + 1) as f64, v]))
        .collect()
}

/// A stage's line with its points, in its colour.
fn line_and_points(plot: &mut PlotUi<'_>, stage: &str, pts: Vec<[f64; 2]>) {
    let c = stage_colour(stage);
    plot.line(Line::new(stage, PlotPoints::from(pts.clone())).color(c).width(2.0));
    plot.points(Points::new(stage, PlotPoints::from(pts)).color(c).radius(3.5));
}

/// The error's standard error per session, as vertical bars.
fn error_bars(plot: &mut PlotUi<'_>, p: &ProgressJson, stage: &str) {
    let c = stage_colour(stage);
    for (i, s) in p.sessions.iter().enumerate() {
        let Some(st) = s.stages.get(stage) else { continue };
        let Some(sd) = st.movement.error_movement_m_sd else { continue };
        let se = sd / (st.movement.movements.max(1) as f64).sqrt() * 1e3;
        let (x, y) = ((i + 1) as f64, st.mean_abs_error_movement_m * 1e3);
        plot.line(Line::new("", PlotPoints::from(vec![[x, y - se], [x, y + se]])).color(c).width(1.0));
    }
}
