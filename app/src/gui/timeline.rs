//! The replay's views: File → Open (the sessions in the sessions folder, or any path; files can
//! also be dropped on the window) and the timeline under the plots.

use super::action::{Action, ReplayAction};
use super::session::Session;
use super::theme;
use egui::RichText;

/// The replay's own state: the path typed into File → Open.
#[derive(Default)]
pub struct ReplayView {
    open_path: String,
}

impl ReplayView {
    /// File → Open: the newest sessions of the sessions folder, or a path typed.
    pub fn open_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        egui::CollapsingHeader::new(RichText::new("File: open a session").heading()).default_open(false).show(
            ui,
            |ui| {
                let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(&s.cfg().sessions_dir)
                    .map(|d| {
                        d.filter_map(Result::ok)
                            .map(|e| e.path())
                            .filter(|p| p.is_file() && crate::disk::recording::looks_like_mcap(p))
                            .collect()
                    })
                    .unwrap_or_default();
                files.sort();
                for f in files.iter().rev().take(12) {
                    let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    if ui.button(name).clicked() {
                        out.push(Action::Replay(ReplayAction::Open(f.clone())));
                    }
                }
                ui.horizontal(|ui| {
                    let l = ui.label("path");
                    ui.add(egui::TextEdit::singleline(&mut self.open_path).desired_width(220.0)).labelled_by(l.id);
                    if ui.button("Open").clicked() {
                        out.push(Action::Replay(ReplayAction::Open(self.open_path.trim().into())));
                    }
                });
                ui.label(RichText::new("or drop a session file on the window").size(13.0));
            },
        );
    }
}

/// The replay's timeline: play/pause, speed, close, the slider with stage-change and trip
/// markers under it, and the latest events.
pub fn timeline_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    let Some(r) = s.replay() else { return };
    let (t0, t1) = r.span_secs();
    let mut t = r.t_secs;
    let mut closed = false;
    ui.horizontal(|ui| {
        if ui.button(RichText::new(if r.playing { "Pause replay" } else { "Play" }).size(17.0)).clicked() {
            out.push(Action::Replay(ReplayAction::TogglePlay));
        }
        let mut speed = r.speed;
        egui::ComboBox::new("replay-speed", "speed").selected_text(format!("{speed}x")).show_ui(ui, |ui| {
            for v in super::replay::SPEEDS {
                ui.selectable_value(&mut speed, v, format!("{v}x"));
            }
        });
        if (speed - r.speed).abs() > 0.0 {
            out.push(Action::Replay(ReplayAction::Speed(speed)));
        }
        ui.label(format!("{t:.1} / {t1:.1} s"));
        if ui.button("Close replay").clicked() {
            out.push(Action::Replay(ReplayAction::Close));
            closed = true;
        }
    });
    if closed {
        return;
    }
    let width = ui.available_width() - 100.0;
    ui.spacing_mut().slider_width = width;
    let slider = egui::Slider::new(&mut t, t0..=t1.max(t0 + 1e-3)).show_value(false).text("timeline");
    if ui.add(slider).changed() {
        out.push(Action::Replay(ReplayAction::Seek(t)));
    }
    // Stage changes (violet) and trips (red) on a strip under the slider's track.
    let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 10.0), egui::Sense::hover());
    let painter = ui.painter();
    let span = (t1 - t0).max(1e-9);
    for m in &r.markers {
        let x = rect.left() + rect.width() * ((m.t_secs - t0) / span) as f32;
        let color = if m.trip { theme::STOP_RED } else { theme::COMMANDED };
        painter.line_segment([egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())], egui::Stroke::new(3.0, color));
    }
    for m in r.markers_so_far().iter().rev().take(3) {
        ui.label(RichText::new(format!("{:.1} s  {}", m.t_secs, m.text)).size(14.0));
    }
}
