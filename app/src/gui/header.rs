//! The console's top bar (patient, protocol, device, replay, recording clock) and its status
//! bar (loop timing, safety, the session file).

use super::action::Action;
use super::patients::PatientPicker;
use super::session::Session;
use super::theme;
use crate::live::DeviceChoice;
use egui::RichText;

/// The top bar: patient, protocol, device, the replayed file, the patient window switch
/// (`patient_window_open`) and the recording clock.
pub fn header_ui(ui: &mut egui::Ui, s: &Session, patient_window_open: bool, out: &mut Vec<Action>) {
    ui.horizontal(|ui| {
        ui.heading(RichText::new("Tonus").strong());
        ui.separator();
        let pseudonym = s.replay().map_or(&s.cfg().pseudonym, |r| &r.session.header.patient_pseudonym);
        let shown = if pseudonym.is_empty() { "not chosen".into() } else { crate::text::printable(pseudonym) };
        ui.label(RichText::new(format!("patient {shown}")).strong());
        if s.replay().is_none() {
            PatientPicker::header_ui(ui, s, out);
        }
        ui.separator();
        ui.label("protocol: tracking (seed 000)");
        ui.separator();
        let device = match s.cfg().device {
            DeviceChoice::Simulator => format!("device: simulator, {}", s.patient()),
            ref d @ DeviceChoice::Udp(_) => format!("device: {}", d.label()),
        };
        ui.label(device);
        if let Some(r) = s.replay() {
            ui.separator();
            ui.label(RichText::new(format!("REPLAY {}", r.file.display())).strong().color(theme::COMMANDED));
        }
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            let mut open = patient_window_open;
            if ui.checkbox(&mut open, "Show patient window").changed() {
                out.push(Action::ShowPatientWindow(open));
            }
            ui.separator();
            if let Some(live) = s.live() {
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
pub fn status_ui(ui: &mut egui::Ui, s: &Session) {
    ui.horizontal(|ui| {
        ui.label(format!("device {}", s.cfg().device.label()));
        ui.separator();
        ui.label(format!("loop {:.0} Hz", s.rate_hz()));
        ui.separator();
        ui.label(format!("period error p99 {:.0} µs", s.lateness_stats().quantile_us(0.99)));
        ui.separator();
        let (overruns, missed) = s.telemetry().map_or((0, 0), |t| (t.overruns, t.missed_periods));
        ui.label(format!("overruns {overruns} · missed {missed}"));
        let (events, samples) = s.telemetry().map_or((0, 0), |t| (t.dropped_events, t.dropped_samples));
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
        ui.label(format!("lag p99 {:.0} ms", s.lag_stats().quantile_us(0.99) / 1000.0));
        ui.separator();
        let safety = if s.is_latched() { "safety: TRIPPED" } else { "safety: OK" };
        ui.label(RichText::new(safety).strong().color(if s.is_latched() { theme::STOP_RED } else { theme::OK_GREEN }));
        ui.separator();
        match (s.live(), s.ended()) {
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
