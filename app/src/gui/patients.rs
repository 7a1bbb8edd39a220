//! The console on a data folder (`--data`): the patient picker at start (search the folder's
//! patients, or add one: a pseudonym only, never a name) and the progress view of the chosen
//! patient — the same numbers as `tonus progress` (one model, in
//! [`crate::disk::registry::progress`]) as `egui_plot` trend plots: the tracking error per
//! session and stage with its standard error, the movements' smoothness (SPARC) and the force
//! dead band a plan's progression reached. The folder is read on the console's thread only when
//! the therapist asks (open, search, add, choose): never per frame and never on the control
//! thread.

use super::app::{Notice, TherapistApp};
use super::theme;
use crate::disk::registry::progress::{ProgressJson, progress_of};
use crate::disk::registry::{AffectedSide, DataFolder, Patient};
use egui::{Color32, RichText};
use egui_plot::{Line, Plot, PlotPoints, Points};
use std::path::{Path, PathBuf};

/// The data folder as the console sees it.
pub struct FolderView {
    dir: PathBuf,
    /// The folder's patients, by pseudonym (as last read).
    patients: Vec<Patient>,
    /// The chosen patient's pseudonym.
    chosen: Option<String>,
    /// The picker is shown.
    pub(super) picking: bool,
    /// The picker's search text.
    pub(super) search: String,
    /// The patient being added.
    pub(super) new_pseudonym: String,
    pub(super) new_side: Option<AffectedSide>,
    pub(super) new_notes: String,
    /// Why the last read, add or choice failed.
    error: Option<String>,
    /// The chosen patient's progress (read when the view opens, again after each session).
    progress: Option<ProgressJson>,
    /// The progress view is shown.
    pub(super) progress_open: bool,
}

impl FolderView {
    /// The folder `dir`, with `pseudonym` chosen when it is one of its patients (else the
    /// picker opens).
    #[must_use]
    pub fn open(dir: &Path, pseudonym: &str) -> Self {
        let mut v = Self {
            dir: dir.to_owned(),
            patients: Vec::new(),
            chosen: None,
            picking: true,
            search: String::new(),
            new_pseudonym: String::new(),
            new_side: None,
            new_notes: String::new(),
            error: None,
            progress: None,
            progress_open: false,
        };
        v.reload();
        if v.patients.iter().any(|p| p.pseudonym == pseudonym) {
            v.chosen = Some(pseudonym.to_owned());
            v.picking = false;
        }
        v
    }

    /// Reads the patients again.
    pub fn reload(&mut self) {
        match DataFolder::open(&self.dir).and_then(|f| f.registry().patients()) {
            Ok(p) => {
                self.patients = p;
                self.error = None;
            }
            Err(e) => self.error = Some(format!("cannot read the data folder {}: {e:#}", self.dir.display())),
        }
    }

    /// The chosen patient's pseudonym.
    #[must_use]
    pub fn chosen(&self) -> Option<&str> {
        self.chosen.as_deref()
    }

    /// The patients whose pseudonym or notes hold `search`, in order: compared by their
    /// look-alike keys (`registry::pseudonym::key`: any case, any normal form, `P‐014` with
    /// U+2010 or Cyrillic `Р` as `P-014`), so a search finds every row that looks like it.
    #[must_use]
    pub fn matching(&self) -> Vec<&Patient> {
        use crate::disk::registry::pseudonym::key;
        let q = key(&self.search);
        self.patients
            .iter()
            .filter(|p| q.is_empty() || key(&p.pseudonym).contains(&q) || key(&p.notes).contains(&q))
            .collect()
    }

    /// The last error.
    #[must_use]
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// The chosen patient's progress, as last read.
    #[must_use]
    pub const fn progress(&self) -> Option<&ProgressJson> {
        self.progress.as_ref()
    }

    /// Reads the chosen patient's progress again.
    fn refresh_progress(&mut self) {
        let Some(p) = self.chosen.clone() else { return };
        match DataFolder::open(&self.dir).and_then(|f| progress_of(&f, &p)) {
            Ok(pr) => self.progress = Some(pr),
            Err(e) => self.error = Some(format!("cannot read the progress of \"{p}\": {e:#}")),
        }
    }
}

impl TherapistApp {
    /// The data folder's view (with `--data`).
    #[must_use]
    pub const fn folder(&self) -> Option<&FolderView> {
        self.folder.as_ref()
    }

