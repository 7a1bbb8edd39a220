//! The parameter controls, each with its unit and limits. Live ones (stiffness, mechanical
//! stiffness, `v_max`, dead band, force training's desired force and law) reach the control
//! loop at once and are recorded as events; the path, force training's circle, the duration
//! and the virtual patient apply to the next session.

use super::app::{Notice, TherapistApp};
use super::labels::stage_title;
use control_core::model::stage::Stage;
use control_core::runtime::RuntimeCommand;
use egui::{RichText, Role, WidgetInfo};
use std::ops::RangeInclusive;

/// `-` button, drag value, `+` button for one number named `label` (its accessible name; the
/// buttons are "decrease …" and "increase …"). `scale` converts the SI value to the unit shown
/// (1000 for mm). Returns true when it changed.
fn stepper(
    ui: &mut egui::Ui,
    label: &str,
    value_si: &mut f64,
    range: RangeInclusive<f64>,
    step: f64,
    scale: f64,
) -> bool {
    let mut shown = *value_si * scale;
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
        *value_si = shown.clamp(*range.start(), *range.end()) / scale;
        true
    } else {
        false
    }
}

/// A grid row: label, stepper, unit with its limits.
fn param_row(
    ui: &mut egui::Ui,
    label: &str,
    value_si: &mut f64,
    range: RangeInclusive<f64>,
    step: f64,
    unit: &str,
    scale: f64,
) -> bool {
    ui.label(label);
    let changed = ui
        .horizontal(|ui| {
            let c = stepper(ui, label, value_si, range.clone(), step, scale);
            ui.label(RichText::new(format!("{unit} ({}-{})", range.start(), range.end())).size(13.0));
            c
        })
        .inner;
    ui.end_row();
    changed
}

/// All the parameters.
pub fn parameters_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    ui.heading("Stiffness, N/m (0-1000)");
    egui::Grid::new("stiffness").num_columns(3).show(ui, |ui| {
        ui.label("");
        ui.label(RichText::new("along path").strong());
        ui.label(RichText::new("across").strong());
        ui.end_row();
        for stage in Stage::ALL {
            let mut s = app.protocol.stage_stiffness.get(stage);
            let title = stage_title(stage);
            ui.label(title);
            let a = stepper(ui, &format!("{title}, along"), &mut s.movement_n_per_m, 0.0..=1000.0, 10.0, 1.0);
            let b = stepper(ui, &format!("{title}, across"), &mut s.cross_n_per_m, 0.0..=1000.0, 10.0, 1.0);
            ui.end_row();
            if a || b {
                *app.protocol.stage_stiffness.get_mut(stage) = s;
                app.send_stage_stiffness(stage);
            }
        }
    });
    egui::Grid::new("mech").num_columns(2).show(ui, |ui| {
        let mut k = app.protocol.mech_stiffness_n_per_m;
        if param_row(ui, "Mechanical stiffness", &mut k, 20.0..=160.0, 5.0, "N/m", 1.0) {
            set_mech_stiffness(app, k);
        }
    });
    ui.heading("Assistance");
    egui::Grid::new("assistance").num_columns(2).show(ui, |ui| {
        let mut c = app.protocol.command;
        let a = param_row(ui, "Speed limit v_max", &mut c.v_max_m_per_s, 1.0..=50.0, 1.0, "mm/s", 1000.0);
        let b = param_row(ui, "Force dead band", &mut c.dead_band_n, 0.0..=50.0, 0.5, "N", 1.0);
        if a || b {
            app.protocol.command = c;
            app.send(RuntimeCommand::SetCommandParams(c));
        }
    });
    let running = app.is_running();
    egui::CollapsingHeader::new(RichText::new("Path and session").heading()).default_open(false).show(ui, |ui| {
        ui.add_enabled_ui(!running, |ui| next_session_ui(app, ui));
        if running {
            ui.label(RichText::new("Path, duration and patient apply to the next session.").size(13.0));
        }
    });
    egui::CollapsingHeader::new(RichText::new("Force training").heading()).default_open(false).show(ui, |ui| {
        ui.add_enabled_ui(!running, |ui| force_circle_ui(app, ui));
        if running {
            ui.label(RichText::new("The circle applies to the next session.").size(13.0));
        }
        force_law_ui(app, ui);
    });
    egui::CollapsingHeader::new(RichText::new("Impedance assessment").heading()).default_open(false).show(ui, |ui| {
        assessment_ui(app, ui, running);
    });
    egui::CollapsingHeader::new(RichText::new("Adaptive damping").heading()).default_open(false).show(ui, |ui| {
        adaptive_ui(app, ui);
    });
    egui::CollapsingHeader::new(RichText::new("Reach").heading()).default_open(false).show(ui, |ui| {
        ui.add_enabled_ui(!running, |ui| reach_ui(app, ui));
        if running {
            ui.label(RichText::new("The reach applies to the next session.").size(13.0));
        }
    });
    egui::CollapsingHeader::new(RichText::new("Patient window").heading()).default_open(false).show(ui, |ui| {
        patient_window_ui(app, ui);
    });
    egui::CollapsingHeader::new(RichText::new("Note").heading()).default_open(false).show(ui, |ui| {
        notes_ui(app, ui);
    });
}

