//! The stage selector (two to a row, with the keys 1–6) and the stage change's progress; the
//! emergency stop keys (Space, Esc).

use super::action::Action;
use super::labels::stage_title;
use super::session::Session;
use control_core::model::stage::Stage;
use control_core::runtime::Telemetry;
use egui::{Key, RichText};

/// The stage buttons and the progress of the change under way.
pub fn stage_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    ui.heading("Stage");
    // In a replay the selector shows the recorded stage.
    let shown = match (s.replay(), s.telemetry()) {
        (Some(_), Some(t)) => t.sample.stage,
        _ => s.stage(),
    };
    // Two to a row, so that the panel's controls fit the window; narrower than the panel
    // together, so its scroll bar never covers the buttons.
    for (row, pair) in Stage::ALL.chunks(2).enumerate() {
        ui.horizontal(|ui| {
            for (j, &stage) in pair.iter().enumerate() {
                let label = format!("{}  {}", 2 * row + j + 1, stage_title(stage));
                let button = egui::Button::selectable(shown == stage, RichText::new(label).size(17.0));
                if ui.add_sized([168.0, 32.0], button).clicked() {
                    out.push(Action::SelectStage(stage));
                }
            }
        });
    }
    // Always there, so nothing below jumps when a change starts or ends.
    let (blend, text) = match s.telemetry() {
        // The robot brings the hand to the stage's path; its target waits meanwhile.
        Some(Telemetry { approach: Some(a), .. }) => (
            a.progress() as f32,
            format!(
                "approaching the {} path: {:.0} mm, {:.1} s left (target waits)",
                stage_title(a.stage),
                a.distance_m() * 1e3,
                (a.duration_secs - a.elapsed_secs).max(0.0)
            ),
        ),
        Some(t) if t.stage_blend < 1.0 => (t.stage_blend as f32, format!("ramping to {}", stage_title(s.stage()))),
        Some(_) => (1.0, format!("in {}", stage_title(shown))),
        None => (0.0, "no session".to_owned()),
    };
    ui.add(egui::ProgressBar::new(blend).desired_width(340.0).text(text));
}

/// The console's keys: Space (when not typing) or Esc, the emergency stop; 1–6 (when not
/// typing), the stages.
pub fn keys(ctx: &egui::Context, out: &mut Vec<Action>) {
    let typing = ctx.egui_wants_keyboard_input();
    let (escape, space, digits) = ctx.input(|i| {
        let d = [Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6].map(|k| i.key_pressed(k));
        (i.key_pressed(Key::Escape), i.key_pressed(Key::Space), d)
    });
    if escape || (space && !typing) {
        out.push(Action::EmergencyStop);
    }
    if !typing {
        for (pressed, stage) in digits.into_iter().zip(Stage::ALL) {
            if pressed {
                out.push(Action::SelectStage(stage));
            }
        }
    }
}
