//! Therapy plans in the console: the chooser (the shipped plan and the data folder's
//! `plans/*.ron`), a plan run block by block on the live session — bumpless stage changes, the
//! block's settings and its assist-as-needed progression, all by the one
//! [`control_core::session::plan::PlanDriver`] that `tonus simulate --plan` uses — with
//! "block 3 of 6, 2:10 left", and the therapist's pause (the session's own: the plan clock
//! holds), skip, extend and take over, each recorded as a note. Choosing a stage by hand while a
//! plan runs takes the session over.

use super::app::{Notice, TherapistApp};
use super::labels::stage_title;
use super::theme;
use crate::live::LiveSession;
use control_core::config::{Plan, Protocol};
use control_core::model::stage::{DirectionalStiffness, Stage};
use control_core::runtime::{RuntimeCommand, Telemetry};
use control_core::session::plan::{PlanClock, PlanDriver, PlanPosition, PlanState, PlanTarget};
use egui::RichText;

/// The plan that ships with Tonus (always offered).
const SHIPPED_PLAN: &str = include_str!("../../../assets/plans/assist_as_needed.ron");

/// Time after a plan's own length that a console session may run on (extensions, pauses, a
/// take-over by hand), s.
const OVERRUN_ALLOWANCE_SECS: f64 = 2.0 * 3_600.0;

/// A plan the chooser offers.
#[derive(Clone, Debug)]
pub struct PlanChoice {
    /// Where it comes from: `shipped: NAME` or the file's name.
    pub label: String,
    /// The plan, or why it cannot be used.
    pub plan: Result<Plan, String>,
}

/// The plans to offer: `given` (the console's `--plan`) first, then the shipped one, then the
/// data folder's for every patient and `pseudonym`'s own.
pub(super) fn plan_choices(
    data_dir: Option<&std::path::Path>,
    given: Option<(String, Plan)>,
    pseudonym: Option<&str>,
) -> Vec<PlanChoice> {
    let shipped = Plan::from_ron(SHIPPED_PLAN).map_err(|e| e.to_string());
    let mut v: Vec<PlanChoice> = given.into_iter().map(|(label, plan)| PlanChoice { label, plan: Ok(plan) }).collect();
    v.push(PlanChoice {
        label: format!("shipped: {}", shipped.as_ref().map_or("assist as needed", |p| p.name.as_str())),
        plan: shipped,
    });
    if let Some(folder) = data_dir.and_then(|dir| crate::disk::registry::DataFolder::open(dir).ok()) {
        v.extend(folder.plans(pseudonym).into_iter().map(|(label, plan)| PlanChoice { label, plan }));
    }
    v
}

/// A plan running on the live session.
pub(super) struct PlanRun {
    pub(super) driver: PlanDriver,
    clock: PlanClock,
    /// The plan time of the newest sample, s.
    pub(super) plan_secs: f64,
    /// The session time of the newest sample, s.
    session_secs: f64,
}

impl PlanRun {
    pub(super) fn new(driver: PlanDriver) -> Self {
        Self { driver, clock: PlanClock::default(), plan_secs: 0.0, session_secs: 0.0 }
    }
}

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

impl TherapistApp {
    /// The plans offered (`--plan`'s, then the shipped one, then the data folder's).
    #[must_use]
    pub fn plans(&self) -> &[PlanChoice] {
        &self.plans
    }

    /// Reads the plans to offer again (another patient's own plans), keeping the choice when
    /// the plan chosen is still offered.
    pub(super) fn reload_plans(&mut self) {
        let chosen = self.chosen_plan().map(|c| c.label.clone());
        let pseudonym = self.folder.as_ref().and_then(|f| f.chosen()).map(str::to_owned);
        self.plans = plan_choices(self.cfg.data_dir.as_deref(), self.cfg.plan.clone(), pseudonym.as_deref());
        self.plan_choice = chosen.and_then(|l| self.plans.iter().position(|c| c.label == l));
    }

