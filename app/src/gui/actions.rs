//! The console's actions on a live session: start, pause, stop, stage, emergency stop and its
//! confirmed reset, parameter edits and notes. Each is a method of [`TherapistApp`] that the
//! panels (and the tests) call.

use super::app::{Mode, Notice, TherapistApp};
use crate::disk::dates::session_path;
use crate::live::{Driver, LiveSession, LiveStart, StopReason};
use control_core::model::stage::Stage;
use control_core::runtime::{LoopStats, RuntimeCommand};
use std::path::{Path, PathBuf};
use std::time::Duration;

impl TherapistApp {
    /// Runs an impedance assessment (seed 002) at the chosen posture on the simulator: the
    /// robot holds the posture, perturbs the virtual patient's arm in eight directions, and
    /// the estimate is recorded as a session in the sessions folder. The simulator runs it at
    /// once (25 s of simulated time); over the device link it is not built yet. Refused while a
    /// session runs or a trip is latched.
    pub fn assess(&mut self) {
        use control_core::procedures::assess::{AssessSetup, assess_on_simulator};
        if self.is_running() || self.is_latched() {
            self.notice =
                Some(Notice::Error("Assessment refused: stop the session (and reset any trip) first.".into()));
            return;
        }
        if self.folder.as_ref().is_some_and(|f| f.chosen().is_none()) {
            self.notice = Some(Notice::Error("Assessment refused: choose the patient first.".into()));
            return;
        }
        let plan = control_core::model::impedance::perturbation::PerturbationPlan {
            rounds: self.assess_rounds,
            ..control_core::model::impedance::perturbation::PerturbationPlan::standard()
        };
        if self.cfg.device != crate::live::DeviceChoice::Simulator {
            self.assess_over_the_link(plan);
            return;
        }
        let setup = match control_core::config::PatientConfig::builtin(&self.patient) {
            Ok(patient) => AssessSetup {
                robot: self.cfg.robot.clone(),
                protocol: self.protocol.clone(),
                patient,
                posture_m: self.assess_posture_m,
                plan,
                seed: self.cfg.seed,
                patient_pseudonym: self.cfg.pseudonym.clone(),
            },
            Err(e) => {
                self.notice = Some(Notice::Error(format!("Assessment refused: {e}")));
                return;
            }
        };
        let out = match self.new_session_path() {
            Ok(p) => p,
            Err(e) => {
                self.notice = Some(Notice::Error(format!("Cannot start: {e}")));
                return;
            }
        };
        let result = assess_on_simulator(&setup).map_err(anyhow::Error::from).and_then(|a| {
            let mut file = crate::disk::files::SessionFile::create(&out, &a.session.header)?;
            for sample in &a.session.samples {
                file.push(sample)?;
            }
            file.finish(&a.session.events, 0)?;
            Ok(a)
        });
        match result {
            Ok(a) => {
                self.notice = Some(Notice::Info(format!("Impedance assessment recorded to {}", out.display())));
                self.register(&out);
                self.assessment = Some(super::app::AssessmentResult {
                    posture_m: setup.posture_m,
                    fit: a.fit,
                    truth: a.truth,
                    file: out,
                });
            }
            Err(e) => {
                self.drop_unused(&out);
                self.notice = Some(Notice::Error(format!("Assessment failed: {e:#}")));
            }
        }
    }

    /// A new session file: in the data folder, claimed so that no other console records into
    /// the same name; else in the sessions folder, named by the time.
    fn new_session_path(&self) -> Result<PathBuf, String> {
        if self.cfg.data_dir.is_some() {
            crate::disk::registry::claim_session_path(&self.cfg.sessions_dir, &self.cfg.pseudonym)
                .map_err(|e| format!("{e:#}"))
        } else {
            Ok(session_path(&self.cfg.sessions_dir, &self.cfg.pseudonym))
        }
    }

    /// Removes a claimed session file that nothing was recorded into (a start that failed).
    fn drop_unused(&self, out: &Path) {
        if self.cfg.data_dir.is_some() && std::fs::metadata(out).is_ok_and(|m| m.len() == 0) {
            let _ = std::fs::remove_file(out);
        }
    }

