//! The clinic theme: light, high contrast, large type, and colours that never carry meaning
//! alone (every coloured mark also has a shape, a dash pattern or a label).

use egui::{Color32, FontFamily, FontId, TextStyle};

/// Ink for text and outlines.
pub const INK: Color32 = Color32::from_rgb(20, 24, 32);
/// Faint grid lines.
pub const GRID: Color32 = Color32::from_rgb(226, 230, 236);
/// Grid lines every 50 mm.
pub const GRID_MAJOR: Color32 = Color32::from_rgb(196, 202, 212);
/// The target.
pub const TARGET: Color32 = Color32::from_rgb(214, 110, 0);
/// The patient's hand (arm cursor).
pub const CURSOR: Color32 = Color32::from_rgb(0, 90, 181);
/// Robot links.
pub const LINK: Color32 = Color32::from_rgb(90, 98, 112);
/// Commanded stiffness ellipse.
pub const COMMANDED: Color32 = Color32::from_rgb(120, 40, 160);
/// Mechanical stiffness ellipse (drawn dashed).
pub const MECHANICAL: Color32 = Color32::from_rgb(0, 130, 110);
/// Measured force arrow.
pub const FORCE: Color32 = Color32::from_rgb(200, 30, 40);
/// Force training's desired force: a dark green arrow beside the red measured one.
pub const DESIRED_FORCE: Color32 = Color32::from_rgb(20, 120, 50);
/// The patient's assessed stiffness ellipse: teal, dashed, beside the robot's purple one.
pub const PATIENT_STIFFNESS: Color32 = Color32::from_rgb(0, 128, 128);
/// The emergency stop.
pub const STOP_RED: Color32 = Color32::from_rgb(196, 18, 28);
/// Safe / OK state.
pub const OK_GREEN: Color32 = Color32::from_rgb(20, 120, 50);
/// Six muscle pressures, in the order `[1+, 1−, 2+, 2−, 3+, 3−]`: one hue a pair, the
/// extensor a little lighter (and dashed in the plots, so colour is not the only carrier).
pub const MUSCLES: [Color32; 6] = [
    Color32::from_rgb(0, 90, 181),
    Color32::from_rgb(60, 120, 200),
    Color32::from_rgb(200, 80, 0),
    Color32::from_rgb(190, 110, 30),
    Color32::from_rgb(20, 120, 50),
    Color32::from_rgb(60, 140, 80),
];

/// Applies the theme: light visuals, bigger text.
pub fn apply(ctx: &egui::Context) {
    ctx.set_visuals(egui::Visuals::light());
    ctx.global_style_mut(|style| {
        style.text_styles = [
            (TextStyle::Small, FontId::new(13.0, FontFamily::Proportional)),
            (TextStyle::Body, FontId::new(16.0, FontFamily::Proportional)),
            (TextStyle::Button, FontId::new(16.0, FontFamily::Proportional)),
            (TextStyle::Heading, FontId::new(20.0, FontFamily::Proportional)),
            (TextStyle::Monospace, FontId::new(15.0, FontFamily::Monospace)),
        ]
        .into();
        style.spacing.item_spacing = egui::vec2(8.0, 6.0);
        style.spacing.button_padding = egui::vec2(10.0, 5.0);
        style.visuals.widgets.noninteractive.fg_stroke.color = INK;
    });
}

/// A large number with its unit, for values read from across the room.
pub fn big_value(ui: &mut egui::Ui, label: &str, value: &str, unit: &str) {
    ui.horizontal(|ui| {
        ui.label(egui::RichText::new(label).size(15.0));
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
            ui.label(egui::RichText::new(unit).size(15.0));
            ui.label(egui::RichText::new(value).size(26.0).strong().monospace());
        });
    });
}
