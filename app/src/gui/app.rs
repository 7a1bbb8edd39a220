//! The console: its views, each owning its state and drawing itself, and the session they
//! act on. Each frame the views draw from the session and return what the therapist asked for
//! as [`Action`]s; [`TherapistApp::apply`] is the one place that applies them to the session.

use super::action::{Action, Edit, PatientAction, PlanAction, ReplayAction};
use super::assess_view::AssessmentView;
use super::config::GuiConfig;
use super::controls::SessionControls;
use super::notice::{Notice, Outcome};
use super::params::ParamsView;
use super::patient_window::PatientWindow;
use super::patients::PatientPicker;
use super::plots::PlotsView;
use super::replay::Replay;
use super::session::{AssessmentResult, FolderView, PlanChoice, Session};
use super::timeline::ReplayView;
use super::{header, live_view, metrics_view, plan_run, progress, stage_view, timeline};
use crate::live::{Ended, StopReason};
use control_core::config::Protocol;
use control_core::model::stage::Stage;
use control_core::runtime::{LoopStats, Telemetry};
use control_core::session::metrics::SegmentMetrics;
use control_core::session::movement::MovementMetrics;
use control_core::session::plan::{PlanPosition, PlanState};
use egui::RichText;
use std::time::Instant;

/// The console.
pub struct TherapistApp {
    /// What the views show and the actions change.
    session: Session,
    /// Start, pause, stop, the emergency stop and its reset, notes.
    controls: SessionControls,
    /// The stage and parameter controls.
    params: ParamsView,
    /// The next impedance assessment and the latest result.
    assessment: AssessmentView,
    /// The data folder's patient picker.
    picker: PatientPicker,
    /// File → Open.
    replay: ReplayView,
    /// The plots under the workspace.
    plots: PlotsView,
    /// The patient window and its settings.
    patient_window: PatientWindow,
    /// CPU time of each frame.
    frame_times: LoopStats,
    /// The actions of the view drawn last, applied after it (kept to reuse its room).
    actions: Vec<Action>,
}

impl TherapistApp {
    /// A console, idle, with `cfg`.
    #[must_use]
    pub fn new(cfg: GuiConfig) -> Self {
        let centre_m = cfg.protocol.trajectory.centre_m;
        let session = Session::new(cfg);
        Self {
            controls: SessionControls::default(),
            params: ParamsView::default(),
            assessment: AssessmentView::new(centre_m),
            picker: PatientPicker::new(session.folder()),
            replay: ReplayView::default(),
            plots: PlotsView::default(),
            patient_window: PatientWindow::default(),
            frame_times: LoopStats::default(),
            actions: Vec::new(),
            session,
        }
    }

    /// Applies what the therapist asked for: the one place actions reach the session. A
    /// refusal is shown as an error notice.
    pub fn apply(&mut self, action: Action) {
        let s = &mut self.session;
        let outcome = match action {
            Action::Start => {
                let r = s.start();
                if r.is_err() && s.needs_patient() {
                    self.picker.open();
                }
                r
            }
            Action::TogglePause => {
                s.toggle_pause();
                Ok(())
            }
            Action::Stop => {
                s.finish(StopReason::Therapist);
                Ok(())
            }
            Action::SelectStage(stage) => {
                s.select_stage(stage);
                Ok(())
            }
            Action::EmergencyStop => {
                s.emergency_stop();
                Ok(())
            }
            Action::ConfirmReset => {
                self.controls.reset_done();
                s.confirm_reset();
                Ok(())
            }
            Action::AddNote(text) => s.add_note(&text),
            Action::ShowPatientWindow(open) => {
                self.patient_window.set_open(open);
                Ok(())
            }
            Action::Assess(req) => s.assess(req),
            Action::Replay(a) => s.replay_action(a),
            Action::Plan(a) => s.plan_action(a),
            Action::Patient(a) => self.patient_action(a),
            Action::Edit(e) => s.edit(e),
            Action::Refused(r) => Err(r),
        };
        if let Err(r) = outcome {
            self.session.report(r);
        }
    }

