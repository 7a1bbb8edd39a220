//! The impedance assessment (seed 002): the posture and rounds of the next one, its button,
//! and the latest result — the patient's M, B, K at the hand and the stiffness ellipse's
//! principal values (the ellipse is drawn in the workspace view).

use super::action::{Action, AssessRequest};
use super::session::Session;
use super::widgets::{Knob, param_row};
use control_core::Vec2;
use control_core::model::impedance::perturbation::PerturbationPlan;
use egui::RichText;

/// The next assessment's settings.
pub struct AssessmentView {
    /// The posture the next impedance assessment holds, m.
    posture_m: Vec2,
    /// Rounds of the eight pulses of the next assessment.
    rounds: u32,
}

impl AssessmentView {
    /// At the path's centre `posture_m`, with the standard rounds.
    #[must_use]
    pub fn new(posture_m: Vec2) -> Self {
        Self { posture_m, rounds: PerturbationPlan::standard().rounds }
    }

    /// Sets the rounds of the eight pulses of the next assessment (1–50).
    pub fn set_rounds(&mut self, rounds: u32) {
        self.rounds = rounds.clamp(1, 50);
    }

    /// The assessment the button asks for.
    #[must_use]
    pub const fn request(&self) -> AssessRequest {
        AssessRequest { posture_m: self.posture_m, rounds: self.rounds }
    }

    /// The section: posture, rounds, the button, the latest result.
    pub fn ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        egui::Grid::new("assessment").num_columns(2).show(ui, |ui| {
            let p = &mut self.posture_m;
            param_row(ui, "Posture x", &mut p.x, &Knob::mm(200.0..=500.0, 5.0));
            param_row(ui, "Posture y", &mut p.y, &Knob::mm(0.0..=350.0, 5.0));
        });
        let simulator = s.cfg().device == crate::live::DeviceChoice::Simulator;
        let mut rounds = f64::from(self.rounds);
        egui::Grid::new("assessment-rounds").num_columns(2).show(ui, |ui| {
            param_row(ui, "Rounds", &mut rounds, &Knob::new(1.0..=20.0, 1.0, "× 8 pulses"));
        });
        self.set_rounds(rounds.round() as u32);
        let label = if simulator { "Assess on the simulator" } else { "Assess on the robot" };
        if ui.add_enabled(!s.is_running(), egui::Button::new(label)).clicked() {
            out.push(Action::Assess(self.request()));
        }
        let secs = PerturbationPlan { rounds: self.rounds, ..PerturbationPlan::standard() }.end_secs();
        ui.label(
            RichText::new(format!(
                "Holds the posture and pushes the arm some 15 mm in eight directions ({secs:.0} s)."
            ))
            .size(13.0),
        );
        if let Some(a) = s.assessment() {
            result_ui(ui, a);
        }
    }
}

/// The latest assessment's matrices and fit.
fn result_ui(ui: &mut egui::Ui, a: &super::session::AssessmentResult) {
    let (k, b, m) = (a.fit.stiffness_n_per_m, a.fit.damping_ns_per_m, a.fit.mass_kg);
    let e = control_core::model::stiffness::StiffnessEllipse::of(k);
    let row = |name: &str, v: control_core::Mat2, unit: &str, digits: usize| {
        format!(
            "{name} [[{:.d$}, {:.d$}], [{:.d$}, {:.d$}]] {unit}",
            v[(0, 0)],
            v[(0, 1)],
            v[(1, 0)],
            v[(1, 1)],
            d = digits
        )
    };
    ui.label(row("K", k, "N/m", 0));
    ui.label(format!(
        "  principal {:.0} / {:.0} N/m, major axis {:.0}°",
        e.major_n_per_m,
        e.minor_n_per_m,
        e.major_axis_angle_rad.to_degrees()
    ));
    ui.label(row("B", b, "N·s/m", 1));
    ui.label(row("M", m, "kg", 2));
    ui.label(format!("fit R² {:.3}, residual {:.2} N", a.fit.r_squared, a.fit.residual_rms_n));
    if let Some(t) = &a.truth {
        ui.label(RichText::new(row("true K", t.stiffness_n_per_m, "N/m", 0)).size(13.0));
    }
}
