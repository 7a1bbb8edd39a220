//! A plan run block by block on the live session — bumpless stage changes, the block's
//! settings and its assist-as-needed progression, all by the one [`PlanDriver`] that `tonus
//! simulate --plan` uses — with the therapist's pause (the session's own: the plan clock
//! holds), skip, extend and take over, each recorded as a note.

use super::plans::{OVERRUN_ALLOWANCE_SECS, PlanChoice, clock_text, plan_choices};
use super::{Mode, Session};
use crate::gui::notice::{Outcome, refuse};
use crate::live::{LiveSession, StopReason};
use control_core::config::{Plan, Protocol};
use control_core::model::stage::{DirectionalStiffness, Stage};
use control_core::runtime::{RuntimeCommand, Telemetry};
use control_core::session::plan::{PlanDriver, PlanPosition, PlanState, PlanTarget};

/// The live session as a plan's target: commands to the control loop, the protocol (what the
/// controls show) kept in step, notes at the newest sample's time.
struct LiveTarget<'a> {
    live: &'a mut LiveSession,
    protocol: &'a mut Protocol,
    stage: &'a mut Stage,
    t_secs: f64,
}

impl PlanTarget for LiveTarget<'_> {
    fn set_stage(&mut self, stage: Stage) {
        if *self.stage != stage {
            *self.stage = stage;
            self.live.send(RuntimeCommand::SetStage(stage));
        }
    }
    fn stage_stiffness(&self, stage: Stage) -> DirectionalStiffness {
        self.protocol.stage_stiffness.get(stage)
    }
    fn set_stage_stiffness(&mut self, stage: Stage, s: DirectionalStiffness) {
        *self.protocol.stage_stiffness.get_mut(stage) = s;
        self.live.send(RuntimeCommand::SetStageStiffness(stage, s));
    }
    fn dead_band_n(&self) -> f64 {
        self.protocol.command.dead_band_n
    }
    fn set_dead_band(&mut self, dead_band_n: f64) {
        self.protocol.command.dead_band_n = dead_band_n;
        self.live.send(RuntimeCommand::SetCommandParams(self.protocol.command));
    }
    fn note(&mut self, text: String) {
        self.live.note(self.t_secs, &text);
    }
}

impl Session {
    /// The plans offered (`--plan`'s, then the shipped one, then the data folder's).
    pub fn plans(&self) -> &[PlanChoice] {
        &self.plans.offered
    }

    /// The index of the plan chosen for the next session.
    pub const fn plan_choice(&self) -> Option<usize> {
        self.plans.choice
    }

    /// The plan chosen for the next session.
    pub fn chosen_plan(&self) -> Option<&PlanChoice> {
        self.plans.choice.and_then(|i| self.plans.offered.get(i))
    }

    /// The plan of this session (or of the last one).
    pub fn session_plan(&self) -> Option<&Plan> {
        self.plans.run.as_ref().map(|r| r.driver.plan())
    }

    /// Where the running plan stands.
    pub fn plan_position(&self) -> Option<PlanPosition> {
        self.plans.run.as_ref().and_then(|r| r.driver.position(r.plan_secs))
    }

    /// Whether the plan of this session still drives it (`None`: no plan).
    pub fn plan_state(&self) -> Option<PlanState> {
        self.plans.run.as_ref().map(|r| r.driver.state())
    }

    /// Reads the plans to offer again (another patient's own plans), keeping the choice when
    /// the plan chosen is still offered.
    pub(super) fn reload_plans(&mut self) {
        let chosen = self.chosen_plan().map(|c| c.label.clone());
        let pseudonym = self.folder.as_ref().and_then(|f| f.chosen()).map(str::to_owned);
        self.plans.offered = plan_choices(self.cfg.data_dir.as_deref(), self.cfg.plan.clone(), pseudonym.as_deref());
        self.plans.choice = chosen.and_then(|l| self.plans.offered.iter().position(|c| c.label == l));
    }

    /// A plan's action: choose (not while a session runs), skip, extend, take over.
    ///
    /// # Errors
    /// An extension past the plan's allowance, or of a refused length.
    pub fn plan_action(&mut self, a: crate::gui::action::PlanAction) -> Outcome {
        use crate::gui::action::PlanAction;
        match a {
            PlanAction::Choose(i) => {
                if !self.is_running() {
                    self.plans.choice = i.filter(|&i| i < self.plans.offered.len());
                }
                Ok(())
            }
            PlanAction::Skip => {
                self.plan_skip();
                Ok(())
            }
            PlanAction::Extend(secs) => self.plan_extend(secs),
            PlanAction::TakeOver => {
                self.plan_take_over();
                Ok(())
            }
        }
    }

