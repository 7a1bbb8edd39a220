//! The patient window: a dark screen with a big, high-contrast target and hand cursor and
//! nothing else by default; optionally the force feedback circle of seed 002 (its size is the
//! force magnitude, its centre is offset from the hand in the force's direction); a calm
//! "paused" or "stopped" state. No controls.

use super::workspace_view::View;
use control_core::Vec2;
use egui::{Color32, Stroke};

/// Background.
const BACKGROUND: Color32 = Color32::from_rgb(12, 14, 20);
/// Target: a bright amber ring (shape differs from the cursor: a ring, not a disc).
const TARGET: Color32 = Color32::from_rgb(255, 196, 40);
/// Hand cursor: a white disc.
const HAND: Color32 = Color32::WHITE;
/// Force circle.
const FORCE: Color32 = Color32::from_rgb(90, 200, 255);

/// Force feedback circle: radius per newton, m on the workspace scale.
const FORCE_RADIUS_M_PER_N: f64 = 0.004;
/// Offset of the force circle's centre per newton, m.
const FORCE_OFFSET_M_PER_N: f64 = 0.004;

/// What the patient sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PatientState {
    /// No session yet, or it ended.
    Stopped,
    /// Paused by the therapist.
    Paused,
    /// Exercising.
    Running,
}

/// The patient screen's content.
#[derive(Clone, Copy, Debug)]
pub struct PatientScene {
    /// Target, m.
    pub target_m: Vec2,
    /// Hand, m.
    pub hand_m: Vec2,
    /// Handle force, N.
    pub force_n: Vec2,
    /// Centre of the exercise path, m (the view is centred on it).
    pub centre_m: Vec2,
    /// Half-size of the region shown, m.
    pub half_span_m: f64,
    /// Show the force feedback circle.
    pub show_force: bool,
    /// State.
    pub state: PatientState,
}

/// Draws the patient screen filling the available space.
pub fn patient_ui(ui: &mut egui::Ui, scene: &PatientScene) {
    let rect = ui.max_rect();
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, BACKGROUND);
    let h = Vec2::new(scene.half_span_m, scene.half_span_m);
    let view = View::fit(rect.shrink(24.0), scene.centre_m - h, scene.centre_m + h);
    let unit = rect.width().min(rect.height());
    match scene.state {
        PatientState::Running => {}
        PatientState::Paused | PatientState::Stopped => {
            let text = if scene.state == PatientState::Paused { "Paused — rest a moment" } else { "Rest for now" };
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                text,
                egui::FontId::proportional((unit * 0.07).max(18.0)),
                Color32::from_gray(200),
            );
            return;
        }
    }
    let target = view.to_screen(scene.target_m);
    let ring = (unit * 0.05).max(14.0);
    painter.circle_stroke(target, ring, Stroke::new((unit * 0.012).max(4.0), TARGET));
    if scene.show_force {
        let f = scene.force_n;
        let centre = scene.hand_m + f * FORCE_OFFSET_M_PER_N;
        let r = view.len(f.norm() * FORCE_RADIUS_M_PER_N);
        if r > 1.0 {
            painter.circle_stroke(view.to_screen(centre), r, Stroke::new(3.0, FORCE));
        }
    }
    let hand = view.to_screen(scene.hand_m);
    painter.circle_filled(hand, (unit * 0.025).max(8.0), HAND);
}
