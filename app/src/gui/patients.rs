//! The console on a data folder (`--data`): the patient picker at start (search the folder's
//! patients, or add one: a pseudonym only, never a name) and the header's "Change patient…"
//! and "Progress". The session holds the folder and reads it.

use super::action::{Action, NewPatient, PatientAction};
use super::session::{FolderView, Session};
use super::theme;
use crate::disk::registry::AffectedSide;
use egui::RichText;

/// The picker's own state: shown or not, the search, the patient being typed.
pub struct PatientPicker {
    /// The picker is shown.
    picking: bool,
    /// The search text.
    search: String,
    /// The patient being added.
    new: NewPatient,
}

impl PatientPicker {
    /// The picker, shown when the folder `folder` has no patient chosen.
    #[must_use]
    pub fn new(folder: Option<&FolderView>) -> Self {
        Self {
            picking: folder.is_some_and(|f| f.chosen().is_none()),
            search: String::new(),
            new: NewPatient::default(),
        }
    }

    /// Shows the picker.
    pub const fn open(&mut self) {
        self.picking = true;
    }

    /// Hides the picker (a patient was chosen).
    pub const fn close(&mut self) {
        self.picking = false;
    }

    /// The patient as typed.
    #[must_use]
    pub fn new_patient(&self) -> NewPatient {
        self.new.clone()
    }

    /// Empties the patient typed (it was added).
    pub fn clear_new(&mut self) {
        self.new = NewPatient::default();
    }

    /// The header's patient part: "Change…" and "Progress".
    pub fn header_ui(ui: &mut egui::Ui, s: &Session, out: &mut Vec<Action>) {
        let Some(f) = s.folder() else { return };
        ui.add_enabled_ui(!s.is_running(), |ui| {
            if ui.button("Change patient…").clicked() {
                out.push(Action::Patient(PatientAction::Change));
            }
        });
        let open = f.progress_open();
        if ui.add_enabled(f.chosen().is_some(), egui::Button::selectable(open, "Progress")).clicked() {
            out.push(Action::Patient(PatientAction::ShowProgress(!open)));
        }
    }

    /// The picker (a modal while no patient is chosen, or when asked for).
    pub fn ui(&mut self, ctx: &egui::Context, s: &Session, out: &mut Vec<Action>) {
        let Some(f) = s.folder() else { return };
        if !self.picking {
            return;
        }
        let mut cancel = false;
        egui::Modal::new(egui::Id::unique("patient-picker")).show(ctx, |ui| {
            ui.set_width(520.0);
            ui.heading("Choose the patient");
            ui.label(RichText::new(format!("data folder {}", f.dir().display())).size(13.0));
            ui.horizontal(|ui| {
                let l = ui.label("search");
                ui.add(egui::TextEdit::singleline(&mut self.search).desired_width(300.0)).labelled_by(l.id);
            });
            let choose = list_ui(ui, f, &self.search);
            ui.separator();
            ui.label(RichText::new("Add a patient").strong());
            self.new_patient_ui(ui);
            ui.label(
                RichText::new("A pseudonym only, never a name: Tonus cannot tell whether it is a real name.")
                    .size(13.0),
            );
            ui.horizontal(|ui| {
                if ui.button(RichText::new("Add patient").size(16.0)).clicked() {
                    out.push(Action::Patient(PatientAction::Add(self.new_patient())));
                }
                if f.chosen().is_some() && ui.button(RichText::new("Cancel").size(16.0)).clicked() {
                    cancel = true;
                }
            });
            if let Some(e) = f.error() {
                ui.label(RichText::new(e).color(theme::STOP_RED).strong());
            }
            if let Some(p) = choose {
                out.push(Action::Patient(PatientAction::Choose(p)));
            }
        });
        if cancel {
            self.picking = false;
        }
    }

    /// The fields of the patient being added.
    fn new_patient_ui(&mut self, ui: &mut egui::Ui) {
        let new = &mut self.new;
        egui::Grid::new("new-patient").num_columns(2).show(ui, |ui| {
            let l = ui.label("pseudonym");
            ui.add(egui::TextEdit::singleline(&mut new.pseudonym).desired_width(220.0)).labelled_by(l.id);
            ui.end_row();
            ui.label("affected side");
            egui::ComboBox::new("new-side", "")
                .selected_text(new.side.map_or("not known", AffectedSide::name))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut new.side, None, "not known");
                    ui.selectable_value(&mut new.side, Some(AffectedSide::Left), "left");
                    ui.selectable_value(&mut new.side, Some(AffectedSide::Right), "right");
                })
                .response
                .widget_info(|| egui::WidgetInfo::labeled(egui::accesskit::Role::ComboBox, true, "affected side"));
            ui.end_row();
            let l = ui.label("notes");
            ui.add(egui::TextEdit::multiline(&mut new.notes).desired_rows(2).desired_width(300.0)).labelled_by(l.id);
            ui.end_row();
        });
    }
}

/// The patients matching `search`: the one clicked.
fn list_ui(ui: &mut egui::Ui, f: &FolderView, search: &str) -> Option<String> {
    let mut choose = None;
    let matching = f.matching(search);
    egui::ScrollArea::vertical().max_height(260.0).show(ui, |ui| {
        if matching.is_empty() {
            ui.label(if f.patients().is_empty() {
                "No patients yet: add the first below."
            } else {
                "No patient matches."
            });
        }
        for p in matching {
            let side = p.affected_side.map_or(String::new(), |s| format!(" · {} side", s.name()));
            let notes = if p.notes.is_empty() {
                String::new()
            } else {
                format!(" · {}", p.notes.lines().next().unwrap_or_default().chars().take(40).collect::<String>())
            };
            let label = format!("{}{side}{notes}", crate::text::printable(&p.pseudonym));
            let selected = f.chosen() == Some(p.pseudonym.as_str());
            if ui.add(egui::Button::selectable(selected, RichText::new(label).size(16.0))).clicked() {
                choose = Some(p.pseudonym.clone());
            }
        }
    });
    choose
}