    /// Chooses the patient `pseudonym` of the data folder for the next sessions (refused while
    /// a session runs, or for a pseudonym the folder does not hold).
    pub fn choose_patient(&mut self, pseudonym: &str) {
        if self.is_running() {
            self.notice = Some(Notice::Error("Stop the session before changing the patient.".into()));
            return;
        }
        let Some(f) = self.folder.as_mut() else { return };
        if !f.patients.iter().any(|p| p.pseudonym == pseudonym) {
            f.error = Some(format!("no patient \"{}\" in the data folder", crate::text::printable(pseudonym)));
            return;
        }
        f.chosen = Some(pseudonym.to_owned());
        f.picking = false;
        f.error = None;
        f.progress = None;
        pseudonym.clone_into(&mut self.cfg.pseudonym);
        if f.progress_open {
            f.refresh_progress();
        }
        self.reload_plans();
        self.notice = Some(Notice::Info(format!("Patient {pseudonym}")));
    }

    /// Adds the patient typed into the picker (pseudonym trimmed; side, notes) to the data
    /// folder and chooses them. A refused one (empty, too long, control characters, already in
    /// the folder) leaves the picker open with the reason.
    pub fn add_patient(&mut self) {
        let Some(f) = self.folder.as_mut() else { return };
        let pseudonym = f.new_pseudonym.trim().to_owned();
        if let Some(why) = crate::text::refusal(&pseudonym, crate::text::MAX_PSEUDONYM_CHARS) {
            f.error = Some(format!("The pseudonym {why}."));
            return;
        }
        if f.new_notes.split('\n').any(|line| crate::text::control_char(line).is_some()) {
            f.error = Some("The notes hold control characters other than line breaks.".into());
            return;
        }
        let p = Patient {
            pseudonym: pseudonym.clone(),
            affected_side: f.new_side,
            notes: f.new_notes.trim().to_owned(),
            created_unix_secs: crate::disk::dates::unix_now().unwrap_or(0),
        };
        match DataFolder::open(&f.dir).and_then(|mut d| d.add_patient(&p)) {
            Ok(()) => {
                f.new_pseudonym.clear();
                f.new_notes.clear();
                f.new_side = None;
                f.reload();
                self.choose_patient(&pseudonym);
            }
            Err(e) => f.error = Some(format!("{e:#}")),
        }
    }

    /// Opens or closes the progress view of the chosen patient.
    pub fn set_progress_open(&mut self, open: bool) {
        if let Some(f) = self.folder.as_mut() {
            f.progress_open = open;
            if open {
                f.refresh_progress();
            }
        }
    }

    /// After a registration: an open progress view reads the new session too.
    pub(super) fn progress_changed(&mut self) {
        if let Some(f) = self.folder.as_mut().filter(|f| f.progress_open) {
            f.refresh_progress();
        }
    }

    /// The header's patient part: the chosen patient, "Change…" and "Progress".
    pub(super) fn patient_header_ui(&mut self, ui: &mut egui::Ui) {
        let running = self.is_running();
        let Some(f) = self.folder.as_mut() else { return };
        ui.add_enabled_ui(!running, |ui| {
            if ui.button("Change patient…").clicked() {
                f.reload();
                f.picking = true;
            }
        });
        let mut open = f.progress_open;
        if ui.add_enabled(f.chosen.is_some(), egui::Button::selectable(open, "Progress")).clicked() {
            open = !open;
            self.set_progress_open(open);
        }
    }

