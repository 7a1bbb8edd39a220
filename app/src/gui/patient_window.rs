//! The patient window as the console shows it: its settings (force feedback, full screen on a
//! monitor), its own viewport with the patient screen, and the emergency stop keys there too.

use super::action::Action;
use super::patient_view::{PatientScene, PatientState, patient_ui};
use super::session::Session;
use egui::{Color32, Key, RichText};

/// The patient window's settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PatientWindow {
    /// Shown.
    open: bool,
    /// With the force feedback circle.
    force_feedback: bool,
    /// Full screen on monitor `monitor`.
    fullscreen: bool,
    /// Monitor index for full screen.
    monitor: usize,
}

impl PatientWindow {
    /// Whether the window is shown.
    #[must_use]
    pub const fn is_open(&self) -> bool {
        self.open
    }

    /// Shows or hides the window.
    pub const fn set_open(&mut self, open: bool) {
        self.open = open;
    }

    /// The settings section of the controls.
    pub fn settings_ui(&mut self, ui: &mut egui::Ui) {
        ui.checkbox(&mut self.force_feedback, "Force feedback circle");
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.fullscreen, "Full screen on monitor");
            let l = ui.label("no.");
            ui.add(egui::DragValue::new(&mut self.monitor).range(0..=8)).labelled_by(l.id);
        });
    }

    /// The patient's own window, while it is open (closing it closes it here too).
    pub fn viewport(&mut self, ctx: &egui::Context, s: &Session, out: &mut Vec<Action>) {
        if !self.open {
            return;
        }
        let scene = self.scene(s);
        // Full screen is set both ways: unticking it must leave full screen.
        let mut builder = egui::ViewportBuilder::default()
            .with_title("Tonus — patient")
            .with_inner_size([960.0, 720.0])
            .with_fullscreen(self.fullscreen);
        if self.fullscreen {
            builder = builder.with_monitor(self.monitor);
        }
        let (closed, stop) =
            ctx.show_viewport_immediate(egui::ViewportId::from_hash_of("tonus-patient"), builder, |ui, class| {
                egui::CentralPanel::no_frame().show(ui, |ui| {
                    ui.label(RichText::new("patient view").size(1.0).color(Color32::TRANSPARENT));
                    patient_ui(ui, &scene);
                });
                // The emergency stop keys work with the patient window focused too (it has no
                // text fields, so Space always counts). Embedded in the console's own window (a
                // backend without viewports) the console's keys already saw them.
                let own_window = class != egui::ViewportClass::EmbeddedWindow;
                let stop = own_window && ui.input(|i| i.key_pressed(Key::Escape) || i.key_pressed(Key::Space));
                (ui.input(|i| i.viewport().close_requested()), stop)
            });
        if stop {
            out.push(Action::EmergencyStop);
        }
        if closed {
            self.open = false;
        }
    }

    /// What the patient window shows now.
    #[must_use]
    pub fn scene(&self, s: &Session) -> PatientScene {
        let tr = &s.protocol().trajectory;
        let last = s.telemetry();
        let state = match (s.live(), last) {
            (Some(_), Some(t)) if t.paused => PatientState::Paused,
            (Some(_), Some(t)) if t.trip.is_none() => PatientState::Running,
            _ => PatientState::Stopped,
        };
        let (target, hand, force) = last.map_or((tr.centre_m, tr.centre_m, control_core::Vec2::zeros()), |t| {
            (t.sample.target_m, t.sample.tip_m, t.sample.force_n)
        });
        PatientScene {
            target_m: target,
            hand_m: hand,
            force_n: force,
            centre_m: tr.centre_m,
            half_span_m: tr.amplitude_m + 0.03,
            show_force: self.force_feedback,
            state,
        }
    }
}
