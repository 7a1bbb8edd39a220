//! The stage and parameter controls, each with its unit and limits. Live ones (stiffness,
//! mechanical stiffness, `v_max`, dead band, force training's desired force and law, adaptive
//! damping) reach the control loop at once and are recorded as events; the path, force
//! training's circle, the reach, the duration and the virtual patient apply to the next
//! session. The view edits copies and returns each change as an [`Edit`]; the session checks it.

use super::action::{Action, Applies, Edit};
use super::labels::stage_title;
use super::notice::Refusal;
use super::session::Session;
use super::widgets::{Knob, param_row, stepper};
use control_core::config::{DampingLaw, HumanImpedance};
use control_core::model::impedance::table::Condition;
use control_core::model::stage::Stage;
use egui::RichText;

/// The parameter controls and the one query into seed 002's Table I that the damping settings
/// share: subject, condition, distance (cm), force (N).
pub struct ParamsView {
    table_query: (char, Condition, f64, f64),
}

impl Default for ParamsView {
    fn default() -> Self {
        Self { table_query: ('A', Condition::I, 85.0, 20.0) }
    }
}

impl ParamsView {
    /// The stiffness of each stage, the mechanical stiffness, the assistance, the path and
    /// session, force training.
    pub fn ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        stiffness_ui(ui, s, out);
        egui::Grid::new("mech").num_columns(2).show(ui, |ui| {
            let mut k = s.protocol().mech_stiffness_n_per_m;
            if param_row(ui, "Mechanical stiffness", &mut k, &Knob::new(20.0..=160.0, 5.0, "N/m")) {
                out.push(Action::Edit(Edit::MechStiffness(k)));
            }
        });
        ui.heading("Assistance");
        egui::Grid::new("assistance").num_columns(2).show(ui, |ui| {
            let mut c = s.protocol().command;
            let speed = Knob::new(1.0..=50.0, 1.0, "mm/s").shown_as("mm/s", 1000.0);
            let a = param_row(ui, "Speed limit v_max", &mut c.v_max_m_per_s, &speed);
            let b = param_row(ui, "Force dead band", &mut c.dead_band_n, &Knob::new(0.0..=50.0, 0.5, "N"));
            if a || b {
                out.push(Action::Edit(Edit::Command(c)));
            }
        });
        let running = s.is_running();
        egui::CollapsingHeader::new(RichText::new("Path and session").heading()).default_open(false).show(ui, |ui| {
            ui.add_enabled_ui(!running, |ui| next_session_ui(ui, s, out));
            if running {
                ui.label(RichText::new("Path, duration and patient apply to the next session.").size(13.0));
            }
        });
        egui::CollapsingHeader::new(RichText::new("Force training").heading()).default_open(false).show(ui, |ui| {
            ui.add_enabled_ui(!running, |ui| force_circle_ui(ui, s, out));
            if running {
                ui.label(RichText::new("The circle applies to the next session.").size(13.0));
            }
            force_law_ui(ui, s, out);
        });
    }

    /// Adaptive damping and the reach stage.
    pub fn damping_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        egui::CollapsingHeader::new(RichText::new("Adaptive damping").heading()).default_open(false).show(ui, |ui| {
            self.adaptive_ui(ui, s, out);
        });
        let running = s.is_running();
        egui::CollapsingHeader::new(RichText::new("Reach").heading()).default_open(false).show(ui, |ui| {
            ui.add_enabled_ui(!running, |ui| self.reach_ui(ui, s, out));
            if running {
                ui.label(RichText::new("The reach applies to the next session.").size(13.0));
            }
        });
    }

    /// The reach stage (seed 002), for the next session: the distance, the robot's impedance,
    /// the damping law, and the patient's impedance along the reach that `B_r` is set for —
    /// typed, or taken from the last assessment (its matrices along the path's direction).
    fn reach_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        let mut r = s.protocol().reach;
        egui::Grid::new("reach").num_columns(2).show(ui, |ui| {
            param_row(ui, "Distance X_d", &mut r.distance_m, &Knob::mm(10.0..=200.0, 5.0));
            param_row(ui, "Robot mass M_r", &mut r.robot_mass_kg, &Knob::new(0.5..=20.0, 0.5, "kg"));
            let k = Knob::new(0.0..=1000.0, 10.0, "N/m");
            param_row(ui, "Robot spring K_r", &mut r.robot_stiffness_n_per_m, &k);
            human_rows(ui, &mut r.human, ["Patient mass M_e", "Patient damping B_e", "Patient stiffness K_e"]);
        });
        ui.horizontal(|ui| {
            ui.label("Damping ratio");
            for (law, name) in [
                (DampingLaw::Fixed { zeta: 0.65 }, "ζ 0.65"),
                (DampingLaw::Fixed { zeta: 1.0 }, "ζ 1.0"),
                (DampingLaw::Graded, "graded"),
            ] {
                if ui.selectable_label(r.damping == law, name).clicked() {
                    r.damping = law;
                }
            }
        });
        if let Some(human) = self.impedance_taken_ui(ui, s, "Patient impedance from the last assessment", "reach", out)
        {
            r.human = human;
        }
        let text = format!(
            "B_r {:.1} N·s/m at ζ 0.65, {:.1} at ζ 1.0 (seed 002, eq. 4)",
            r.robot_damping_ns_per_m(0.65),
            r.robot_damping_ns_per_m(1.0)
        );
        ui.add(egui::Label::new(RichText::new(text).size(13.0)).wrap());
        if r != s.protocol().reach {
            out.push(Action::Edit(Edit::Reach(r)));
        }
    }

    /// Adaptive damping in the active and resistive stages (seed 002's law on the tracking
    /// task): live, recorded; refused with the reason when infeasible for the patient's
    /// impedance.
    fn adaptive_ui(&mut self, ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        let mut a = s.protocol().adaptive_damping;
        ui.horizontal(|ui| {
            for (law, name) in [
                (None, "off"),
                (Some(DampingLaw::Fixed { zeta: 0.65 }), "ζ = 0.65"),
                (Some(DampingLaw::Fixed { zeta: 1.0 }), "ζ = 1.0"),
                (Some(DampingLaw::Graded), "graded ζ"),
            ] {
                if ui.selectable_label(a.law == law, name).clicked() {
                    a.law = law;
                }
            }
        });
        egui::Grid::new("adaptive-damping").num_columns(2).show(ui, |ui| {
            param_row(ui, "Robot M_r", &mut a.robot_mass_kg, &Knob::new(0.5..=20.0, 0.5, "kg"));
            human_rows(ui, &mut a.human, ["Patient M_e", "Patient B_e", "Patient K_e"]);
        });
        if let Some(human) =
            self.impedance_taken_ui(ui, s, "Adaptive damping from the last assessment", "adaptive damping", out)
        {
            a.human = human;
        }
        let elastic = s.protocol().resistive.elastic_n_per_m;
        let text = match a.law {
            None => "Off: the active stage's velocity law and the resistive load's viscosity as set.".to_owned(),
            Some(law) => format!(
                "B_r along the path at ζ {:.2}: active {:.1}, resistive {:.1} N·s/m (seed 002, eq. 4)",
                law.zeta_min(),
                a.robot_damping_ns_per_m(law.zeta_min(), 0.0),
                a.robot_damping_ns_per_m(law.zeta_min(), elastic)
            ),
        };
        ui.add(egui::Label::new(RichText::new(text).size(13.0)).wrap());
        if a != s.protocol().adaptive_damping {
            out.push(Action::Edit(Edit::AdaptiveDamping(a)));
        }
    }

    /// The query into seed 002's Table I (subject, condition, distance, force; shared by the
    /// sections that use it) and its button: the impedance it gives when clicked, or `None` (a
    /// refused query — outside the table, subject C in condition II — is returned as a
    /// refusal). `what` names the section in the button's label.
    /// The patient's impedance the therapist took for `what`, if any this frame: from the last
    /// assessment (the button `from_assessment`) or from seed 002's table (the table wins).
    fn impedance_taken_ui(
        &mut self,
        ui: &mut egui::Ui,
        s: &Session,
        from_assessment: &str,
        what: &str,
        out: &mut Vec<Action>,
    ) -> Option<HumanImpedance> {
        let assessed = assessed_along_path(s);
        let taken = ui.add_enabled(assessed.is_some(), egui::Button::new(from_assessment)).clicked();
        self.table_ui(ui, what, out).or(if taken { assessed } else { None })
    }

    fn table_ui(&mut self, ui: &mut egui::Ui, what: &str, out: &mut Vec<Action>) -> Option<HumanImpedance> {
        use control_core::model::impedance::table::HumanImpedanceTable;
        let (mut subject, mut condition, mut distance_cm, mut force_n) = self.table_query;
        ui.horizontal(|ui| {
            ui.label("Table I");
            for s in ['A', 'B', 'C'] {
                if ui.selectable_label(subject == s, s.to_string()).clicked() {
                    subject = s;
                }
            }
            for c in [Condition::I, Condition::II] {
                if ui.selectable_label(condition == c, c.name()).clicked() {
                    condition = c;
                }
            }
        });
        egui::Grid::new(format!("table-{what}")).num_columns(2).show(ui, |ui| {
            param_row(ui, "Distance l", &mut distance_cm, &Knob::new(80.0..=95.0, 1.0, "cm"));
            param_row(ui, "Force F_d", &mut force_n, &Knob::new(0.0..=40.0, 5.0, "N"));
        });
        self.table_query = (subject, condition, distance_cm, force_n);
        if !ui.button(format!("{} from seed 002's Table I", capitalised(what))).clicked() {
            return None;
        }
        let looked_up = HumanImpedanceTable::seed002()
            .and_then(|t| t.lookup(&subject.to_string(), condition, distance_cm, force_n));
        match looked_up {
            Ok(l) => Some(HumanImpedance {
                mass_kg: l.mass_kg,
                damping_ns_per_m: l.damping_ns_per_m,
                stiffness_n_per_m: l.stiffness_n_per_m,
            }),
            Err(e) => {
                out.push(Action::Refused(Refusal(format!("Table I refused: {e}"))));
                None
            }
        }
    }
}