    /// The picker (a modal while no patient is chosen, or when asked for).
    pub(super) fn patient_picker_ui(&mut self, ctx: &egui::Context) {
        let Some(f) = self.folder.as_mut() else { return };
        if !f.picking {
            return;
        }
        let mut choose = None;
        let mut add = false;
        let mut cancel = false;
        let can_cancel = f.chosen.is_some();
        egui::Modal::new(egui::Id::unique("patient-picker")).show(ctx, |ui| {
            ui.set_width(520.0);
            ui.heading("Choose the patient");
            ui.label(RichText::new(format!("data folder {}", f.dir.display())).size(13.0));
            ui.horizontal(|ui| {
                let l = ui.label("search");
                ui.add(egui::TextEdit::singleline(&mut f.search).desired_width(300.0)).labelled_by(l.id);
            });
            let matching = f.matching();
            egui::ScrollArea::vertical().max_height(260.0).show(ui, |ui| {
                if matching.is_empty() {
                    ui.label(if f.patients.is_empty() {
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
                        format!(
                            " · {}",
                            p.notes.lines().next().unwrap_or_default().chars().take(40).collect::<String>()
                        )
                    };
                    let label = format!("{}{side}{notes}", crate::text::printable(&p.pseudonym));
                    let selected = f.chosen.as_deref() == Some(p.pseudonym.as_str());
                    if ui.add(egui::Button::selectable(selected, RichText::new(label).size(16.0))).clicked() {
                        choose = Some(p.pseudonym.clone());
                    }
                }
            });
            ui.separator();
            ui.label(RichText::new("Add a patient").strong());
            egui::Grid::new("new-patient").num_columns(2).show(ui, |ui| {
                let l = ui.label("pseudonym");
                ui.add(egui::TextEdit::singleline(&mut f.new_pseudonym).desired_width(220.0)).labelled_by(l.id);
                ui.end_row();
                ui.label("affected side");
                egui::ComboBox::new("new-side", "")
                    .selected_text(f.new_side.map_or("not known", AffectedSide::name))
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut f.new_side, None, "not known");
                        ui.selectable_value(&mut f.new_side, Some(AffectedSide::Left), "left");
                        ui.selectable_value(&mut f.new_side, Some(AffectedSide::Right), "right");
                    })
                    .response
                    .widget_info(|| egui::WidgetInfo::labeled(egui::accesskit::Role::ComboBox, true, "affected side"));
                ui.end_row();
                let l = ui.label("notes");
                ui.add(egui::TextEdit::multiline(&mut f.new_notes).desired_rows(2).desired_width(300.0))
                    .labelled_by(l.id);
                ui.end_row();
            });
            ui.label(
                RichText::new("A pseudonym only, never a name: Tonus cannot tell whether it is a real name.")
                    .size(13.0),
            );
            ui.horizontal(|ui| {
                if ui.button(RichText::new("Add patient").size(16.0)).clicked() {
                    add = true;
                }
                if can_cancel && ui.button(RichText::new("Cancel").size(16.0)).clicked() {
                    cancel = true;
                }
            });
            if let Some(e) = &f.error {
                ui.label(RichText::new(e).color(theme::STOP_RED).strong());
            }
        });
        if cancel {
            f.picking = false;
        }
        if add {
            self.add_patient();
        }
        if let Some(p) = choose {
            self.choose_patient(&p);
        }
    }

    /// The progress view: the chosen patient's sessions as trend plots and a summary per stage.
    pub(super) fn progress_ui(&mut self, ctx: &egui::Context) {
        let Some(f) = self.folder.as_mut() else { return };
        if !f.progress_open {
            return;
        }
        let mut open = true;
        let title = format!(
            "Progress — {}",
            f.chosen.as_deref().map_or_else(String::new, |p| crate::text::printable(p).into_owned())
        );
        egui::Window::new(title)
            .id(egui::Id::unique("progress-view"))
            .open(&mut open)
            .default_size([880.0, 720.0])
            .default_pos([360.0, 70.0])
            .show(ctx, |ui| match &f.progress {
                Some(p) => progress_view_ui(ui, p),
                None => {
                    ui.label(f.error.as_deref().unwrap_or("no progress read yet"));
                }
            });
        if !open {
            f.progress_open = false;
        }
    }
}

/// Colours per stage, by name (the order of [`control_core::Stage::ALL`]).
fn stage_colour(name: &str) -> Color32 {
    let i = control_core::Stage::ALL.iter().position(|s| s.name() == name).unwrap_or(0);
    [theme::CURSOR, theme::TARGET, theme::FORCE, theme::COMMANDED, theme::MECHANICAL, theme::DESIRED_FORCE, theme::LINK]
        [i % 7]
}