    /// A data folder's action; the picker closes when a patient is chosen.
    fn patient_action(&mut self, a: PatientAction) -> Outcome {
        match a {
            PatientAction::Change => {
                self.session.reload_patients();
                self.picker.open();
            }
            PatientAction::Choose(p) => {
                if self.session.choose_patient(&p)? {
                    self.picker.close();
                }
            }
            PatientAction::Add(new) => {
                if let Some(p) = self.session.add_patient(&new) {
                    self.picker.clear_new();
                    if self.session.choose_patient(&p)? {
                        self.picker.close();
                    }
                }
            }
            PatientAction::ShowProgress(open) => self.session.set_progress_open(open),
        }
        Ok(())
    }

    /// Applies the actions the views returned.
    fn flush(&mut self) {
        let mut actions = std::mem::take(&mut self.actions);
        for a in actions.drain(..) {
            self.apply(a);
        }
        self.actions = actions;
    }

    /// Draws the whole console (and runs [`TherapistApp::logic`] first): the header, the
    /// status bar, the plots (and a replay's timeline), the controls on the left, the safety and
    /// metrics on the right, the workspace in the middle, then the windows over them.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let frame_start = Instant::now();
        self.logic();
        let (dt, dropped) = ui.ctx().input(|i| (f64::from(i.stable_dt.min(0.1)), i.raw.dropped_files.clone()));
        if let Some(path) = dropped.iter().map(|f| f.path().to_path_buf()).find(|p| !p.as_os_str().is_empty()) {
            self.apply(Action::Replay(ReplayAction::Open(path)));
        }
        self.session.replay_logic(dt);
        stage_view::keys(ui.ctx(), &mut self.actions);
        self.flush();
        let (s, out, open) = (&self.session, &mut self.actions, self.patient_window.is_open());
        egui::Panel::top("header").show(ui, |ui| header::header_ui(ui, s, open, out));
        egui::Panel::bottom("status").show(ui, |ui| header::status_ui(ui, s));
        self.flush();
        let (s, plots) = (&self.session, &mut self.plots);
        egui::Panel::bottom("plots").resizable(false).exact_size(250.0).show(ui, |ui| plots.ui(ui, s));
        if self.session.replay().is_some() {
            let (s, out) = (&self.session, &mut self.actions);
            egui::Panel::bottom("timeline").show(ui, |ui| timeline::timeline_ui(ui, s, out));
            self.flush();
        }
        egui::Panel::left("controls").resizable(false).exact_size(390.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.controls_ui(ui));
        });
        self.flush();
        let (s, out, controls) = (&self.session, &mut self.actions, &mut self.controls);
        egui::Panel::right("side").resizable(false).exact_size(340.0).show(ui, |ui| {
            ui.set_max_width(318.0);
            egui::ScrollArea::vertical().show(ui, |ui| side_ui(ui, s, controls, out));
        });
        self.flush();
        egui::CentralPanel::default().show(ui, |ui| live_view::workspace_panel_ui(ui, &self.session));
        self.windows_ui(ui.ctx());
        if self.is_running() || self.replay().is_some_and(|r| r.playing) {
            ui.ctx().request_repaint();
        }
        self.frame_times.record(frame_start.elapsed().as_secs_f64());
    }

    /// The left panel: stage, session, plan, parameters, assessment, patient window, notes, and
    /// File → Open.
    fn controls_ui(&mut self, ui: &mut egui::Ui) {
        let (s, out) = (&self.session, &mut self.actions);
        stage_view::stage_ui(ui, s, out);
        ui.add_space(8.0);
        SessionControls::ui(ui, s, out);
        ui.add_space(8.0);
        plan_run::plan_ui(ui, s, out);
        ui.add_space(8.0);
        ParamsView::ui(ui, s, out);
        let section = |title: &str| egui::CollapsingHeader::new(RichText::new(title).heading()).default_open(false);
        section("Impedance assessment").show(ui, |ui| self.assessment.ui(ui, s, out));
        self.params.damping_ui(ui, s, out);
        section("Patient window").show(ui, |ui| self.patient_window.settings_ui(ui));
        section("Note").show(ui, |ui| self.controls.notes_ui(ui, s, out));
        self.replay.open_ui(ui, s, out);
    }

    /// The windows over the panels: progress, the patient picker, the reset's confirmation, the
    /// patient window.
    fn windows_ui(&mut self, ctx: &egui::Context) {
        let (s, out) = (&self.session, &mut self.actions);
        progress::progress_ui(ctx, s, out);
        self.picker.ui(ctx, s, out);
        self.controls.reset_modal(ctx, out);
        self.patient_window.viewport(ctx, s, out);
        self.flush();
    }

    /// Per-frame work that does not draw: receive telemetry and events, send the heartbeat,
    /// notice a session that ended by itself. Called every frame (and by eframe while hidden).
    pub fn logic(&mut self) {
        self.session.logic();
    }
}