/// The stiffness grid: along and across the path for each stage (live).
fn stiffness_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    ui.heading("Stiffness, N/m (0-1000)");
    egui::Grid::new("stiffness").num_columns(3).show(ui, |ui| {
        ui.label("");
        ui.label(RichText::new("along path").strong());
        ui.label(RichText::new("across").strong());
        ui.end_row();
        let knob = Knob::new(0.0..=1000.0, 10.0, "N/m");
        for stage in Stage::ALL {
            let mut k = s.protocol().stage_stiffness.get(stage);
            let title = stage_title(stage);
            ui.label(title);
            let a = stepper(ui, &format!("{title}, along"), &mut k.movement_n_per_m, &knob);
            let b = stepper(ui, &format!("{title}, across"), &mut k.cross_n_per_m, &knob);
            ui.end_row();
            if a || b {
                out.push(Action::Edit(Edit::StageStiffness(stage, k)));
            }
        }
    });
}

/// The patient's mass, damping and stiffness rows, named `names`.
fn human_rows(ui: &mut egui::Ui, h: &mut HumanImpedance, names: [&str; 3]) {
    param_row(ui, names[0], &mut h.mass_kg, &Knob::new(0.1..=20.0, 0.1, "kg"));
    param_row(ui, names[1], &mut h.damping_ns_per_m, &Knob::new(0.0..=500.0, 1.0, "N·s/m"));
    param_row(ui, names[2], &mut h.stiffness_n_per_m, &Knob::new(0.0..=5000.0, 10.0, "N/m"));
}