    /// Registers the closed session file `out` in the data folder (nothing without one), on a
    /// thread of its own: the index may be waiting for another console's write, and the console
    /// never waits. The outcome comes back to [`Self::poll_registrations`].
    pub(super) fn register(&mut self, out: &Path) {
        let Some(dir) = self.cfg.data_dir.clone() else { return };
        let (tx, file) = (self.registered.0.clone(), out.to_path_buf());
        let work = move || {
            let r = crate::disk::registry::DataFolder::open(&dir)
                .and_then(|mut f| f.register(&file))
                .map(|e| e.file)
                .map_err(|e| format!("{e:#}"));
            let _ = tx.try_send((file, r));
        };
        if let Err(e) = std::thread::Builder::new().name("tonus-registry".into()).spawn(work) {
            self.notice = Some(Notice::Error(format!(
                "{} is saved but not registered ({e}); `tonus registry rebuild` registers it",
                out.display()
            )));
        }
    }

    /// Says how the registrations started by [`Self::register`] went.
    pub(super) fn poll_registrations(&mut self) {
        while let Ok((file, r)) = self.registered.1.try_recv() {
            self.notice = Some(match r {
                Ok(name) => {
                    self.progress_changed();
                    Notice::Info(format!("Saved and registered as {name}"))
                }
                Err(why) => Notice::Error(format!(
                    "{} is saved but not registered: {why}; `tonus registry rebuild` registers it",
                    file.display()
                )),
            });
        }
    }

    /// Starts a session (refused while a trip is latched or one already runs).
    /// The assessment on the robot over the device link: the passive stage at the posture as a
    /// live session, the pulses sent to the loop as it starts; it ends by itself after the
    /// pulses, and [`TherapistApp::finish`] fits it and writes the assessment into the file.
    fn assess_over_the_link(&mut self, plan: control_core::model::impedance::perturbation::PerturbationPlan) {
        use control_core::procedures::assess::{AssessSetup, session_setup};
        let setup = session_setup(&AssessSetup {
            robot: self.cfg.robot.clone(),
            protocol: self.protocol.clone(),
            patient: control_core::config::PatientConfig::builtin("healthy").unwrap_or_else(|_| unreachable!()),
            posture_m: self.assess_posture_m,
            plan,
            seed: self.cfg.seed,
            patient_pseudonym: self.cfg.pseudonym.clone(),
        });
        let out = match self.new_session_path() {
            Ok(p) => p,
            Err(e) => {
                self.notice = Some(Notice::Error(format!("Cannot start: {e}")));
                return;
            }
        };
        let how = LiveStart { device: &self.cfg.device, out: &out, driver: Driver::Console, device_name: None };
        let checked = control_core::session::runner::check_path(
            &setup.robot,
            &setup.protocol.trajectory,
            setup.protocol.mech_stiffness_n_per_m,
        )
        .map_err(anyhow::Error::from)
        .and_then(|()| LiveSession::start(&setup, &how));
        match checked {
            Ok(live) => {
                live.send(RuntimeCommand::SetPerturbation(Some(plan)));
                let dir = self.protocol.trajectory.movement_dir();
                self.clear_views(dir, 1.0 / self.cfg.robot.rate_hz);
                self.last = None;
                self.ended = None;
                self.pending_assessment = Some((plan, self.assess_posture_m));
                // An assessment runs no therapy plan (the last session's is done with).
                self.plan_run = None;
                self.notice = Some(Notice::Info(format!(
                    "Assessing over the device link ({:.0} s): the patient holds still. Recording to {}",
                    plan.end_secs(),
                    out.display()
                )));
                self.mode = Mode::Live(Box::new(live));
            }
            Err(e) => {
                self.drop_unused(&out);
                self.notice = Some(Notice::Error(format!("Assessment refused: {e:#}")));
            }
        }
    }