    /// The plan for the session about to start: its driver (with the levels the patient's last
    /// session of it left, from the data folder), or why it cannot run.
    pub(super) fn plan_for_start(&self) -> Result<Option<PlanDriver>, String> {
        let Some(choice) = self.chosen_plan() else { return Ok(None) };
        let plan = choice.plan.clone().map_err(|why| format!("the plan {} cannot be used: {why}", choice.label))?;
        let most = control_core::session::MAX_SESSION_SECS;
        if plan.duration_secs() > most {
            return Err(format!(
                "the plan {} lasts {:.0} s, longer than a session can ({most:.0} s)",
                choice.label,
                plan.duration_secs()
            ));
        }
        let levels = match &self.cfg.data_dir {
            Some(dir) => crate::disk::registry::DataFolder::open(dir)
                .map(|f| f.plan_levels(&self.cfg.pseudonym, &plan).0)
                .unwrap_or_default(),
            None => Vec::new(),
        };
        let u = self.protocol.trajectory.movement_dir();
        Ok(Some(PlanDriver::new(plan, u, &levels)))
    }

    /// The session length for a plan: its blocks and the allowance for what the therapist adds.
    pub(super) fn plan_session_secs(plan: &Plan) -> f64 {
        (plan.duration_secs() + OVERRUN_ALLOWANCE_SECS).min(control_core::session::MAX_SESSION_SECS)
    }

    /// Runs the plan over the telemetry received this frame.
    pub(super) fn drive_plan_buffer(&mut self) {
        let buf = std::mem::take(&mut self.plans.buf);
        self.drive_plan(&buf);
        self.plans.buf = buf;
        self.plans.buf.clear();
    }

    /// Runs the plan over the telemetry `samples`, in order.
    fn drive_plan(&mut self, samples: &[Telemetry]) {
        if !matches!(self.plan_state(), Some(PlanState::Ready | PlanState::Running)) {
            return;
        }
        for t in samples {
            let holding = t.paused || t.trip.is_some();
            let Some(run) = self.plans.run.as_mut() else { return };
            run.plan_secs = run.clock.advance(t.sample.t_secs, holding);
            run.session_secs = t.sample.t_secs;
            self.with_plan(|d, target, plan_secs| {
                if !holding {
                    d.before_tick(target, plan_secs);
                }
                d.after_sample(target, &t.sample);
            });
        }
        if self.plan_state() == Some(PlanState::Finished) {
            self.finish(StopReason::PlanFinished);
        }
    }

    /// Acts on the running plan with the live session as its target.
    fn with_plan(&mut self, act: impl FnOnce(&mut PlanDriver, &mut LiveTarget<'_>, f64)) {
        let (Some(run), Mode::Live(live)) = (self.plans.run.as_mut(), &mut self.mode) else { return };
        let mut target = LiveTarget {
            live: live.as_mut(),
            protocol: &mut self.protocol,
            stage: &mut self.stage,
            t_secs: run.session_secs,
        };
        act(&mut run.driver, &mut target, run.plan_secs);
    }

    /// Skips the block under way: the next one starts now (the last: the plan ends).
    fn plan_skip(&mut self) {
        if self.plan_state() != Some(PlanState::Running) {
            return;
        }
        self.with_plan(|d, target, t| d.skip(target, t));
        if self.plan_state() == Some(PlanState::Finished) {
            self.finish(StopReason::PlanFinished);
        }
    }

    /// Extends the block under way by `secs` (0 < secs ≤ 1 h, and the session no longer than
    /// its plan's allowance).
    fn plan_extend(&mut self, secs: f64) -> Outcome {
        if let (Some(run), Some(p)) = (self.plans.run.as_ref(), self.plan_position()) {
            let most = Self::plan_session_secs(run.driver.plan());
            if run.session_secs + p.plan_left_secs + secs > most {
                return refuse(format!(
                    "Extension refused: the session would run past {} (the plan and {} for extensions, pauses and taking over).",
                    clock_text(most),
                    clock_text(OVERRUN_ALLOWANCE_SECS)
                ));
            }
        }
        let mut done = false;
        self.with_plan(|d, target, _| done = d.extend(target, secs));
        if !done && self.plan_state() == Some(PlanState::Running) {
            return refuse(format!("An extension of {secs} s is refused: from 1 s to 1 h."));
        }
        Ok(())
    }

    /// Takes the session over by hand: the plan stops acting; the session goes on.
    pub(super) fn plan_take_over(&mut self) {
        self.with_plan(|d, target, _| d.take_over(target));
    }
}