/// `what` with its first letter upper-case.
fn capitalised(what: &str) -> String {
    let mut c = what.chars();
    c.next().map_or_else(String::new, |f| f.to_uppercase().chain(c).collect())
}

/// The last assessment's impedance along the path's direction `u`: `uᵀ M u`, `uᵀ B u`, `uᵀ K u`.
fn assessed_along_path(s: &Session) -> Option<HumanImpedance> {
    let fit = s.assessment()?.fit;
    let u = s.protocol().trajectory.movement_dir();
    let along = |m: control_core::Mat2| u.dot(&(m * u));
    Some(HumanImpedance {
        mass_kg: along(fit.mass_kg),
        damping_ns_per_m: along(fit.damping_ns_per_m),
        stiffness_n_per_m: along(fit.stiffness_n_per_m),
    })
}

/// Force training's circle (seed 001), for the next session: a new circle mid-session would
/// move the target in a step.
fn force_circle_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    let mut ft = s.protocol().force_training;
    egui::Grid::new("force-training-circle").num_columns(2).show(ui, |ui| {
        let c = &mut ft.path;
        param_row(ui, "Circle centre x", &mut c.centre_m.x, &Knob::mm(200.0..=500.0, 5.0));
        param_row(ui, "Circle centre y", &mut c.centre_m.y, &Knob::mm(0.0..=350.0, 5.0));
        param_row(ui, "Circle radius", &mut c.radius_m, &Knob::mm(10.0..=200.0, 5.0));
        param_row(ui, "Circle ω", &mut c.omega_rad_per_s, &Knob::new(-2.0..=2.0, 0.05, "rad/s"));
    });
    if ft != s.protocol().force_training {
        out.push(Action::Edit(Edit::ForceTraining(ft, Applies::NextSession)));
    }
}