    /// Chooses plan `i` of [`Self::plans`] for the next session, or none (stages by hand).
    pub fn choose_plan(&mut self, i: Option<usize>) {
        if self.is_running() {
            return;
        }
        self.plan_choice = i.filter(|&i| i < self.plans.len());
    }

    /// The plan chosen for the next session.
    #[must_use]
    pub fn chosen_plan(&self) -> Option<&PlanChoice> {
        self.plan_choice.and_then(|i| self.plans.get(i))
    }

    /// Where the running plan stands.
    #[must_use]
    pub fn plan_position(&self) -> Option<PlanPosition> {
        self.plan_run.as_ref().and_then(|r| r.driver.position(r.plan_secs))
    }

    /// Whether the plan of this session still drives it (`None`: no plan).
    #[must_use]
    pub fn plan_state(&self) -> Option<PlanState> {
        self.plan_run.as_ref().map(|r| r.driver.state())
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

    /// Runs the plan over the telemetry received this frame (`samples`, in order).
    pub(super) fn drive_plan(&mut self, samples: &[Telemetry]) {
        if !matches!(self.plan_state(), Some(PlanState::Ready | PlanState::Running)) {
            return;
        }
        for t in samples {
            let holding = t.paused || t.trip.is_some();
            let Some(run) = self.plan_run.as_mut() else { return };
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
            self.finish(crate::live::StopReason::PlanFinished);
        }
    }

    /// Acts on the running plan with the live session as its target.
    fn with_plan(&mut self, act: impl FnOnce(&mut PlanDriver, &mut LiveTarget<'_>, f64)) {
        let (Some(run), super::app::Mode::Live(live)) = (self.plan_run.as_mut(), &mut self.mode) else { return };
        let mut target = LiveTarget {
            live: live.as_mut(),
            protocol: &mut self.protocol,
            stage: &mut self.stage,
            t_secs: run.session_secs,
        };
        act(&mut run.driver, &mut target, run.plan_secs);
    }

    /// Skips the block under way: the next one starts now (the last: the plan ends).
    pub fn plan_skip(&mut self) {
        if self.plan_state() != Some(PlanState::Running) {
            return;
        }
        self.with_plan(|d, target, t| d.skip(target, t));
        if self.plan_state() == Some(PlanState::Finished) {
            self.finish(crate::live::StopReason::PlanFinished);
        }
    }

    /// Extends the block under way by `secs` (0 < secs ≤ 1 h, and the session no longer than
    /// its plan's allowance).
    pub fn plan_extend(&mut self, secs: f64) {
        if let (Some(run), Some(p)) = (self.plan_run.as_ref(), self.plan_position()) {
            let most = Self::plan_session_secs(run.driver.plan());
            if run.session_secs + p.plan_left_secs + secs > most {
                self.notice = Some(Notice::Error(format!(
                    "Extension refused: the session would run past {} (the plan and {} for extensions, pauses and taking over).",
                    clock_text(most),
                    clock_text(OVERRUN_ALLOWANCE_SECS)
                )));
                return;
            }
        }
        let mut done = false;
        self.with_plan(|d, target, _| done = d.extend(target, secs));
        if !done && self.plan_state() == Some(PlanState::Running) {
            self.notice = Some(Notice::Error(format!("An extension of {secs} s is refused: from 1 s to 1 h.")));
        }
    }

    /// Takes the session over by hand: the plan stops acting; the session goes on.
    pub fn plan_take_over(&mut self) {
        self.with_plan(|d, target, _| d.take_over(target));
    }

    /// The plan section of the controls: the chooser when idle, the running plan's block, time
    /// left and the therapist's buttons during a session.
    pub(super) fn plan_ui(&mut self, ui: &mut egui::Ui) {
        ui.heading("Plan");
        let running = self.is_running();
        if let (true, Some(run)) = (running, self.plan_run.as_ref()) {
            let name = run.driver.plan().name.clone();
            let state = run.driver.state();
            match self.plan_position() {
                Some(p) => {
                    ui.label(RichText::new(format!("\"{name}\"")).size(15.0));
                    ui.label(
                        RichText::new(format!(
                            "block {} of {}, {} left",
                            p.block,
                            p.blocks,
                            clock_text(p.block_left_secs)
                        ))
                        .size(20.0)
                        .strong()
                        .color(theme::TARGET),
                    );
                    let paused = self.last.is_some_and(|t| t.paused || t.trip.is_some());
                    ui.label(format!(
                        "{} · plan {} left{}",
                        stage_title(p.stage),
                        clock_text(p.plan_left_secs),
                        if paused { " · plan clock held" } else { "" }
                    ));
                    if run.driver.plan().blocks[p.block - 1].progression.is_some() {
                        ui.label(format!(
                            "assist as needed: force dead band {:.2} N (lower is more help)",
                            self.protocol.command.dead_band_n
                        ));
                    }
                    ui.horizontal(|ui| {
                        if ui.button(RichText::new("Skip block").size(16.0)).clicked() {
                            self.plan_skip();
                        }
                        if ui.button(RichText::new("+1 min").size(16.0)).clicked() {
                            self.plan_extend(60.0);
                        }
                        if ui.button(RichText::new("Take over").size(16.0)).clicked() {
                            self.plan_take_over();
                        }
                    });
                }
                None if state == PlanState::TakenOver => {
                    ui.label(format!("\"{name}\" taken over: stages and settings by hand."));
                }
                None => {
                    ui.label(format!("\"{name}\" starting…"));
                }
            }
            return;
        }
        ui.add_enabled_ui(!running, |ui| {
            let chosen = self.chosen_plan().map_or_else(|| "none: stages by hand".to_owned(), |c| c.label.clone());
            let mut pick = self.plan_choice;
            egui::ComboBox::from_label("plan").selected_text(chosen).width(250.0).show_ui(ui, |ui| {
                ui.selectable_value(&mut pick, None, "none: stages by hand");
                for (i, c) in self.plans.iter().enumerate() {
                    ui.selectable_value(&mut pick, Some(i), &c.label);
                }
            });
            if pick != self.plan_choice {
                self.choose_plan(pick);
            }
        });
        match self.chosen_plan().map(|c| &c.plan) {
            Some(Ok(plan)) => {
                ui.label(
                    RichText::new(format!(
                        "{} blocks, {} — Start runs it",
                        plan.blocks.len(),
                        clock_text(plan.duration_secs())
                    ))
                    .size(14.0),
                );
                for (i, b) in plan.blocks.iter().enumerate().take(8) {
                    let rule = if b.progression.is_some() { ", assist as needed" } else { "" };
                    ui.label(
                        RichText::new(format!(
                            "{}. {} {}{rule}",
                            i + 1,
                            stage_title(b.stage),
                            clock_text(b.duration_secs)
                        ))
                        .size(13.0),
                    );
                }
                if plan.blocks.len() > 8 {
                    ui.label(RichText::new(format!("… and {} more", plan.blocks.len() - 8)).size(13.0));
                }
            }
            Some(Err(why)) => {
                ui.label(RichText::new(format!("cannot be used: {why}")).color(theme::STOP_RED));
            }
            None => {}
        }
    }
}

/// `m:ss` (or `h:mm:ss`) of a time, s.
#[must_use]
pub fn clock_text(secs: f64) -> String {
    let s = if secs.is_finite() { secs.max(0.0).ceil() as u64 } else { 0 };
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_read_as_a_clock() {
        assert_eq!(clock_text(130.0), "2:10");
        assert_eq!(clock_text(129.2), "2:10", "a started second counts");
        assert_eq!(clock_text(0.0), "0:00");
        assert_eq!(clock_text(-3.0), "0:00");
        assert_eq!(clock_text(3_725.0), "1:02:05");
        assert_eq!(clock_text(f64::NAN), "0:00");
    }

    #[test]
    fn the_shipped_plan_is_offered_first() {
        let v = plan_choices(None, None, None);
        assert_eq!(v.len(), 1);
        assert!(v[0].plan.is_ok() && v[0].label.starts_with("shipped: "), "{:?}", v[0]);
    }
}