/// The right panel: the emergency stop and safety, the live numbers, the metrics.
fn side_ui(ui: &mut egui::Ui, s: &Session, controls: &mut SessionControls, out: &mut Vec<Action>) {
    controls.safety_ui(ui, s, out);
    ui.separator();
    live_view::live_numbers_ui(ui, s);
    ui.separator();
    metrics_view::metrics_ui(ui, &s.segments());
    ui.separator();
    metrics_view::movements_ui(ui, &s.segments(), &s.movement_metrics());
}

/// What the tests, the benchmark and the window call: reads of the session, and thin forwards
/// that build an action and apply it.
impl TherapistApp {
    /// True while a session runs.
    #[must_use]
    pub const fn is_running(&self) -> bool {
        self.session.is_running()
    }

    /// The latest impedance assessment made in this console.
    #[must_use]
    pub const fn assessment(&self) -> Option<&AssessmentResult> {
        self.session.assessment()
    }

    /// The replay, if one is open.
    #[must_use]
    pub fn replay(&self) -> Option<&Replay> {
        self.session.replay()
    }

    /// The stage selected (the one in force, or the one the next session starts in).
    #[must_use]
    pub const fn stage(&self) -> Stage {
        self.session.stage()
    }

    /// The newest telemetry from the control thread.
    #[must_use]
    pub const fn telemetry(&self) -> Option<&Telemetry> {
        self.session.telemetry()
    }

    /// True while an emergency stop or trip is latched (start refused).
    #[must_use]
    pub const fn is_latched(&self) -> bool {
        self.session.is_latched()
    }

    /// Whether the patient window is open.
    #[must_use]
    pub const fn patient_window_open(&self) -> bool {
        self.patient_window.is_open()
    }

    /// The last message shown to the therapist.
    #[must_use]
    pub const fn notice(&self) -> Option<&Notice> {
        self.session.notice()
    }

    /// How the last session ended.
    #[must_use]
    pub const fn ended(&self) -> Option<&Ended> {
        self.session.ended()
    }

    /// The protocol as edited.
    #[must_use]
    pub const fn protocol(&self) -> &Protocol {
        self.session.protocol()
    }

    /// Telemetry lag statistics (control tick → frame).
    #[must_use]
    pub const fn lag_stats(&self) -> &LoopStats {
        self.session.lag_stats()
    }

    /// CPU time per frame so far.
    #[must_use]
    pub const fn frame_stats(&self) -> &LoopStats {
        &self.frame_times
    }

    /// Per-stage metrics of this session so far.
    #[must_use]
    pub fn segments(&self) -> Vec<SegmentMetrics> {
        self.session.segments()
    }

    /// The clinical metrics of the whole movements so far (in a replay, up to its position).
    #[must_use]
    pub fn movement_metrics(&self) -> Vec<MovementMetrics> {
        self.session.movement_metrics()
    }

    /// The data folder's view (with `--data`).
    #[must_use]
    pub const fn folder(&self) -> Option<&FolderView> {
        self.session.folder()
    }

