//! The therapist window's layout: header, stage and parameter controls on the left, the
//! workspace in the middle, the emergency stop, live numbers and per-stage metrics on the
//! right, the plots and the status bar at the bottom, and the patient window. The header and
//! status bar are drawn in `header`, the plots in `plots`, the replay's timeline in `timeline`.

use super::app::{Notice, TherapistApp};
use super::labels::stage_title;
use super::patient_view::{PatientScene, PatientState, patient_ui};
use super::theme;
use super::workspace_view::{WorkspaceScene, workspace_ui};
use control_core::model::math::{Mat2, Vec2Ext};
use control_core::model::stage::Stage;
use control_core::runtime::Telemetry;
use egui::{Color32, Key, RichText};
use std::time::Instant;

impl TherapistApp {
    /// Draws the whole console (and runs [`TherapistApp::logic`] first).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let frame_start = Instant::now();
        self.logic();
        let (dt, dropped) = ui.ctx().input(|i| (f64::from(i.stable_dt.min(0.1)), i.raw.dropped_files.clone()));
        if let Some(path) = dropped.iter().map(|f| f.path().to_path_buf()).find(|p| !p.as_os_str().is_empty()) {
            self.open_replay(&path);
        }
        self.replay_logic(dt);
        self.keys(ui.ctx());
        egui::Panel::top("header").show(ui, |ui| self.header_ui(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        egui::Panel::bottom("plots").resizable(false).exact_size(250.0).show(ui, |ui| self.plots_ui(ui));
        if self.replay().is_some() {
            egui::Panel::bottom("timeline").show(ui, |ui| self.timeline_ui(ui));
        }
        egui::Panel::left("controls").resizable(false).exact_size(390.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.controls_ui(ui));
        });
        egui::Panel::right("side").resizable(false).exact_size(340.0).show(ui, |ui| {
            ui.set_max_width(318.0);
            egui::ScrollArea::vertical().show(ui, |ui| self.side_ui(ui));
        });
        egui::CentralPanel::default().show(ui, |ui| self.workspace_panel_ui(ui));
        self.progress_ui(ui.ctx());
        self.patient_picker_ui(ui.ctx());
        self.reset_modal(ui.ctx());
        if self.patient_window.open {
            self.patient_viewport(ui.ctx());
        }
        if self.is_running() || self.replay().is_some_and(|r| r.playing) {
            ui.ctx().request_repaint();
        }
        self.frame_times.record(frame_start.elapsed().as_secs_f64());
    }

    fn keys(&mut self, ctx: &egui::Context) {
        let typing = ctx.egui_wants_keyboard_input();
        let (escape, space, digits) = ctx.input(|i| {
            let d = [Key::Num1, Key::Num2, Key::Num3, Key::Num4, Key::Num5, Key::Num6].map(|k| i.key_pressed(k));
            (i.key_pressed(Key::Escape), i.key_pressed(Key::Space), d)
        });
        if escape || (space && !typing) {
            self.emergency_stop();
        }
        if !typing {
            for (pressed, stage) in digits.into_iter().zip(Stage::ALL) {
                if pressed {
                    self.select_stage(stage);
                }
            }
        }
    }

    fn controls_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Stage");
        // In a replay the selector shows the recorded stage.
        let shown = match (self.replay(), &self.last) {
            (Some(_), Some(t)) => t.sample.stage,
            _ => self.stage,
        };
        // Two to a row, so that the panel's controls fit the window; narrower than the panel
        // together, so its scroll bar never covers the buttons.
        for (row, pair) in Stage::ALL.chunks(2).enumerate() {
            ui.horizontal(|ui| {
                for (j, &stage) in pair.iter().enumerate() {
                    let label = format!("{}  {}", 2 * row + j + 1, stage_title(stage));
                    let button = egui::Button::selectable(shown == stage, RichText::new(label).size(17.0));
                    if ui.add_sized([168.0, 32.0], button).clicked() {
                        self.select_stage(stage);
                    }
                }
            });
        }
        // Always there, so nothing below jumps when a change starts or ends.
        let (blend, text) = match self.last {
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
            Some(t) if t.stage_blend < 1.0 => (t.stage_blend as f32, format!("ramping to {}", stage_title(self.stage))),
            Some(_) => (1.0, format!("in {}", stage_title(shown))),
            None => (0.0, "no session".to_owned()),
        };
        ui.add(egui::ProgressBar::new(blend).desired_width(340.0).text(text));
        ui.add_space(8.0);
        self.session_buttons_ui(ui);
        ui.add_space(8.0);
        self.plan_ui(ui);
        ui.add_space(8.0);
        super::params::parameters_ui(self, ui);
        self.open_ui(ui);
    }

    /// File → Open: the sessions in the sessions folder, or any path; files can also be dropped
    /// on the window.
    fn open_ui(&mut self, ui: &mut egui::Ui) {
        egui::CollapsingHeader::new(RichText::new("File: open a session").heading()).default_open(false).show(
            ui,
            |ui| {
                let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(&self.cfg.sessions_dir)
                    .map(|d| {
                        d.filter_map(Result::ok)
                            .map(|e| e.path())
                            .filter(|p| p.is_file() && crate::disk::recording::looks_like_mcap(p))
                            .collect()
                    })
                    .unwrap_or_default();
                files.sort();
                for f in files.iter().rev().take(12) {
                    let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    if ui.button(name).clicked() {
                        self.open_replay(f);
                    }
                }
                ui.horizontal(|ui| {
                    let l = ui.label("path");
                    ui.add(egui::TextEdit::singleline(&mut self.open_path).desired_width(220.0)).labelled_by(l.id);
                    if ui.button("Open").clicked() {
                        let p = std::path::PathBuf::from(self.open_path.trim());
                        self.open_replay(&p);
                    }
                });
                ui.label(RichText::new("or drop a session file on the window").size(13.0));
            },
        );
    }

    fn session_buttons_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Session");
        ui.horizontal(|ui| {
            let can_start = !self.is_running() && !self.is_latched() && self.replay().is_none();
            if ui.add_enabled(can_start, egui::Button::new(RichText::new("Start").size(18.0))).clicked() {
                self.start();
            }
            let paused = self.last.is_some_and(|t| t.paused);
            let pause_label = if paused { "Resume" } else { "Pause" };
            // Tripped, there is nothing to pause or resume: the reset comes first.
            let can_pause = self.is_running() && !self.is_latched();
            if ui.add_enabled(can_pause, egui::Button::new(RichText::new(pause_label).size(18.0))).clicked() {
                self.toggle_pause();
            }
            if ui.add_enabled(self.is_running(), egui::Button::new(RichText::new("Stop").size(18.0))).clicked() {
                self.stop();
            }
        });
        if self.is_latched() && !self.is_running() {
            ui.label(RichText::new("Start is locked until the safety trip is reset.").color(theme::STOP_RED));
        }
        match &self.notice {
            Some(Notice::Info(s)) => {
                ui.label(RichText::new(s).color(theme::OK_GREEN));
            }
            Some(Notice::Error(s)) => {
                ui.label(RichText::new(s).color(theme::STOP_RED).strong());
            }
            None => {}
        }
    }

    fn side_ui(&mut self, ui: &mut egui::Ui) {
        let estop = egui::Button::new(RichText::new("EMERGENCY STOP").size(26.0).strong().color(Color32::WHITE))
            .fill(theme::STOP_RED)
            .min_size(egui::vec2(320.0, 84.0));
        if ui.add(estop).clicked() {
            self.emergency_stop();
        }
        ui.label(RichText::new("Space or Esc").size(14.0));
        self.safety_ui(ui);
        ui.separator();
        self.live_numbers_ui(ui);
        ui.separator();
        super::metrics_view::metrics_ui(ui, &self.segments());
        ui.separator();
        super::metrics_view::movements_ui(ui, &self.segments(), &self.movement_metrics());
    }

    fn safety_ui(&mut self, ui: &mut egui::Ui) {
        if let Some(t) = self.latched {
            ui.label(
                RichText::new(format!("STOPPED: {}", t.cause().plain_words()))
                    .size(18.0)
                    .strong()
                    .color(theme::STOP_RED),
            );
            ui.label(t.detail());
        } else if self.estop_idle {
            ui.label(RichText::new("STOPPED: emergency stop pressed").size(18.0).strong().color(theme::STOP_RED));
        } else {
            ui.label(RichText::new("Safety OK").size(18.0).color(theme::OK_GREEN));
            if self.is_running() && self.last.is_some_and(|t| t.paused) {
                ui.label(
                    RichText::new("PAUSED: the target and the robot hold still (still recording)")
                        .size(18.0)
                        .strong()
                        .color(theme::TARGET),
                );
            }
        }
        if self.is_latched() && ui.button(RichText::new("Reset safety trip…").size(17.0)).clicked() {
            self.request_reset();
        }
    }

    fn live_numbers_ui(&self, ui: &mut egui::Ui) {
        let (err, fm, fc) = self.last.map_or((f64::NAN, f64::NAN, f64::NAN), |t| {
            let u = self.protocol.trajectory.movement_dir();
            let s = t.sample;
            ((s.tip_m - s.target_m).norm() * 1000.0, s.force_n.dot(&u), s.force_n.dot(&u.perp_ccw()))
        });
        // Rounded first, so that a small negative value does not show as "-0.0".
        let fmt = |v: f64, digits: usize| {
            let scale = 10_f64.powi(i32::try_from(digits).unwrap_or(6));
            let v = (v * scale).round() / scale + 0.0;
            if v.is_finite() { format!("{v:.digits$}") } else { "--".into() }
        };
        theme::big_value(ui, "tracking error", &fmt(err, 1), "mm");
        theme::big_value(ui, "force, movement", &fmt(fm, 1), "N");
        theme::big_value(ui, "force, cross", &fmt(fc, 1), "N");
    }

    fn workspace_panel_ui(&self, ui: &mut egui::Ui) {
        let rect = ui.available_rect_before_wrap();
        let scene = match &self.last {
            Some(t) => WorkspaceScene {
                joints: t.sample.joints,
                target_m: t.sample.target_m,
                tip_m: t.sample.tip_m,
                trail_m: self.trail.iter().copied().collect(),
                // Tripped, the muscles are vented: no stiffness to show.
                commanded_n_per_m: if t.trip.is_some() { Mat2::zeros() } else { t.control_stiffness_n_per_m },
                mech_n_per_m: if t.trip.is_some() { 0.0 } else { t.mech_stiffness_n_per_m },
                force_n: t.sample.force_n,
                force_training: (t.sample.stage == control_core::Stage::ForceTraining)
                    .then_some((t.sample.desired_force_n, self.protocol.force_training.path)),
                patient_stiffness: self.patient_stiffness(),
                live: true,
            },
            None => WorkspaceScene { patient_stiffness: self.patient_stiffness(), ..WorkspaceScene::default() },
        };
        workspace_ui(ui, rect, &self.cfg.robot, &self.protocol.trajectory, &scene);
        ui.allocate_rect(rect, egui::Sense::hover());
    }

    /// The patient's stiffness to draw: in a replay the last assessment recorded up to the
    /// playback time, else the latest one made in this console.
    fn patient_stiffness(&self) -> Option<(control_core::Vec2, Mat2)> {
        if let Some(r) = self.replay() {
            return r.session.events.iter().filter(|e| e.t_secs <= r.t_secs + 1e-9).rev().find_map(|e| match e.kind {
                control_core::session::EventKind::Assessment { posture_m, stiffness_n_per_m: k, .. } => Some((
                    control_core::Vec2::new(posture_m[0], posture_m[1]),
                    Mat2::new(k[0][0], k[0][1], k[1][0], k[1][1]),
                )),
                _ => None,
            });
        }
        self.assessment.as_ref().map(|a| (a.posture_m, a.fit.stiffness_n_per_m))
    }

    fn reset_modal(&mut self, ctx: &egui::Context) {
        if !self.confirm_reset {
            return;
        }
        let r = egui::Modal::new(egui::Id::unique("confirm-reset")).show(ctx, |ui| {
            ui.heading("Reset the safety trip?");
            ui.label("Check that the patient is safe and the cause is dealt with.");
            ui.horizontal(|ui| {
                if ui.button(RichText::new("Confirm reset").size(17.0)).clicked() {
                    self.confirm_reset();
                }
                if ui.button(RichText::new("Cancel").size(17.0)).clicked() {
                    self.confirm_reset = false;
                }
            });
        });
        if r.should_close() {
            self.confirm_reset = false;
        }
    }

    fn patient_viewport(&mut self, ctx: &egui::Context) {
        let scene = self.patient_scene();
        // Full screen is set both ways: unticking it must leave full screen.
        let mut builder = egui::ViewportBuilder::default()
            .with_title("Tonus — patient")
            .with_inner_size([960.0, 720.0])
            .with_fullscreen(self.patient_window.fullscreen);
        if self.patient_window.fullscreen {
            builder = builder.with_monitor(self.patient_window.monitor);
        }
        let (closed, stop) =
            ctx.show_viewport_immediate(egui::ViewportId::from_hash_of("tonus-patient"), builder, |ui, class| {
                egui::CentralPanel::no_frame().show(ui, |ui| {
                    ui.label(RichText::new("patient view").size(1.0).color(Color32::TRANSPARENT));
                    patient_ui(ui, &scene);
                });
                // The emergency stop keys work with the patient window focused too (it has no
                // text fields, so Space always counts). Embedded in the console's own window (a
                // backend without viewports) the console's keys already saw them.
                let own_window = class != egui::ViewportClass::EmbeddedWindow;
                let stop = own_window && ui.input(|i| i.key_pressed(Key::Escape) || i.key_pressed(Key::Space));
                (ui.input(|i| i.viewport().close_requested()), stop)
            });
        if stop {
            self.emergency_stop();
        }
        if closed {
            self.patient_window.open = false;
        }
    }

    /// What the patient window shows now.
    #[must_use]
    pub fn patient_scene(&self) -> PatientScene {
        let tr = &self.protocol.trajectory;
        let state = match (self.live(), &self.last) {
            (Some(_), Some(t)) if t.paused => PatientState::Paused,
            (Some(_), Some(t)) if t.trip.is_none() => PatientState::Running,
            _ => PatientState::Stopped,
        };
        let (target, hand, force) = self.last.map_or((tr.centre_m, tr.centre_m, control_core::Vec2::zeros()), |t| {
            (t.sample.target_m, t.sample.tip_m, t.sample.force_n)
        });
        PatientScene {
            target_m: target,
            hand_m: hand,
            force_n: force,
            centre_m: tr.centre_m,
            half_span_m: tr.amplitude_m + 0.03,
            show_force: self.patient_window.force_feedback,
            state,
        }
    }
}

impl eframe::App for TherapistApp {
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        // SIGINT, SIGTERM or SIGHUP: the session ends and is saved as for a stop, then the
        // window closes.
        if crate::signals::interrupted() {
            self.finish(crate::live::StopReason::Interrupted);
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        TherapistApp::logic(self);
        // Keep draining telemetry and sending heartbeats while the window is hidden or
        // minimised (eframe then calls only this): a session must not trip `heartbeat_lost`
        // because the therapist switched windows.
        if self.is_running() {
            ctx.request_repaint_after(std::time::Duration::from_millis(20));
        }
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        TherapistApp::ui(self, ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.shutdown();
    }
}
