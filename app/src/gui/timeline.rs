//! The replay's timeline under the plots.

use super::app::TherapistApp;
use super::theme;
use egui::RichText;

impl TherapistApp {
    /// The replay's timeline: play/pause, speed, close, the slider with stage-change and trip
    /// markers under it, and the latest events.
    pub(super) fn timeline_ui(&mut self, ui: &mut egui::Ui) {
        let Some(r) = self.replay() else { return };
        let (t0, t1) = r.span_secs();
        let (playing, speed, mut t) = (r.playing, r.speed, r.t_secs);
        let markers = r.markers.clone();
        let shown: Vec<String> =
            r.markers_so_far().iter().rev().take(3).map(|m| format!("{:.1} s  {}", m.t_secs, m.text)).collect();
        ui.horizontal(|ui| {
            if ui.button(RichText::new(if playing { "Pause replay" } else { "Play" }).size(17.0)).clicked() {
                self.toggle_replay();
            }
            let mut s = speed;
            egui::ComboBox::new("replay-speed", "speed").selected_text(format!("{s}x")).show_ui(ui, |ui| {
                for v in super::replay::SPEEDS {
                    ui.selectable_value(&mut s, v, format!("{v}x"));
                }
            });
            if (s - speed).abs() > 0.0 {
                self.set_replay_speed(s);
            }
            ui.label(format!("{t:.1} / {t1:.1} s"));
            if ui.button("Close replay").clicked() {
                self.close_replay();
            }
        });
        if self.replay().is_none() {
            return;
        }
        let width = ui.available_width() - 100.0;
        ui.spacing_mut().slider_width = width;
        let slider = egui::Slider::new(&mut t, t0..=t1.max(t0 + 1e-3)).show_value(false).text("timeline");
        let resp = ui.add(slider);
        if resp.changed() {
            self.seek(t);
        }
        // Stage changes (violet) and trips (red) on a strip under the slider's track.
        let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 10.0), egui::Sense::hover());
        let painter = ui.painter();
        let span = (t1 - t0).max(1e-9);
        for m in &markers {
            let x = rect.left() + rect.width() * ((m.t_secs - t0) / span) as f32;
            let color = if m.trip { theme::STOP_RED } else { theme::COMMANDED };
            painter
                .line_segment([egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())], egui::Stroke::new(3.0, color));
        }
        for line in shown {
            ui.label(RichText::new(line).size(14.0));
        }
    }
}
