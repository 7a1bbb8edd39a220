//! Per-stage metrics of the session (SPEC §3.6): a table, and a bar chart comparing the stages
//! run so far (mean distance and mean force along the movement direction, like seed 000
//! Fig. 10 and 11).

use super::labels::{short_stage_title as short_title, stage_title};
use super::theme;
use control_core::session::metrics::SegmentMetrics;
use egui::RichText;
use egui_plot::{Bar, BarChart, Legend, Plot};

/// The table and the chart.
pub fn metrics_ui(ui: &mut egui::Ui, segments: &[SegmentMetrics]) {
    ui.heading("This session, per stage");
    if segments.is_empty() {
        ui.label("No data yet.");
        return;
    }
    egui::Grid::new("metrics").striped(true).num_columns(5).show(ui, |ui| {
        for h in ["stage", "s", "err mm", "F mov N", "F crs N"] {
            ui.label(RichText::new(h).strong());
        }
        ui.end_row();
        for s in segments {
            ui.label(short_title(s.stage));
            ui.label(format!("{:.0}", s.duration_secs));
            ui.label(format!("{:.1}", s.mean_distance_m * 1000.0));
            ui.label(format!("{:.2}", s.mean_abs_force_movement_n));
            ui.label(format!("{:.2}", s.mean_abs_force_cross_n));
            ui.end_row();
        }
    });
    let error: Vec<Bar> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| Bar::new(i as f64 - 0.2, s.mean_distance_m * 1000.0).width(0.35).name(stage_title(s.stage)))
        .collect();
    let force: Vec<Bar> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| Bar::new(i as f64 + 0.2, s.mean_abs_force_movement_n).width(0.35).name(stage_title(s.stage)))
        .collect();
    // Headroom above the tallest bar keeps the legend off the bars.
    let top =
        segments.iter().map(|s| (s.mean_distance_m * 1000.0).max(s.mean_abs_force_movement_n)).fold(0.0, f64::max);
    let names: Vec<&'static str> = segments.iter().map(|s| short_title(s.stage)).collect();
    Plot::new("stage-bars")
        .height(170.0)
        .legend(Legend::default().position(egui_plot::Corner::LeftTop))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .show_x(false)
        .include_y(0.0)
        .include_y(top * 1.6)
        .x_axis_formatter(move |mark, _| {
            let i = mark.value.round();
            let label = (mark.value - i).abs() < 1e-6 && i >= 0.0;
            label
                .then(|| names.get(i as usize).map(|n| format!("{}. {n}", i as usize + 1)))
                .flatten()
                .unwrap_or_default()
        })
        .show(ui, |p| {
            p.bar_chart(BarChart::new("tracking error (mm)", error).color(theme::TARGET));
            p.bar_chart(BarChart::new("force along the path (N)", force).color(theme::FORCE));
        });
    ui.label(RichText::new("left bar: error in mm; right bar: force in N; segments in the order run").size(13.0));
}

/// The clinical movement metrics per stage (the means over the whole movements, as
/// `report` gives them): movements, SPARC, LDLJ, path-length ratio, speed peaks.
pub fn movements_ui(
    ui: &mut egui::Ui,
    segments: &[SegmentMetrics],
    movements: &[control_core::session::movement::MovementMetrics],
) {
    ui.heading("Movements, per stage");
    if movements.is_empty() {
        ui.label("No whole movement yet (a movement is a half-cycle of the target, or a reach).");
        return;
    }
    // The stages in the order first run, those with a whole movement.
    let mut stages: Vec<control_core::Stage> = Vec::new();
    for st in segments.iter().map(|s| s.stage).chain(movements.iter().map(|m| m.stage)) {
        if !stages.contains(&st) && movements.iter().any(|m| m.stage == st) {
            stages.push(st);
        }
    }
    let opt = |v: Option<f64>, digits: usize| v.map_or_else(|| "--".to_owned(), |v| format!("{v:.digits$}"));
    egui::Grid::new("movements").striped(true).num_columns(6).show(ui, |ui| {
        for h in ["stage", "n", "SPARC", "LDLJ", "path", "peaks"] {
            ui.label(RichText::new(h).strong());
        }
        ui.end_row();
        for st in stages {
            let m = control_core::session::movement::summary(movements, st);
            ui.label(short_title(st));
            ui.label(m.movements.to_string());
            ui.label(opt(m.sparc_mean, 2));
            ui.label(opt(m.ldlj_mean, 1));
            ui.label(opt(m.path_length_ratio_mean, 2));
            ui.label(opt(m.speed_peaks_mean, 1));
            ui.end_row();
        }
    });
    ui.label(
        RichText::new(
            "means over the whole movements: SPARC and LDLJ closer to 0, path ratio and peaks nearer 1 are smoother",
        )
        .size(13.0),
    );
}