/// Force training's desired force and hybrid law (seed 001): live, like the stiffness.
fn force_law_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    let mut ft = s.protocol().force_training;
    egui::Grid::new("force-training-law").num_columns(2).show(ui, |ui| {
        if let control_core::config::ForceProfile::Rotating { amplitude_n } = &mut ft.desired_force {
            param_row(ui, "Desired force", amplitude_n, &Knob::new(0.0..=100.0, 1.0, "N"));
        }
        let h = &mut ft.hybrid;
        param_row(ui, "Error E_max x", &mut h.e_max_m.x, &Knob::mm(5.0..=300.0, 5.0));
        param_row(ui, "Error E_max y", &mut h.e_max_m.y, &Knob::mm(5.0..=300.0, 5.0));
        param_row(ui, "α min", &mut h.alpha_min, &Knob::new(0.01..=0.5, 0.01, ""));
        param_row(ui, "α max", &mut h.alpha_max, &Knob::new(0.5..=0.99, 0.01, ""));
        param_row(ui, "Mass M", &mut h.mass_kg, &Knob::new(1.0..=5000.0, 10.0, "kg"));
        param_row(ui, "Damping D1", &mut h.d1_ns_per_m, &Knob::new(0.0..=10000.0, 10.0, "N·s/m"));
        param_row(ui, "Damping D2", &mut h.d2_ns_per_m, &Knob::new(0.0..=10000.0, 10.0, "N·s/m"));
        param_row(ui, "Stiffness K", &mut h.k_n_per_m, &Knob::new(0.0..=50000.0, 100.0, "N/m"));
    });
    ui.label(RichText::new("E_max: the error at which α reaches 1; D1 position, D2 force mode.").size(13.0));
    if ft != s.protocol().force_training {
        out.push(Action::Edit(Edit::ForceTraining(ft, Applies::Live)));
    }
}

/// The path, the duration and the virtual patient of the next session.
fn next_session_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
    egui::Grid::new("path").num_columns(2).show(ui, |ui| {
        let mut tr = s.protocol().trajectory;
        param_row(ui, "Centre x", &mut tr.centre_m.x, &Knob::mm(200.0..=500.0, 5.0));
        param_row(ui, "Centre y", &mut tr.centre_m.y, &Knob::mm(0.0..=350.0, 5.0));
        param_row(ui, "Amplitude", &mut tr.amplitude_m, &Knob::mm(0.0..=100.0, 5.0));
        param_row(ui, "Angular speed ω", &mut tr.omega_rad_per_s, &Knob::new(0.01..=1.0, 0.01, "rad/s"));
        let degrees = Knob::new(-180.0..=180.0, 5.0, "°").shown_as("°", 180.0 / std::f64::consts::PI);
        param_row(ui, "Direction", &mut tr.direction_rad, &degrees);
        if tr != s.protocol().trajectory {
            out.push(Action::Edit(Edit::Trajectory(tr)));
        }
        let mut d = s.duration_secs();
        if param_row(ui, "Duration", &mut d, &Knob::new(10.0..=3600.0, 10.0, "s")) {
            out.push(Action::Edit(Edit::DurationSecs(d)));
        }
    });
    if s.cfg().device == crate::live::DeviceChoice::Simulator {
        let mut pick = s.patient();
        egui::ComboBox::new("virtual-patient", "Virtual patient").selected_text(pick).show_ui(ui, |ui| {
            for p in ["none", "healthy", "impaired"] {
                ui.selectable_value(&mut pick, p, p);
            }
        });
        if pick != s.patient() {
            out.push(Action::Edit(Edit::VirtualPatient(pick.to_owned())));
        }
    }
}