    /// The plans offered (`--plan`'s, then the shipped one, then the data folder's).
    #[must_use]
    pub fn plans(&self) -> &[PlanChoice] {
        self.session.plans()
    }

    /// The plan chosen for the next session.
    #[must_use]
    pub fn chosen_plan(&self) -> Option<&PlanChoice> {
        self.session.chosen_plan()
    }

    /// Where the running plan stands.
    #[must_use]
    pub fn plan_position(&self) -> Option<PlanPosition> {
        self.session.plan_position()
    }

    /// Whether the plan of this session still drives it (`None`: no plan).
    #[must_use]
    pub fn plan_state(&self) -> Option<PlanState> {
        self.session.plan_state()
    }

    /// Sets the rolling window of the plots, s.
    pub const fn set_window_secs(&mut self, secs: f64) {
        self.plots.set_window_secs(secs);
    }

    /// Sets the session duration, s (for the next session).
    pub fn set_duration_secs(&mut self, secs: f64) {
        self.apply(Action::Edit(Edit::DurationSecs(secs)));
    }

    /// Sets the rounds of the eight pulses of the next assessment (1–50).
    pub fn set_assess_rounds(&mut self, rounds: u32) {
        self.assessment.set_rounds(rounds);
    }

    /// Shows recorded samples as if they had just arrived (a benchmark, a snapshot, a replay).
    pub fn show_samples(&mut self, samples: &[control_core::session::Sample], control_stiffness: control_core::Mat2) {
        self.session.show_samples(samples, control_stiffness);
    }

    /// Runs an impedance assessment with the settings of the assessment section.
    pub fn assess(&mut self) {
        self.apply(Action::Assess(self.assessment.request()));
    }

    /// Starts a session.
    pub fn start(&mut self) {
        self.apply(Action::Start);
    }

    /// Pauses or resumes the running session.
    pub fn toggle_pause(&mut self) {
        self.apply(Action::TogglePause);
    }

    /// Stops the running session and saves it.
    pub fn stop(&mut self) {
        self.apply(Action::Stop);
    }

    /// Selects a stage: at once (bumpless) in a running session, or for the next one.
    pub fn select_stage(&mut self, stage: Stage) {
        self.apply(Action::SelectStage(stage));
    }

    /// Opens a saved session for replay (refused while a live session runs).
    pub fn open_replay(&mut self, path: &std::path::Path) {
        self.apply(Action::Replay(ReplayAction::Open(path.to_owned())));
    }

    /// Plays or pauses the replay.
    pub fn toggle_replay(&mut self) {
        self.apply(Action::Replay(ReplayAction::TogglePlay));
    }

    /// Sets the replay speed (0.25–8).
    pub fn set_replay_speed(&mut self, speed: f64) {
        self.apply(Action::Replay(ReplayAction::Speed(speed)));
    }

    /// Moves the replay to `t_secs`; the views show the data up to there.
    pub fn seek(&mut self, t_secs: f64) {
        self.apply(Action::Replay(ReplayAction::Seek(t_secs)));
    }

    /// Chooses plan `i` of [`Self::plans`] for the next session, or none (stages by hand).
    pub fn choose_plan(&mut self, i: Option<usize>) {
        self.apply(Action::Plan(PlanAction::Choose(i)));
    }

    /// Stops any running session (window closing).
    pub fn shutdown(&mut self) {
        self.session.shutdown(StopReason::ConsoleClosed);
    }
}

impl eframe::App for TherapistApp {
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        // SIGINT, SIGTERM or SIGHUP: the session ends and is saved as for a stop, then the
        // window closes.
        if crate::signals::interrupted() {
            self.session.shutdown(StopReason::Interrupted);
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        Self::logic(self);
        // Keep draining telemetry and sending heartbeats while the window is hidden or
        // minimised (eframe then calls only this): a session must not trip `heartbeat_lost`
        // because the therapist switched windows.
        if self.is_running() {
            ctx.request_repaint_after(std::time::Duration::from_millis(20));
        }
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        Self::ui(self, ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.shutdown();
    }
}