/// One patient's progress: the summary per stage, then three plots over the sessions.
fn progress_view_ui(ui: &mut egui::Ui, p: &ProgressJson) {
    let range = match (&p.first_session, &p.last_session) {
        (Some(a), Some(b)) => format!("{} sessions, {a} – {b} (UTC)", p.sessions.len()),
        _ => "no sessions yet".to_owned(),
    };
    ui.label(RichText::new(range).size(15.0));
    if let Some(side) = p.affected_side {
        ui.label(format!("affected side: {side}"));
    }
    egui::Grid::new("progress-trend").num_columns(5).striped(true).show(ui, |ui| {
        for h in ["stage", "sessions", "error, first to last", "beyond noise", "dead band, first to last"] {
            ui.label(RichText::new(h).strong());
        }
        ui.end_row();
        for (stage, t) in &p.trend {
            ui.label(RichText::new(stage).color(stage_colour(stage)).strong());
            ui.label(t.sessions.to_string());
            ui.label(format!("{:.2} to {:.2} mm", t.first_m * 1e3, t.last_m * 1e3));
            ui.label(match t.exceeds_noise {
                Some(true) => {
                    format!("yes (Δ {:+.2} mm, 2σ {:.2})", t.change_m * 1e3, 2e3 * t.noise_sd_m.unwrap_or(0.0))
                }
                Some(false) => {
                    format!("no (Δ {:+.2} mm within 2σ {:.2})", t.change_m * 1e3, 2e3 * t.noise_sd_m.unwrap_or(0.0))
                }
                None => "not known".to_owned(),
            });
            ui.label(match (t.dead_band_first_n, t.dead_band_last_n) {
                (Some(a), Some(b)) => format!("{a:.2} to {b:.2} N"),
                _ => "—".to_owned(),
            });
            ui.end_row();
        }
    });
    if p.sessions.is_empty() {
        return;
    }
    let stages: Vec<&String> = p.trend.keys().collect();
    // One legend for the three plots (over none of their data): each stage's colour and name.
    ui.horizontal(|ui| {
        ui.label("stages:");
        for stage in &stages {
            ui.label(RichText::new(format!("— {stage}")).color(stage_colour(stage)).strong());
        }
    });
    let height = ((ui.available_height() - 90.0) / 3.0).max(120.0);
    let series =
        |f: &dyn Fn(&crate::disk::registry::index::StageSummary) -> Option<f64>, stage: &str| -> Vec<[f64; 2]> {
            p.sessions
                .iter()
                .enumerate()
                .filter_map(|(i, s)| s.stages.get(stage).and_then(f).map(|v| [(i + 1) as f64, v]))
                .collect()
        };
    ui.label(RichText::new("mean |error along the movement| per session (mm), ± standard error").strong());
    Plot::new("progress-error").height(height).x_axis_label("session").allow_drag(false).allow_scroll(false).show(
        ui,
        |plot| {
            for stage in &stages {
                let c = stage_colour(stage);
                let pts = series(&|s| Some(s.mean_abs_error_movement_m * 1e3), stage);
                plot.line(Line::new(stage.as_str(), PlotPoints::from(pts.clone())).color(c).width(2.0));
                plot.points(Points::new(stage.as_str(), PlotPoints::from(pts)).color(c).radius(3.5));
                for (i, s) in p.sessions.iter().enumerate() {
                    let Some(st) = s.stages.get(stage.as_str()) else { continue };
                    let Some(sd) = st.movement.error_movement_m_sd else { continue };
                    let se = sd / (st.movement.movements.max(1) as f64).sqrt() * 1e3;
                    let (x, y) = ((i + 1) as f64, st.mean_abs_error_movement_m * 1e3);
                    plot.line(Line::new("", PlotPoints::from(vec![[x, y - se], [x, y + se]])).color(c).width(1.0));
                }
            }
        },
    );
    ui.label(RichText::new("smoothness: mean SPARC of the movements (closer to 0 is smoother)").strong());
    Plot::new("progress-sparc").height(height).x_axis_label("session").allow_drag(false).allow_scroll(false).show(
        ui,
        |plot| {
            for stage in &stages {
                let pts = series(&|s| s.movement.sparc_mean, stage);
                let c = stage_colour(stage);
                plot.line(Line::new(stage.as_str(), PlotPoints::from(pts.clone())).color(c).width(2.0));
                plot.points(Points::new(stage.as_str(), PlotPoints::from(pts)).color(c).radius(3.5));
            }
        },
    );
    ui.label(RichText::new("force dead band at the stage's end (N): the assistance, lower is more help").strong());
    Plot::new("progress-dead-band").height(height).x_axis_label("session").allow_drag(false).allow_scroll(false).show(
        ui,
        |plot| {
            for stage in &stages {
                let pts = series(&|s| s.dead_band_end_n, stage);
                if pts.is_empty() {
                    continue;
                }
                let c = stage_colour(stage);
                plot.line(Line::new(stage.as_str(), PlotPoints::from(pts.clone())).color(c).width(2.0));
                plot.points(Points::new(stage.as_str(), PlotPoints::from(pts)).color(c).radius(3.5));
            }
        },
    );
}