    /// Fits a finished assessment over the link and writes the assessment into its recording
    /// (a copy written whole, then renamed over it); the recording is kept as it was when the
    /// fit fails.
    fn complete_assessment(
        &mut self,
        out: &std::path::Path,
        (plan, posture_m): (control_core::model::impedance::perturbation::PerturbationPlan, control_core::Vec2),
    ) {
        let result = crate::disk::files::load_session(out).and_then(|mut recorded| {
            let fit = control_core::procedures::assess::add_assessment(&mut recorded, &plan, posture_m)
                .map_err(|e| anyhow::anyhow!("no estimate: {e}"))?;
            // The console's own recording: in its data folder, or an output of the user's.
            let place = if crate::disk::output::data_folder_of(out).is_some() {
                crate::disk::output::Place::DataFolder
            } else {
                crate::disk::output::Place::Output
            };
            crate::disk::files::write_session_whole(out, &recorded, place)?;
            Ok(fit)
        });
        match result {
            Ok(fit) => {
                self.notice = Some(Notice::Info(format!("Impedance assessment recorded to {}", out.display())));
                self.assessment =
                    Some(super::app::AssessmentResult { posture_m, fit, truth: None, file: out.to_path_buf() });
            }
            Err(e) => {
                self.notice = Some(Notice::Error(format!(
                    "Assessment failed: {e:#}; the recording is kept at {}",
                    out.display()
                )));
            }
        }
    }

    pub fn start(&mut self) {
        if self.is_running() {
            return;
        }
        if self.replay().is_some() {
            self.close_replay();
        }
        if self.is_latched() {
            self.notice = Some(Notice::Error("Start refused: reset the safety trip first.".into()));
            return;
        }
        if self.folder.as_ref().is_some_and(|f| f.chosen().is_none()) {
            self.notice = Some(Notice::Error("Start refused: choose the patient first.".into()));
            if let Some(f) = self.folder.as_mut() {
                f.picking = true;
            }
            return;
        }
        let driver = match self.plan_for_start() {
            Ok(d) => d,
            Err(why) => {
                self.notice = Some(Notice::Error(format!("Cannot start: {why}")));
                return;
            }
        };
        let out = match self.new_session_path() {
            Ok(p) => p,
            Err(e) => {
                self.notice = Some(Notice::Error(format!("Cannot start: {e}")));
                return;
            }
        };
        let how = LiveStart { device: &self.cfg.device, out: &out, driver: Driver::Console, device_name: None };
        let setup = self.setup().map(|mut s| {
            if let Some(d) = &driver {
                // The session starts in the first block's stage; the plan ends it.
                s.stage = d.plan().blocks[0].stage;
                s.duration_secs = Self::plan_session_secs(d.plan());
            }
            s
        });
        match setup.and_then(|s| LiveSession::start(&s, &how)) {
            Ok(live) => {
                if let Some(d) = &driver {
                    self.stage = d.plan().blocks[0].stage;
                }
                self.plan_run = driver.map(super::plan_run::PlanRun::new);
                let dir = self.protocol.trajectory.movement_dir();
                self.clear_views(dir, 1.0 / self.cfg.robot.rate_hz);
                self.last = None;
                self.lag = LoopStats::default();
                self.lateness = LoopStats::default();
                self.ended = None;
                self.notice = Some(Notice::Info(format!("Recording to {}", out.display())));
                self.mode = Mode::Live(Box::new(live));
            }
            Err(e) => {
                self.drop_unused(&out);
                self.notice = Some(Notice::Error(format!("Cannot start: {e:#}")));
            }
        }
    }

    /// Pauses or resumes the running session.
    pub fn toggle_pause(&mut self) {
        if self.is_latched() {
            return;
        }
        let paused = self.last.is_some_and(|t| t.paused);
        if let Some(live) = self.live() {
            live.send(if paused { RuntimeCommand::Resume } else { RuntimeCommand::Pause });
        }
    }

    /// Stops the running session and saves it.
    pub fn stop(&mut self) {
        self.finish(StopReason::Therapist);
    }

