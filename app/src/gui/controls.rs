//! The session controls: start, pause and stop with the latest notice, the emergency stop and
//! the safety state with its confirmed reset, and the therapist's notes.

use super::action::Action;
use super::notice::Notice;
use super::session::Session;
use super::theme;
use egui::{Color32, RichText};

/// The session controls' own state: the note being typed, the reset waiting for confirmation.
#[derive(Default)]
pub struct SessionControls {
    note_text: String,
    confirm_reset: bool,
}

impl SessionControls {
    /// Asks for the reset confirmation.
    pub const fn request_reset(&mut self) {
        self.confirm_reset = true;
    }

    /// The reset was confirmed (or cancelled): no confirmation waits.
    pub const fn reset_done(&mut self) {
        self.confirm_reset = false;
    }

    /// Start, pause, stop, the start lock and the latest notice.
    pub fn ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        ui.heading("Session");
        ui.horizontal(|ui| {
            let can_start = !s.is_running() && !s.is_latched() && s.replay().is_none();
            if ui.add_enabled(can_start, egui::Button::new(RichText::new("Start").size(18.0))).clicked() {
                out.push(Action::Start);
            }
            let pause_label = if s.is_paused() { "Resume" } else { "Pause" };
            // Tripped, there is nothing to pause or resume: the reset comes first.
            let can_pause = s.is_running() && !s.is_latched();
            if ui.add_enabled(can_pause, egui::Button::new(RichText::new(pause_label).size(18.0))).clicked() {
                out.push(Action::TogglePause);
            }
            if ui.add_enabled(s.is_running(), egui::Button::new(RichText::new("Stop").size(18.0))).clicked() {
                out.push(Action::Stop);
            }
        });
        if s.is_latched() && !s.is_running() {
            ui.label(RichText::new("Start is locked until the safety trip is reset.").color(theme::STOP_RED));
        }
        match s.notice() {
            Some(Notice::Info(text)) => {
                ui.label(RichText::new(text).color(theme::OK_GREEN));
            }
            Some(Notice::Error(text)) => {
                ui.label(RichText::new(text).color(theme::STOP_RED).strong());
            }
            None => {}
        }
    }

    /// The emergency stop button and the safety state.
    pub fn safety_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        let estop = egui::Button::new(RichText::new("EMERGENCY STOP").size(26.0).strong().color(Color32::WHITE))
            .fill(theme::STOP_RED)
            .min_size(egui::vec2(320.0, 84.0));
        if ui.add(estop).clicked() {
            out.push(Action::EmergencyStop);
        }
        ui.label(RichText::new("Space or Esc").size(14.0));
        if let Some(t) = s.latched() {
            ui.label(
                RichText::new(format!("STOPPED: {}", t.cause().plain_words()))
                    .size(18.0)
                    .strong()
                    .color(theme::STOP_RED),
            );
            ui.label(t.detail());
        } else if s.estop_idle() {
            ui.label(RichText::new("STOPPED: emergency stop pressed").size(18.0).strong().color(theme::STOP_RED));
        } else {
            ui.label(RichText::new("Safety OK").size(18.0).color(theme::OK_GREEN));
            if s.is_running() && s.is_paused() {
                ui.label(
                    RichText::new("PAUSED: the target and the robot hold still (still recording)")
                        .size(18.0)
                        .strong()
                        .color(theme::TARGET),
                );
            }
        }
        if s.is_latched() && ui.button(RichText::new("Reset safety trip…").size(17.0)).clicked() {
            self.request_reset();
        }
    }

    /// The reset's confirmation, while one is asked for.
    pub fn reset_modal(&mut self, ctx: &egui::Context, out: &mut Vec<Action>) {
        if !self.confirm_reset {
            return;
        }
        let r = egui::Modal::new(egui::Id::unique("confirm-reset")).show(ctx, |ui| {
            ui.heading("Reset the safety trip?");
            ui.label("Check that the patient is safe and the cause is dealt with.");
            ui.horizontal(|ui| {
                if ui.button(RichText::new("Confirm reset").size(17.0)).clicked() {
                    out.push(Action::ConfirmReset);
                }
                if ui.button(RichText::new("Cancel").size(17.0)).clicked() {
                    self.confirm_reset = false;
                }
            });
        });
        if r.should_close() {
            self.confirm_reset = false;
        }
    }

    /// A note for the running session's record (refused with the reason while typed).
    pub fn notes_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        ui.add(egui::TextEdit::singleline(&mut self.note_text).hint_text("a note for the record"));
        let refusal = crate::text::refusal(&self.note_text, crate::text::MAX_NOTE_CHARS);
        if let Some(why) = refusal.as_ref().filter(|_| !self.note_text.is_empty()) {
            ui.colored_label(ui.visuals().warn_fg_color, format!("The note {why}."));
        }
        let ok = s.is_running() && refusal.is_none();
        if ui.add_enabled(ok, egui::Button::new("Add note")).clicked() {
            let text = std::mem::take(&mut self.note_text);
            out.push(Action::AddNote(text.trim().to_owned()));
        }
    }
}
