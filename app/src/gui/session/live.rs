//! The session's actions on a live session: start, pause, stop, stage, emergency stop and its
//! confirmed reset, notes; the session file's path, and its registration in the data folder.

use super::{Mode, Session};
use crate::disk::dates::session_path;
use crate::gui::notice::{Outcome, Refusal, refuse};
use crate::live::{Driver, LiveSession, LiveStart, StopReason};
use control_core::model::stage::Stage;
use control_core::runtime::{LoopStats, RuntimeCommand};
use std::path::{Path, PathBuf};
use std::time::Duration;

impl Session {
    /// A new session file: in the data folder, claimed so that no other console records into
    /// the same name; else in the sessions folder, named by the time.
    pub(super) fn new_session_path(&self) -> Result<PathBuf, Refusal> {
        if self.cfg.data_dir.is_some() {
            crate::disk::registry::claim_session_path(&self.cfg.sessions_dir, &self.cfg.pseudonym)
                .map_err(|e| Refusal(format!("Cannot start: {e:#}")))
        } else {
            Ok(session_path(&self.cfg.sessions_dir, &self.cfg.pseudonym))
        }
    }

    /// Removes a claimed session file that nothing was recorded into (a start that failed).
    pub(super) fn drop_unused(&self, out: &Path) {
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
            self.report(Refusal(format!(
                "{} is saved but not registered ({e}); `tonus registry rebuild` registers it",
                out.display()
            )));
        }
    }

    /// Says how the registrations started by [`Self::register`] went.
    pub(super) fn poll_registrations(&mut self) {
        while let Ok((file, r)) = self.registered.1.try_recv() {
            match r {
                Ok(name) => {
                    self.progress_changed();
                    self.inform(format!("Saved and registered as {name}"));
                }
                Err(why) => self.report(Refusal(format!(
                    "{} is saved but not registered: {why}; `tonus registry rebuild` registers it",
                    file.display()
                ))),
            }
        }
    }

    /// Starts a session (refused while a trip is latched, or with no patient chosen in a data
    /// folder; nothing while one already runs). A replay open is closed first.
    ///
    /// # Errors
    /// Why it was refused or could not start.
    pub fn start(&mut self) -> Outcome {
        if self.is_running() {
            return Ok(());
        }
        if self.replay().is_some() {
            self.close_replay();
        }
        if self.is_latched() {
            return refuse("Start refused: reset the safety trip first.");
        }
        if self.needs_patient() {
            return refuse("Start refused: choose the patient first.");
        }
        let driver = self.plan_for_start().map_err(|why| Refusal(format!("Cannot start: {why}")))?;
        let out = self.new_session_path()?;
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
                self.plans.set_run(driver);
                self.clear_for_live();
                self.lag = LoopStats::default();
                self.lateness = LoopStats::default();
                self.inform(format!("Recording to {}", out.display()));
                self.mode = Mode::Live(Box::new(live));
                Ok(())
            }
            Err(e) => {
                self.drop_unused(&out);
                refuse(format!("Cannot start: {e:#}"))
            }
        }
    }

    /// Pauses or resumes the running session.
    pub fn toggle_pause(&self) {
        if self.is_latched() {
            return;
        }
        if let Some(live) = self.live() {
            live.send(if self.is_paused() { RuntimeCommand::Resume } else { RuntimeCommand::Pause });
        }
    }

    /// Ends the running session (if any) and saves it; the console is idle after.
    pub fn finish(&mut self, reason: StopReason) {
        let Some(mut live) = self.take_live() else { return };
        if reason != StopReason::DurationReached && self.pending_assessment.take().is_some() {
            // Stopped before the pulses ended: no assessment, the recording is kept.
            self.inform("Assessment stopped early: no estimate; the recording is kept.".into());
        }
        // The last messages before the loop ended.
        let (traces, metrics, movements) = (&mut self.traces, &mut self.metrics, &mut self.movements);
        let _ = live.drain(Duration::from_millis(50), |t| {
            traces.push(&t.sample);
            metrics.push(&t.sample);
            movements.push(&t.sample);
        });
        match live.stop(reason) {
            Ok(ended) => {
                if let Some(why) = &ended.recording_error {
                    self.report(Refusal(format!(
                        "Recording failed, so the session was stopped at once (the robot is in its safe state): {why}"
                    )));
                } else {
                    self.inform(format!("Saved {} ({} samples, {})", ended.out.display(), ended.samples, reason));
                }
                let pending = if ended.recording_error.is_none() { self.pending_assessment.take() } else { None };
                if let Some(t) = ended.report.trip {
                    self.latched = Some(t);
                } else if let Some(p) = pending.filter(|_| reason == StopReason::DurationReached) {
                    let out = ended.out.clone();
                    self.complete_assessment(&out, p);
                }
                // After the assessment is written into it: the file is closed for good (what a
                // failed recording kept is registered too).
                self.register(&ended.out.clone());
                self.ended = Some(ended);
            }
            Err(e) => self.report(Refusal(format!("Saving failed: {e:#}"))),
        }
    }

    /// Selects a stage: at once (bumpless) in a running session, or for the next one; nothing
    /// in a replay (a recording's stages are what they were).
    pub fn select_stage(&mut self, stage: Stage) {
        if self.replay().is_some() {
            return;
        }
        if self.plan_state() == Some(control_core::session::plan::PlanState::Running) && stage != self.stage {
            // A stage chosen by hand takes the session over from the plan.
            self.plan_take_over();
        }
        self.stage = stage;
        self.send(RuntimeCommand::SetStage(stage));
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
            self.report(Refusal::new("EMERGENCY STOP: the robot is in its safe state."));
        }
    }

    /// The confirmed reset: clears the latch here and in the control loop.
    pub fn confirm_reset(&mut self) {
        self.estop_idle = false;
        self.latched = None;
        self.send(RuntimeCommand::Reset);
        self.inform("Safety trip reset.".into());
    }

    /// Sends a command to the running session (nothing when none runs).
    pub(super) fn send(&self, cmd: RuntimeCommand) {
        if let Some(live) = self.live() {
            live.send(cmd);
        }
    }

    /// Adds a therapist note to the running session.
    ///
    /// # Errors
    /// A note with a control character, or too long.
    pub fn add_note(&mut self, text: &str) -> Outcome {
        if let Some(why) = crate::text::refusal(text, crate::text::MAX_NOTE_CHARS) {
            return refuse(format!("The note {why}: not added."));
        }
        let t = self.last.map_or(0.0, |t| t.sample.t_secs);
        if let Mode::Live(live) = &mut self.mode {
            live.note(t, text);
        }
        Ok(())
    }
}