    /// Ends the running session (if any) and saves it; the console is idle after.
    pub(super) fn finish(&mut self, reason: StopReason) {
        let Some(mut live) = self.take_live() else { return };
        if reason != StopReason::DurationReached && self.pending_assessment.take().is_some() {
            // Stopped before the pulses ended: no assessment, the recording is kept.
            self.notice = Some(Notice::Info("Assessment stopped early: no estimate; the recording is kept.".into()));
        }
        // The last messages before the loop ended.
        let (traces, metrics, movements) = (&mut self.traces, &mut self.metrics, &mut self.movements);
        let _ = live.drain(Duration::from_millis(50), |t| {
            traces.push(&t.sample);
            metrics.push(&t.sample);
            movements.push(&t.sample);
        });
        match live.stop(reason) {
            Ok(ended) if ended.recording_error.is_some() => {
                self.notice = Some(Notice::Error(format!(
                    "Recording failed, so the session was stopped at once (the robot is in its safe state): {}",
                    ended.recording_error.as_deref().unwrap_or_default()
                )));
                if let Some(t) = ended.report.trip {
                    self.latched = Some(t);
                }
                // What the file kept is registered too.
                self.register(&ended.out.clone());
                self.ended = Some(ended);
            }
            Ok(ended) => {
                self.notice = Some(Notice::Info(format!(
                    "Saved {} ({} samples, {})",
                    ended.out.display(),
                    ended.samples,
                    reason
                )));
                let pending = self.pending_assessment.take();
                if let Some(t) = ended.report.trip {
                    self.latched = Some(t);
                } else if let Some(p) = pending.filter(|_| reason == StopReason::DurationReached) {
                    let out = ended.out.clone();
                    self.complete_assessment(&out, p);
                }
                // After the assessment is written into it: the file is closed for good.
                self.register(&ended.out.clone());
                self.ended = Some(ended);
            }
            Err(e) => self.notice = Some(Notice::Error(format!("Saving failed: {e:#}"))),
        }
    }

    /// Selects a stage: at once (bumpless) in a running session, or for the next one.
    pub fn select_stage(&mut self, stage: Stage) {
        if self.replay().is_some() {
            return; // a recording's stages are what they were
        }
        if self.plan_state() == Some(control_core::session::plan::PlanState::Running) && stage != self.stage {
            // A stage chosen by hand takes the session over from the plan.
            self.plan_take_over();
        }
        self.stage = stage;
        if let Some(live) = self.live() {
            live.send(RuntimeCommand::SetStage(stage));
        }
    }

    /// The emergency stop: latches in the control loop within one tick (or in the console when
    /// idle); start is refused until a confirmed reset.
    pub fn emergency_stop(&mut self) {
        match self.live() {
            Some(live) => {
                live.send(RuntimeCommand::EmergencyStop);
            }
            None => self.estop_idle = true,
        }
        if self.latched.is_none() {
            self.notice = Some(Notice::Error("EMERGENCY STOP: the robot is in its safe state.".into()));
        }
    }

    /// Asks for the reset confirmation.
    pub const fn request_reset(&mut self) {
        self.confirm_reset = true;
    }

    /// The confirmed reset: clears the latch here and in the control loop.
    pub fn confirm_reset(&mut self) {
        self.confirm_reset = false;
        self.estop_idle = false;
        self.latched = None;
        if let Some(live) = self.live() {
            live.send(RuntimeCommand::Reset);
        }
        self.notice = Some(Notice::Info("Safety trip reset.".into()));
    }

    /// Sends a parameter change to the running session (the protocol is already updated).
    pub(super) fn send(&self, cmd: RuntimeCommand) {
        if let Some(live) = self.live() {
            live.send(cmd);
        }
    }

    /// Adds a therapist note to the running session (one with a control character is refused,
    /// with a notice).
    pub fn add_note(&mut self, text: &str) {
        if let Some(why) = crate::text::refusal(text, crate::text::MAX_NOTE_CHARS) {
            self.notice = Some(Notice::Error(format!("The note {why}: not added.")));
            return;
        }
        let t = self.last.map_or(0.0, |t| t.sample.t_secs);
        if let Mode::Live(live) = &mut self.mode {
            live.note(t, text);
        }
    }

    /// Opens or closes the patient window.
    pub const fn set_patient_window(&mut self, open: bool) {
        self.patient_window.open = open;
    }

    /// Sends `stage`'s stiffness as edited to the running session.
    pub(super) fn send_stage_stiffness(&self, stage: Stage) {
        self.send(RuntimeCommand::SetStageStiffness(stage, self.protocol.stage_stiffness.get(stage)));
    }
}
