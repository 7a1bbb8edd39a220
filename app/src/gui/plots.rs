//! The plots under the workspace: force, tracking error and pressure over a rolling window,
//! decimated to the pixels they have (min/max per column, in `traces`).

use super::labels::MUSCLE_NAMES;
use super::session::Session;
use super::theme;
use super::traces::Series;
use egui::{Color32, RichText};
use egui_plot::{Line, Plot};

/// How a series is drawn: colour is never the only carrier.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dash {
    /// Movement and flexor lines.
    Solid,
    /// Cross and extensor lines.
    Dashed,
}

/// A plot: id, title and its series (which, name, colour, dash). Colour is never the only
/// carrier: movement and flexor lines are solid, cross and extensor lines dashed.
type PlotSpec = (&'static str, &'static str, Vec<(Series, &'static str, Color32, Dash)>);

/// The three plots: force training's (each axis's force against `F_d′` and `F_d`, α as in
/// seed 001's Fig. 4d) or the other stages' (force, error, pressure).
fn plot_specs(force_training: bool) -> [PlotSpec; 3] {
    if force_training {
        let axis = |i: usize| {
            vec![
                (Series::Force(i), "F_h", theme::FORCE, Dash::Solid),
                // An ASCII prime: the console's font has no U+2032 (egui panics on a missing glyph
                // in debug builds).
                (Series::ForceReference(i), "F_d'", theme::COMMANDED, Dash::Dashed),
                (Series::DesiredForce(i), "F_d", theme::DESIRED_FORCE, Dash::Dashed),
            ]
        };
        return [
            ("force_x", "force x (N)", axis(0)),
            ("force_y", "force y (N)", axis(1)),
            (
                "alpha",
                "α (1 position, 0 force)",
                vec![
                    (Series::Alpha(0), "x", theme::TARGET, Dash::Solid),
                    (Series::Alpha(1), "y", theme::CURSOR, Dash::Dashed),
                ],
            ),
        ];
    }
    [
        (
            "force",
            "force (N)",
            vec![
                (Series::ForceMovement, "movement", theme::FORCE, Dash::Solid),
                (Series::ForceCross, "cross", theme::CURSOR, Dash::Dashed),
            ],
        ),
        (
            "error",
            "tracking error (mm)",
            vec![
                (Series::ErrorMovement, "movement", theme::TARGET, Dash::Solid),
                (Series::ErrorCross, "cross", theme::COMMANDED, Dash::Dashed),
            ],
        ),
        (
            "pressure",
            "pressure (kPa)",
            (0..6)
                .map(|i| {
                    (
                        Series::Pressure(i),
                        MUSCLE_NAMES[i],
                        theme::MUSCLES[i],
                        if i % 2 == 1 { Dash::Dashed } else { Dash::Solid },
                    )
                })
                .collect(),
        ),
    ]
}

/// Where the plots draw: the time span shown, s, and each plot's size.
struct PlotArea {
    t0: f64,
    t1: f64,
    /// Width of one plot, points.
    width: f32,
    /// Columns the series are decimated to.
    columns: usize,
    /// Height of the plot row, points.
    height: f32,
}

/// The plots' own state: the rolling window shown.
pub struct PlotsView {
    window_secs: f64,
}

impl Default for PlotsView {
    fn default() -> Self {
        Self { window_secs: 10.0 }
    }
}

impl PlotsView {
    /// Sets the rolling window of the plots, s.
    pub const fn set_window_secs(&mut self, secs: f64) {
        self.window_secs = secs;
    }

    /// The plot window's choice, then the plots side by side.
    pub fn ui(&mut self, ui: &mut egui::Ui, s: &Session) {
        ui.horizontal(|ui| self.plot_window_ui(ui));
        let t1 = s.traces().last_t_secs().unwrap_or(0.0);
        let width = (ui.available_width() - 24.0) / 3.0;
        let area = PlotArea {
            t0: t1 - self.window_secs,
            t1,
            width,
            columns: (width as usize).max(50),
            height: ui.available_height() - 8.0,
        };
        let force_training = s.telemetry().is_some_and(|t| t.sample.stage == control_core::Stage::ForceTraining);
        ui.horizontal(|ui| {
            for spec in plot_specs(force_training) {
                self.plot_ui(ui, s, &area, spec);
            }
        });
    }

    /// The rolling window's length.
    fn plot_window_ui(&mut self, ui: &mut egui::Ui) {
        egui::ComboBox::new("window", "plot window").selected_text(format!("{:.0} s", self.window_secs)).show_ui(
            ui,
            |ui| {
                for w in [5.0, 10.0, 30.0, 60.0] {
                    ui.selectable_value(&mut self.window_secs, w, format!("{w:.0} s"));
                }
            },
        );
    }

    /// One plot: its title and legend, then its lines.
    fn plot_ui(&self, ui: &mut egui::Ui, s: &Session, area: &PlotArea, (id, title, series): PlotSpec) {
        ui.vertical(|ui| {
            ui.set_width(area.width);
            ui.horizontal(|ui| {
                ui.label(RichText::new(title).strong());
                for (_, name, color, dash) in &series {
                    let mark = if *dash == Dash::Dashed { "- -" } else { "—" };
                    ui.label(RichText::new(format!("{mark} {name}")).color(*color).size(13.0).strong());
                }
            });
            Plot::new(id)
                .height(area.height - 24.0)
                .include_x(-self.window_secs)
                .include_x(0.0)
                .allow_drag(false)
                .allow_zoom(false)
                .allow_scroll(false)
                .x_axis_label("s")
                .show(ui, |p| {
                    for (which, name, color, dash) in series {
                        let line =
                            Line::new(name, s.traces().decimated(which, area.t0, area.t1, area.columns)).color(color);
                        p.line(if dash == Dash::Dashed {
                            line.style(egui_plot::LineStyle::dashed_dense())
                        } else {
                            line
                        });
                    }
                });
        });
    }
}