/// The reach stage (seed 002), for the next session: the distance, the robot's impedance, the
/// damping law, and the patient's impedance along the reach that `B_r` is set for — typed, or
/// taken from the last assessment (its matrices along the path's direction).
fn reach_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    use control_core::config::DampingLaw;
    let mut r = app.protocol.reach;
    egui::Grid::new("reach").num_columns(2).show(ui, |ui| {
        param_row(ui, "Distance X_d", &mut r.distance_m, 10.0..=200.0, 5.0, "mm", 1000.0);
        param_row(ui, "Robot mass M_r", &mut r.robot_mass_kg, 0.5..=20.0, 0.5, "kg", 1.0);
        param_row(ui, "Robot spring K_r", &mut r.robot_stiffness_n_per_m, 0.0..=1000.0, 10.0, "N/m", 1.0);
        param_row(ui, "Patient mass M_e", &mut r.human.mass_kg, 0.1..=20.0, 0.1, "kg", 1.0);
        param_row(ui, "Patient damping B_e", &mut r.human.damping_ns_per_m, 0.0..=500.0, 1.0, "N·s/m", 1.0);
        param_row(ui, "Patient stiffness K_e", &mut r.human.stiffness_n_per_m, 0.0..=5000.0, 10.0, "N/m", 1.0);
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
    let assessed = assessed_along_path(app);
    if ui.add_enabled(assessed.is_some(), egui::Button::new("Patient impedance from the last assessment")).clicked()
        && let Some(human) = assessed
    {
        r.human = human;
    }
    if let Some(human) = from_table_ui(app, ui, "reach") {
        r.human = human;
    }
    ui.add(
        egui::Label::new(
            RichText::new(format!(
                "B_r {:.1} N·s/m at ζ 0.65, {:.1} at ζ 1.0 (seed 002, eq. 4)",
                r.robot_damping_ns_per_m(0.65),
                r.robot_damping_ns_per_m(1.0)
            ))
            .size(13.0),
        )
        .wrap(),
    );
    if r != app.protocol.reach {
        match r.check_feasible() {
            Ok(()) => app.protocol.reach = r,
            Err(e) => app.notice = Some(Notice::Error(format!("Reach refused: {e}"))),
        }
    }
}

/// Adaptive damping in the active and resistive stages (seed 002's law on the tracking task):
/// live, recorded; refused with the reason when infeasible for the patient's impedance.
fn adaptive_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    use control_core::config::DampingLaw;
    let mut a = app.protocol.adaptive_damping;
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
        param_row(ui, "Robot M_r", &mut a.robot_mass_kg, 0.5..=20.0, 0.5, "kg", 1.0);
        param_row(ui, "Patient M_e", &mut a.human.mass_kg, 0.1..=20.0, 0.1, "kg", 1.0);
        param_row(ui, "Patient B_e", &mut a.human.damping_ns_per_m, 0.0..=500.0, 1.0, "N·s/m", 1.0);
        param_row(ui, "Patient K_e", &mut a.human.stiffness_n_per_m, 0.0..=5000.0, 10.0, "N/m", 1.0);
    });
    let assessed = assessed_along_path(app);
    if ui.add_enabled(assessed.is_some(), egui::Button::new("Adaptive damping from the last assessment")).clicked()
        && let Some(human) = assessed
    {
        a.human = human;
    }
    if let Some(human) = from_table_ui(app, ui, "adaptive damping") {
        a.human = human;
    }
    let elastic = app.protocol.resistive.elastic_n_per_m;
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
    if a != app.protocol.adaptive_damping {
        match a.check_feasible(0.0) {
            Ok(()) => {
                app.protocol.adaptive_damping = a;
                app.send(RuntimeCommand::SetAdaptiveDamping(a));
            }
            Err(e) => app.notice = Some(Notice::Error(format!("Adaptive damping refused: {e}"))),
        }
    }
}

