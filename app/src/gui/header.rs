//! The console's top bar (patient, protocol, device, replay, recording clock) and its status
//! bar (loop timing, safety, the session file).

use super::app::TherapistApp;
use super::theme;
use crate::live::DeviceChoice;
use egui::RichText;

impl TherapistApp {
    /// The top bar: patient, protocol, device, the replayed file, the patient window switch and
    /// the recording clock.
    pub(super) fn header_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.heading(RichText::new("Tonus").strong());
            ui.separator();
            let pseudonym = self.replay().map_or(&self.cfg.pseudonym, |r| &r.session.header.patient_pseudonym);
            let shown = if pseudonym.is_empty() { "not chosen".into() } else { crate::text::printable(pseudonym) };
            ui.label(RichText::new(format!("patient {shown}")).strong());
            if self.replay().is_none() {
                self.patient_header_ui(ui);
            }
            ui.separator();
            ui.label("protocol: tracking (seed 000)");
            ui.separator();
            let device = match self.cfg.device {
                DeviceChoice::Simulator => format!("device: simulator, {}", self.patient),
                ref d @ DeviceChoice::Udp(_) => format!("device: {}", d.label()),
            };
            ui.label(device);
            if let Some(r) = self.replay() {
                ui.separator();
                ui.label(RichText::new(format!("REPLAY {}", r.file.display())).strong().color(theme::COMMANDED));
            }
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                let mut open = self.patient_window.open;
                if ui.checkbox(&mut open, "Show patient window").changed() {
                    self.set_patient_window(open);
                }
                ui.separator();
                if let Some(live) = self.live() {
                    let secs = live.elapsed().as_secs();
                    ui.label(
                        RichText::new(format!("REC {:02}:{:02}", secs / 60, secs % 60)).color(theme::STOP_RED).strong(),
                    );
                }
            });
        });
    }

    /// The status bar: device, loop rate and timing, lag, safety, and the file being recorded
    /// or saved last.
    pub(super) fn status_ui(&self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.label(format!("device {}", self.cfg.device.label()));
            ui.separator();
            ui.label(format!("loop {:.0} Hz", self.rate.hz));
            ui.separator();
            ui.label(format!("period error p99 {:.0} µs", self.lateness.quantile_us(0.99)));
            ui.separator();
            let (overruns, missed) = self.last.map_or((0, 0), |t| (t.overruns, t.missed_periods));
            ui.label(format!("overruns {overruns} · missed {missed}"));
            let (events, samples) = self.last.map_or((0, 0), |t| (t.dropped_events, t.dropped_samples));
            // Nothing was lost: said quietly. Something was: said in the warning colour.
            let dropped = format!("dropped {events} events · {samples} samples");
            if events + samples > 0 {
                ui.colored_label(ui.visuals().warn_fg_color, dropped).on_hover_text(
                    "the control loop never waits: what its consumers were too slow to take is lost, counted",
                );
            } else {
                ui.label(dropped);
            }
            ui.separator();
            ui.label(format!("lag p99 {:.0} ms", self.lag.quantile_us(0.99) / 1000.0));
            ui.separator();
            let safety = if self.is_latched() { "safety: TRIPPED" } else { "safety: OK" };
            ui.label(RichText::new(safety).strong().color(if self.is_latched() {
                theme::STOP_RED
            } else {
                theme::OK_GREEN
            }));
            ui.separator();
            match (self.live(), &self.ended) {
                (Some(live), _) => {
                    ui.label(format!("recording {} ({:.0} s)", live.out().display(), live.elapsed().as_secs_f64()));
                }
                (None, Some(e)) if e.recording_error.is_some() => {
                    ui.colored_label(
                        ui.visuals().error_fg_color,
                        format!("recording failed; the part before kept in {}", e.out.display()),
                    );
                }
                (None, Some(e)) => {
                    ui.label(format!("saved {}", e.out.display()));
                }
                (None, None) => {
                    ui.label("not recording");
                }
            }
        });
    }
}
