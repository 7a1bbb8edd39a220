//! The number controls the parameter views share: `-`, a drag value and `+`, each with its
//! unit and limits ([`Knob`]).

use egui::{RichText, Role, WidgetInfo};
use std::ops::RangeInclusive;

/// How a number is set: its limits and step in the unit shown, the unit, and the scale from
/// the SI value to it (1000 for mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Knob {
    /// Limits, in the unit shown.
    pub range: RangeInclusive<f64>,
    /// One press of `-` or `+`, in the unit shown.
    pub step: f64,
    /// The unit shown.
    pub unit: &'static str,
    /// Shown value per SI value.
    pub scale: f64,
}

impl Knob {
    /// A number shown in its SI unit `unit`.
    #[must_use]
    pub const fn new(range: RangeInclusive<f64>, step: f64, unit: &'static str) -> Self {
        Self { range, step, unit, scale: 1.0 }
    }

    /// A length in metres, shown in mm.
    #[must_use]
    pub const fn mm(range: RangeInclusive<f64>, step: f64) -> Self {
        Self { range, step, unit: "mm", scale: 1000.0 }
    }

    /// The same, shown in `unit` at `scale` per SI unit.
    #[must_use]
    pub const fn shown_as(self, unit: &'static str, scale: f64) -> Self {
        Self { unit, scale, ..self }
    }
}

/// `-` button, drag value, `+` button for one number named `label` (its accessible name; the
/// buttons are "decrease …" and "increase …"). Returns true when it changed.
pub fn stepper(ui: &mut egui::Ui, label: &str, value_si: &mut f64, knob: &Knob) -> bool {
    let (range, step) = (&knob.range, knob.step);
    let mut shown = *value_si * knob.scale;
    let before = shown;
    ui.horizontal(|ui| {
        ui.spacing_mut().item_spacing.x = 3.0;
        let minus = ui.small_button("-");
        minus.widget_info(|| WidgetInfo::labeled(Role::Button, true, format!("decrease {label}")));
        if minus.clicked() {
            shown -= step;
        }
        // A value set from elsewhere (a plan's step) may lie outside the control's range: it is
        // shown as it is, and clamped only when the therapist changes it.
        let drag = egui::DragValue::new(&mut shown)
            .range(range.clone())
            .clamp_existing_to_range(false)
            .speed(step / 4.0)
            .max_decimals(2);
        ui.add_sized([52.0, 22.0], drag).widget_info(|| WidgetInfo::labeled(Role::SpinButton, true, label));
        let plus = ui.small_button("+");
        plus.widget_info(|| WidgetInfo::labeled(Role::Button, true, format!("increase {label}")));
        if plus.clicked() {
            shown += step;
        }
    });
    if (shown - before).abs() > 1e-12 {
        *value_si = shown.clamp(*range.start(), *range.end()) / knob.scale;
        true
    } else {
        false
    }
}

/// A grid row: label, stepper, unit with its limits. Returns true when it changed.
pub fn param_row(ui: &mut egui::Ui, label: &str, value_si: &mut f64, knob: &Knob) -> bool {
    ui.label(label);
    let changed = ui
        .horizontal(|ui| {
            let c = stepper(ui, label, value_si, knob);
            ui.label(RichText::new(format!("{} ({}-{})", knob.unit, knob.range.start(), knob.range.end())).size(13.0));
            c
        })
        .inner;
    ui.end_row();
    changed
}