/// A query into seed 002's Table I (subject, condition, distance, force; the console's one
/// query, shared by the sections that use it) and its button: the impedance it gives when
/// clicked, or `None` (a refused query — outside the table, subject C in condition II — is
/// shown with the reason). `what` names the section in the button's label.
fn from_table_ui(
    app: &mut TherapistApp,
    ui: &mut egui::Ui,
    what: &str,
) -> Option<control_core::config::HumanImpedance> {
    use control_core::model::impedance::table::{Condition, HumanImpedanceTable};
    let (mut subject, mut condition, mut distance_cm, mut force_n) = app.table_query;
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
        param_row(ui, "Distance l", &mut distance_cm, 80.0..=95.0, 1.0, "cm", 1.0);
        param_row(ui, "Force F_d", &mut force_n, 0.0..=40.0, 5.0, "N", 1.0);
    });
    app.table_query = (subject, condition, distance_cm, force_n);
    if !ui.button(format!("{} from seed 002's Table I", capitalised(what))).clicked() {
        return None;
    }
    let looked_up =
        HumanImpedanceTable::seed002().and_then(|t| t.lookup(&subject.to_string(), condition, distance_cm, force_n));
    match looked_up {
        Ok(l) => Some(control_core::config::HumanImpedance {
            mass_kg: l.mass_kg,
            damping_ns_per_m: l.damping_ns_per_m,
            stiffness_n_per_m: l.stiffness_n_per_m,
        }),
        Err(e) => {
            app.notice = Some(Notice::Error(format!("Table I refused: {e}")));
            None
        }
    }
}

/// `what` with its first letter upper-case.
fn capitalised(what: &str) -> String {
    let mut c = what.chars();
    c.next().map_or_else(String::new, |f| f.to_uppercase().chain(c).collect())
}

/// The last assessment's impedance along the path's direction `u`: `uᵀ M u`, `uᵀ B u`, `uᵀ K u`.
fn assessed_along_path(app: &TherapistApp) -> Option<control_core::config::HumanImpedance> {
    let fit = app.assessment.as_ref()?.fit;
    let u = app.protocol.trajectory.movement_dir();
    let along = |m: control_core::Mat2| u.dot(&(m * u));
    Some(control_core::config::HumanImpedance {
        mass_kg: along(fit.mass_kg),
        damping_ns_per_m: along(fit.damping_ns_per_m),
        stiffness_n_per_m: along(fit.stiffness_n_per_m),
    })
}

/// A mechanical stiffness the muscles cannot realise along the path is refused, not clamped.
fn set_mech_stiffness(app: &mut TherapistApp, k: f64) {
    let robot = &app.cfg.robot;
    match control_core::session::runner::check_path(robot, &app.protocol.trajectory, k) {
        Ok(()) => {
            app.protocol.mech_stiffness_n_per_m = k;
            app.send(RuntimeCommand::SetMechStiffness(k));
        }
        Err(e) => app.notice = Some(Notice::Error(format!("Mechanical stiffness {k:.0} N/m refused: {e}"))),
    }
}

/// Force training's circle (seed 001), for the next session: a new circle mid-session would
/// move the target in a step.
fn force_circle_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    let mut ft = app.protocol.force_training;
    egui::Grid::new("force-training-circle").num_columns(2).show(ui, |ui| {
        let c = &mut ft.path;
        param_row(ui, "Circle centre x", &mut c.centre_m.x, 200.0..=500.0, 5.0, "mm", 1000.0);
        param_row(ui, "Circle centre y", &mut c.centre_m.y, 0.0..=350.0, 5.0, "mm", 1000.0);
        param_row(ui, "Circle radius", &mut c.radius_m, 10.0..=200.0, 5.0, "mm", 1000.0);
        param_row(ui, "Circle ω", &mut c.omega_rad_per_s, -2.0..=2.0, 0.05, "rad/s", 1.0);
    });
    apply_force_training(app, ft, false);
}

/// Force training's desired force and hybrid law (seed 001): live, like the stiffness.
fn force_law_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    let mut ft = app.protocol.force_training;
    egui::Grid::new("force-training-law").num_columns(2).show(ui, |ui| {
        if let control_core::config::ForceProfile::Rotating { amplitude_n } = &mut ft.desired_force {
            param_row(ui, "Desired force", amplitude_n, 0.0..=100.0, 1.0, "N", 1.0);
        }
        let h = &mut ft.hybrid;
        param_row(ui, "Error E_max x", &mut h.e_max_m.x, 5.0..=300.0, 5.0, "mm", 1000.0);
        param_row(ui, "Error E_max y", &mut h.e_max_m.y, 5.0..=300.0, 5.0, "mm", 1000.0);
        param_row(ui, "α min", &mut h.alpha_min, 0.01..=0.5, 0.01, "", 1.0);
        param_row(ui, "α max", &mut h.alpha_max, 0.5..=0.99, 0.01, "", 1.0);
        param_row(ui, "Mass M", &mut h.mass_kg, 1.0..=5000.0, 10.0, "kg", 1.0);
        param_row(ui, "Damping D1", &mut h.d1_ns_per_m, 0.0..=10000.0, 10.0, "N·s/m", 1.0);
        param_row(ui, "Damping D2", &mut h.d2_ns_per_m, 0.0..=10000.0, 10.0, "N·s/m", 1.0);
        param_row(ui, "Stiffness K", &mut h.k_n_per_m, 0.0..=50000.0, 100.0, "N/m", 1.0);
    });
    ui.label(RichText::new("E_max: the error at which α reaches 1; D1 position, D2 force mode.").size(13.0));
    apply_force_training(app, ft, true);
}

/// Takes an edited force training when it passes its check (a desired force above the cap —
/// 2/3 of the supervisor's force limit — is refused with the reason, not clamped); a `live`
/// edit also reaches the running loop, which records it.
fn apply_force_training(app: &mut TherapistApp, ft: control_core::config::ForceTraining, live: bool) {
    if ft == app.protocol.force_training {
        return;
    }
    match ft.check(app.cfg.robot.safety.force_limit_n) {
        Ok(()) => {
            app.protocol.force_training = ft;
            if live {
                app.send(RuntimeCommand::SetForceLaw { desired_force: ft.desired_force, hybrid: ft.hybrid });
            }
        }
        Err(e) => app.notice = Some(Notice::Error(format!("Force training setting refused: {e}"))),
    }
}

fn next_session_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    egui::Grid::new("path").num_columns(2).show(ui, |ui| {
        let tr = &mut app.protocol.trajectory;
        param_row(ui, "Centre x", &mut tr.centre_m.x, 200.0..=500.0, 5.0, "mm", 1000.0);
        param_row(ui, "Centre y", &mut tr.centre_m.y, 0.0..=350.0, 5.0, "mm", 1000.0);
        param_row(ui, "Amplitude", &mut tr.amplitude_m, 0.0..=100.0, 5.0, "mm", 1000.0);
        param_row(ui, "Angular speed ω", &mut tr.omega_rad_per_s, 0.01..=1.0, 0.01, "rad/s", 1.0);
        param_row(ui, "Direction", &mut tr.direction_rad, -180.0..=180.0, 5.0, "°", 180.0 / std::f64::consts::PI);
        let mut d = app.duration_secs;
        if param_row(ui, "Duration", &mut d, 10.0..=3600.0, 10.0, "s", 1.0) {
            app.duration_secs = d;
        }
    });
    if app.cfg.device == crate::live::DeviceChoice::Simulator {
        egui::ComboBox::new("virtual-patient", "Virtual patient").selected_text(app.patient.clone()).show_ui(
            ui,
            |ui| {
                for p in ["none", "healthy", "impaired"] {
                    ui.selectable_value(&mut app.patient, p.to_owned(), p);
                }
            },
        );
    }
}

/// The impedance assessment (seed 002): the posture, the button, and the latest result — the
/// patient's M, B, K at the hand and the stiffness ellipse's principal values (the ellipse is
/// drawn in the workspace view).
fn assessment_ui(app: &mut TherapistApp, ui: &mut egui::Ui, running: bool) {
    egui::Grid::new("assessment").num_columns(2).show(ui, |ui| {
        let p = &mut app.assess_posture_m;
        param_row(ui, "Posture x", &mut p.x, 200.0..=500.0, 5.0, "mm", 1000.0);
        param_row(ui, "Posture y", &mut p.y, 0.0..=350.0, 5.0, "mm", 1000.0);
    });
    let simulator = app.cfg.device == crate::live::DeviceChoice::Simulator;
    let mut rounds = f64::from(app.assess_rounds);
    egui::Grid::new("assessment-rounds").num_columns(2).show(ui, |ui| {
        param_row(ui, "Rounds", &mut rounds, 1.0..=20.0, 1.0, "× 8 pulses", 1.0);
    });
    app.set_assess_rounds(rounds.round() as u32);
    let label = if simulator { "Assess on the simulator" } else { "Assess on the robot" };
    if ui.add_enabled(!running, egui::Button::new(label)).clicked() {
        app.assess();
    }
    let secs = control_core::model::impedance::perturbation::PerturbationPlan {
        rounds: app.assess_rounds,
        ..control_core::model::impedance::perturbation::PerturbationPlan::standard()
    }
    .end_secs();
    ui.label(
        RichText::new(format!("Holds the posture and pushes the arm some 15 mm in eight directions ({secs:.0} s)."))
            .size(13.0),
    );
    let Some(a) = &app.assessment else { return };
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

fn patient_window_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    ui.checkbox(&mut app.patient_window.force_feedback, "Force feedback circle");
    ui.horizontal(|ui| {
        ui.checkbox(&mut app.patient_window.fullscreen, "Full screen on monitor");
        let l = ui.label("no.");
        ui.add(egui::DragValue::new(&mut app.patient_window.monitor).range(0..=8)).labelled_by(l.id);
    });
}

fn notes_ui(app: &mut TherapistApp, ui: &mut egui::Ui) {
    ui.add(egui::TextEdit::singleline(&mut app.note_text).hint_text("a note for the record"));
    let refusal = crate::text::refusal(&app.note_text, crate::text::MAX_NOTE_CHARS);
    if let Some(why) = refusal.as_ref().filter(|_| !app.note_text.is_empty()) {
        ui.colored_label(ui.visuals().warn_fg_color, format!("The note {why}."));
    }
    let ok = app.is_running() && refusal.is_none();
    if ui.add_enabled(ok, egui::Button::new("Add note")).clicked() {
        let text = std::mem::take(&mut app.note_text);
        app.add_note(text.trim());
    }
}
