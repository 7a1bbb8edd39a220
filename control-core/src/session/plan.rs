//! A therapy plan driving a session: each block entered when the one before it ends — its
//! stage (a bumpless change), its stiffness along and across the path, its force dead band —
//! with a note naming the block; and, in a block with a progression rule, every whole movement
//! judged against the rule's target and the dead band stepped when the rule says so, each step
//! recorded as the parameter edit and a note with its reason and numbers. The therapist can
//! skip a block, extend it or take the session over by hand; each is a note. The driver works
//! on any [`PlanTarget`]: the headless runner (`tonus simulate --plan`) or the console's live
//! session. It keeps time on the *plan clock* its caller gives it (the session's time, less
//! what was spent paused in the console). A plan's next session starts each block where the
//! last session of the plan left it ([`levels_from`]).

use crate::config::Plan;
use crate::control::progression::ProgressionState;
use crate::model::math::Vec2;
use crate::model::stage::{DirectionalStiffness, Stage};
use crate::runtime::Param;
use crate::session::movement::MovementTracker;
use crate::session::runner::HeadlessRunner;
use crate::session::{Event, EventKind, Sample};
use serde::Serialize;

/// What a plan acts on: the session it drives.
pub trait PlanTarget {
    /// Changes the stage (bumpless).
    fn set_stage(&mut self, stage: Stage);
    /// The stiffness of `stage` in force.
    fn stage_stiffness(&self, stage: Stage) -> DirectionalStiffness;
    /// Sets the stiffness of `stage` (recorded as parameter edits).
    fn set_stage_stiffness(&mut self, stage: Stage, s: DirectionalStiffness);
    /// The force dead band in force, N.
    fn dead_band_n(&self) -> f64;
    /// Sets the force dead band (recorded as a parameter edit), N.
    fn set_dead_band(&mut self, dead_band_n: f64);
    /// Records a note.
    fn note(&mut self, text: String);
}

impl PlanTarget for HeadlessRunner {
    fn set_stage(&mut self, stage: Stage) {
        Self::set_stage(self, stage);
    }
    fn stage_stiffness(&self, stage: Stage) -> DirectionalStiffness {
        Self::stage_stiffness(self, stage)
    }
    fn set_stage_stiffness(&mut self, stage: Stage, s: DirectionalStiffness) {
        Self::set_stage_stiffness(self, stage, s);
    }
    fn dead_band_n(&self) -> f64 {
        Self::dead_band_n(self)
    }
    fn set_dead_band(&mut self, dead_band_n: f64) {
        Self::set_dead_band(self, dead_band_n);
    }
    fn note(&mut self, text: String) {
        Self::note(self, text);
    }
}

/// What a block did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BlockOutcome {
    /// The stage, as the command line names it (`active-assistive`).
    pub stage: &'static str,
    /// Its start on the plan clock, s.
    pub start_secs: f64,
    /// Its length as planned (with the therapist's extensions), s.
    pub duration_secs: f64,
    /// The force dead band at its start, N.
    pub dead_band_start_n: f64,
    /// At its end (or where the session stopped), N.
    pub dead_band_end_n: f64,
    /// Steps to less help (the dead band raised).
    pub steps_less_help: u32,
    /// Steps to more help (lowered).
    pub steps_more_help: u32,
    /// Movements judged by its rule (0 without one).
    pub movements_judged: u32,
    /// Of them, those that met the target.
    pub movements_met: u32,
}

/// Where a plan stands, for the console's "block 3 of 6, 2:10 left".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanPosition {
    /// The block under way, from 1.
    pub block: usize,
    /// Blocks in the plan.
    pub blocks: usize,
    /// Its stage.
    pub stage: Stage,
    /// Time left in it on the plan clock, s.
    pub block_left_secs: f64,
    /// Time left in the plan (this block's rest and the blocks after it), s.
    pub plan_left_secs: f64,
}

/// Whether a plan still drives its session.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanState {
    /// Not yet started (before the first tick).
    Ready,
    /// A block is under way.
    Running,
    /// The last block ended.
    Finished,
    /// The therapist took the session over by hand: the plan does nothing more.
    TakenOver,
}

/// A plan driving a [`PlanTarget`].
#[derive(Clone, Debug)]
pub struct PlanDriver {
    plan: Plan,
    start_levels: Vec<Option<f64>>,
    tracker: MovementTracker,
    /// The block under way.
    block: Option<usize>,
    /// When it ends on the plan clock, s (moved by a skip or an extension).
    block_end_secs: f64,
    state: PlanState,
    progression: Option<ProgressionState>,
    outcomes: Vec<BlockOutcome>,
    /// The protocol's dead band, as it was before the first block.
    protocol_dead_band_n: Option<f64>,
}

/// The start of every note of `plan` (also how [`levels_from`] knows the plan ran).
fn plan_note_prefix(plan: &Plan) -> String {
    format!("plan \"{}\" ", plan.name)
}

/// The note that opens block `i` (from 0) of `plan`, up to its colon.
fn block_note_head(plan: &Plan, i: usize) -> String {
    format!("{}block {}/{}:", plan_note_prefix(plan), i + 1, plan.blocks.len())
}

/// The longest extension of a block the therapist can make at once, s (a click, not a typo;
/// never a negative or infinite one).
pub const MAX_EXTENSION_SECS: f64 = 3_600.0;

impl PlanDriver {
    /// `plan` with movements along `u`; block `i` starts at the dead band `start_levels[i]` when
    /// given (where the last session of the plan left it), else at its own.
    #[must_use]
    pub fn new(plan: Plan, u: Vec2, start_levels: &[Option<f64>]) -> Self {
        let mut levels = start_levels.to_vec();
        levels.resize(plan.blocks.len(), None);
        Self {
            plan,
            start_levels: levels,
            tracker: MovementTracker::new(u),
            block: None,
            block_end_secs: 0.0,
            state: PlanState::Ready,
            progression: None,
            outcomes: Vec::new(),
            protocol_dead_band_n: None,
        }
    }

    /// The plan.
    #[must_use]
    pub const fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Whether the plan still drives its session.
    #[must_use]
    pub const fn state(&self) -> PlanState {
        self.state
    }

    /// Where the plan stands at plan time `t_secs` (`None` unless a block is under way).
    #[must_use]
    pub fn position(&self, t_secs: f64) -> Option<PlanPosition> {
        let b = self.block.filter(|_| self.state == PlanState::Running)?;
        let block_left_secs = (self.block_end_secs - t_secs).max(0.0);
        let after: f64 = self.plan.blocks.iter().skip(b + 1).map(|x| x.duration_secs).sum();
        Some(PlanPosition {
            block: b + 1,
            blocks: self.plan.blocks.len(),
            stage: self.plan.blocks[b].stage,
            block_left_secs,
            plan_left_secs: block_left_secs + after,
        })
    }

    /// Before each tick, with the plan clock `t_secs`: enters the next block when the one under
    /// way has ended (the first at the first call); after the last, the plan is finished.
    pub fn before_tick(&mut self, target: &mut impl PlanTarget, t_secs: f64) {
        match self.state {
            PlanState::Finished | PlanState::TakenOver => return,
            PlanState::Running if t_secs + 1e-9 < self.block_end_secs => return,
            PlanState::Ready | PlanState::Running => {}
        }
        self.close_block(target);
        let next = self.block.map_or(0, |b| b + 1);
        if next >= self.plan.blocks.len() {
            self.state = PlanState::Finished;
            self.progression = None;
            target.note(format!("{}finished", plan_note_prefix(&self.plan)));
            return;
        }
        self.enter(target, next, self.block_end_secs);
    }

    /// Enters block `next`, which starts at `start_secs` on the plan clock.
    fn enter(&mut self, target: &mut impl PlanTarget, next: usize, start_secs: f64) {
        let b = self.plan.blocks[next].clone();
        target.set_stage(b.stage);
        let now = target.stage_stiffness(b.stage);
        let s = DirectionalStiffness {
            movement_n_per_m: b.movement_stiffness_n_per_m.unwrap_or(now.movement_n_per_m),
            cross_n_per_m: b.cross_stiffness_n_per_m.unwrap_or(now.cross_n_per_m),
        };
        if s != now {
            target.set_stage_stiffness(b.stage, s);
        }
        let resumed = if b.progression.is_some() { self.start_levels[next] } else { None };
        // A block that names no dead band has the protocol's, not the one a rule left before it.
        let protocol_dead_band = *self.protocol_dead_band_n.get_or_insert_with(|| target.dead_band_n());
        let dead_band = resumed.or(b.dead_band_n).unwrap_or(protocol_dead_band);
        let progression = b.progression.map(|r| ProgressionState::new(r, dead_band));
        let dead_band = progression.map_or(dead_band, |s| s.dead_band_n);
        // A rule's block always records its start (the level the next session resumes from
        // when no step follows), even when it is the dead band in force.
        if progression.is_some() || (dead_band - target.dead_band_n()).abs() > 1e-12 {
            target.set_dead_band(dead_band);
        }
        let rule = b.progression.map_or_else(String::new, |r| {
            format!(
                "; progression: target {:.1} mm, {} in a row, factor {}, dead band {}–{} N{}",
                r.target_error_m * 1e3,
                r.consecutive,
                r.step_factor,
                r.min_dead_band_n,
                r.max_dead_band_n,
                if r.locked { ", locked" } else { "" }
            )
        });
        target.note(format!(
            "{} {}, {:.0} s, stiffness along/across the path {:.0}/{:.0} N/m, dead band {dead_band:.2} N{rule}",
            block_note_head(&self.plan, next),
            b.stage.name(),
            b.duration_secs,
            s.movement_n_per_m,
            s.cross_n_per_m
        ));
        self.block = Some(next);
        self.block_end_secs = start_secs + b.duration_secs;
        self.state = PlanState::Running;
        self.progression = progression;
        self.outcomes.push(BlockOutcome {
            stage: b.stage.name(),
            start_secs,
            duration_secs: b.duration_secs,
            dead_band_start_n: dead_band,
            dead_band_end_n: dead_band,
            steps_less_help: 0,
            steps_more_help: 0,
            movements_judged: 0,
            movements_met: 0,
        });
    }

    fn close_block(&mut self, target: &impl PlanTarget) {
        if let (Some(_), Some(o)) = (self.block, self.outcomes.last_mut()) {
            o.dead_band_end_n = target.dead_band_n();
        }
    }

    /// The therapist skips the block under way at plan time `t_secs`: the next one starts now
    /// (or the plan is finished). Nothing while no block runs.
    pub fn skip(&mut self, target: &mut impl PlanTarget, t_secs: f64) {
        let Some(b) = self.block.filter(|_| self.state == PlanState::Running) else { return };
        let start = self.outcomes.last().map_or(0.0, |o| o.start_secs);
        target.note(format!(
            "{}block {}/{} skipped by the therapist after {:.0} s",
            plan_note_prefix(&self.plan),
            b + 1,
            self.plan.blocks.len(),
            (t_secs - start).max(0.0)
        ));
        self.block_end_secs = t_secs;
        self.before_tick(target, t_secs);
    }

    /// The therapist extends the block under way by `secs` (more than 0, at most
    /// [`MAX_EXTENSION_SECS`]; others are refused: `false`).
    pub fn extend(&mut self, target: &mut impl PlanTarget, secs: f64) -> bool {
        let Some(b) = self.block.filter(|_| self.state == PlanState::Running) else { return false };
        if !(secs > 0.0 && secs <= MAX_EXTENSION_SECS) {
            return false;
        }
        self.block_end_secs += secs;
        if let Some(o) = self.outcomes.last_mut() {
            o.duration_secs += secs;
        }
        target.note(format!(
            "{}block {}/{} extended by the therapist by {secs:.0} s",
            plan_note_prefix(&self.plan),
            b + 1,
            self.plan.blocks.len()
        ));
        true
    }

    /// The therapist takes the session over by hand: the plan stops acting (its stage and
    /// settings stay as they are until the therapist changes them).
    pub fn take_over(&mut self, target: &mut impl PlanTarget) {
        if self.state != PlanState::Running {
            return;
        }
        self.close_block(target);
        let b = self.block.map_or(0, |b| b + 1);
        target.note(format!(
            "{}taken over by hand in block {b}/{}",
            plan_note_prefix(&self.plan),
            self.plan.blocks.len()
        ));
        self.state = PlanState::TakenOver;
        self.progression = None;
    }

    /// After each sample: a movement that ended is judged by the block's rule, and a step
    /// applied and recorded.
    pub fn after_sample(&mut self, target: &mut impl PlanTarget, sample: &Sample) {
        let ended = self.tracker.push(sample);
        let (Some(b), Some(state), Some((span, error_m))) = (self.block, self.progression.as_mut(), ended) else {
            return;
        };
        let stage = self.plan.blocks[b].stage;
        if span.stage != stage {
            return;
        }
        let met = error_m <= state.rule.target_error_m;
        // A dead band the therapist set by hand meanwhile is where the rule goes on from.
        state.dead_band_n = target.dead_band_n();
        let step = state.movement(error_m);
        let rule = state.rule;
        if let Some(o) = self.outcomes.last_mut() {
            o.movements_judged += 1;
            o.movements_met += u32::from(met);
        }
        let Some(step) = step else { return };
        target.set_dead_band(step.to_n);
        target.note(format!("progression, block {}/{}: {}", b + 1, self.plan.blocks.len(), step.reason(&rule)));
        if let Some(o) = self.outcomes.last_mut() {
            if step.less_help {
                o.steps_less_help += 1;
            } else {
                o.steps_more_help += 1;
            }
            o.dead_band_end_n = step.to_n;
        }
    }

    /// What each block entered did (call after the last tick).
    #[must_use]
    pub fn outcomes(&mut self, target: &impl PlanTarget) -> Vec<BlockOutcome> {
        if self.state == PlanState::Running {
            self.close_block(target);
        }
        self.outcomes.clone()
    }
}

/// The plan clock of a live session: the session's time less the time spent held (paused, or
/// stopped by a trip waiting for its reset), so that a block's time runs only while the patient
/// exercises.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanClock {
    last_secs: Option<f64>,
    held_secs: f64,
}

impl PlanClock {
    /// The plan time at the session time `t_secs` (samples in order; some may be missing),
    /// the span since the last sample counted as held when `holding`.
    pub fn advance(&mut self, t_secs: f64, holding: bool) -> f64 {
        if let Some(last) = self.last_secs.filter(|_| holding) {
            self.held_secs += (t_secs - last).max(0.0);
        }
        self.last_secs = Some(t_secs);
        t_secs - self.held_secs
    }

    /// Time held so far, s.
    #[must_use]
    pub const fn held_secs(&self) -> f64 {
        self.held_secs
    }
}

/// The dead band each block of `plan` with a rule ended at in a session that ran it (its
/// `events`): the last edit of the dead band between the note that opened the block and the
/// plan's next note that ends it (the next block's, a take-over, the end; a skip or an
/// extension does not end it); `None` for a block the session did not reach or that has no
/// rule. `None` altogether when the session did not run this plan.
#[must_use]
pub fn levels_from(plan: &Plan, events: &[Event]) -> Option<Vec<Option<f64>>> {
    let prefix = plan_note_prefix(plan);
    let notes: Vec<(f64, &str)> = events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Note { text } if text.starts_with(&prefix) => Some((e.t_secs, text.as_str())),
            _ => None,
        })
        .collect();
    let heads: Vec<String> = (0..plan.blocks.len()).map(|i| block_note_head(plan, i)).collect();
    if !notes.iter().any(|(_, t)| heads.iter().any(|h| t.starts_with(h.as_str()))) {
        return None;
    }
    let ends_a_block =
        |t: &str| !t.contains(" extended by the therapist ") && !t.contains(" skipped by the therapist ");
    Some(
        plan.blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.progression?;
                let at = notes.iter().position(|(_, t)| t.starts_with(heads[i].as_str()))?;
                let from = notes[at].0;
                let to = notes[at + 1..].iter().find(|(_, t)| ends_a_block(t)).map_or(f64::INFINITY, |(t, _)| *t);
                last_edit(events, &Param::DeadBand.name(), from - 1e-9, to - 1e-9)
            })
            .collect(),
    )
}

/// The value of the last edit of the parameter `name` among `events` in `[from_secs,
/// to_secs)`, if any.
#[must_use]
pub fn last_edit(events: &[Event], name: &str, from_secs: f64, to_secs: f64) -> Option<f64> {
    events.iter().rev().filter(|e| e.t_secs >= from_secs && e.t_secs < to_secs).find_map(|e| match &e.kind {
        EventKind::ParameterEdit { name: n, value } if n == name => Some(*value),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{PatientConfig, Protocol, RobotConfig};
    use crate::session::runner::SessionSetup;

    /// A plan of one active-assistive block of `secs` with the shipped rule (2 mm, 2 in a row,
    /// ×0.8, 0.2–10 N) from 3 N (or `start`), ω = 0.3 rad/s (movements of 10.5 s), run on
    /// `patient` with `seed`: the block's outcome, the session's events and the plan.
    fn run(patient: &str, seed: u64, start: Option<f64>, secs: f64) -> (BlockOutcome, Vec<Event>, Plan) {
        run_with(patient, seed, start, secs, |_, _| {})
    }

    /// [`run`] with `act` called before each tick with the runner and the time.
    fn run_with(
        patient: &str,
        seed: u64,
        start: Option<f64>,
        secs: f64,
        mut act: impl FnMut(&mut HeadlessRunner, f64),
    ) -> (BlockOutcome, Vec<Event>, Plan) {
        let plan = Plan::from_ron(&format!(
            r#"(name: "aan", blocks: [(stage: ActiveAssistive, duration_secs: {secs}, dead_band_n: Some(3),
                progression: Some((target_error_m: 0.002, consecutive: 2, step_factor: 0.8, min_dead_band_n: 0.2, max_dead_band_n: 10)))])"#
        ))
        .expect("plan");
        let (events, outcomes, _) = drive(&plan, Some(0.3), patient, seed, &[start], secs, |_, r, t| act(r, t));
        (outcomes[0], events, plan)
    }

    /// `plan` run on `patient` with `seed` for `secs` (the target at `omega` rad/s, else seed
    /// 000's), its blocks starting at `start` levels, with `act` called before each tick with
    /// the driver, the runner and the time: the events, the outcomes and the driver's state.
    #[expect(clippy::too_many_arguments, reason = "a test's driver: each argument is one knob of the scenario")]
    fn drive(
        plan: &Plan,
        omega: Option<f64>,
        patient: &str,
        seed: u64,
        start: &[Option<f64>],
        secs: f64,
        mut act: impl FnMut(&mut PlanDriver, &mut HeadlessRunner, f64),
    ) -> (Vec<Event>, Vec<BlockOutcome>, PlanState) {
        let mut protocol = Protocol::seed000();
        if let Some(w) = omega {
            protocol.trajectory.omega_rad_per_s = w;
        }
        let setup = SessionSetup {
            robot: RobotConfig::simulator_default(),
            protocol,
            patient: PatientConfig::builtin(patient).expect("patient"),
            stage: plan.blocks[0].stage,
            duration_secs: secs,
            seed,
            patient_pseudonym: "P-plan".into(),
            faults: Vec::new(),
        };
        let u = setup.protocol.trajectory.movement_dir();
        let mut runner = HeadlessRunner::new(setup).expect("runner");
        let mut driver = PlanDriver::new(plan.clone(), u, start);
        let dt = runner.header().dt_secs;
        loop {
            let t = runner.ticks_done() as f64 * dt;
            act(&mut driver, &mut runner, t);
            driver.before_tick(&mut runner, t);
            let Some(s) = runner.step() else { break };
            driver.after_sample(&mut runner, &s);
        }
        let outcomes = driver.outcomes(&runner);
        (runner.finish(), outcomes, driver.state())
    }

    #[test]
    fn an_able_patient_gets_less_help_and_a_weak_one_more() {
        for seed in 1..=3 {
            let (able, events, plan) = run("healthy", seed, None, 150.0);
            assert!(able.dead_band_end_n > able.dead_band_start_n, "healthy seed {seed}: {able:?}");
            assert!(able.steps_less_help > 0 && able.movements_judged >= 10, "{able:?}");
            // Every step is recorded: the edit and the note with its reason.
            let notes = events
                .iter()
                .filter(|e| matches!(&e.kind, EventKind::Note { text } if text.starts_with("progression, block 1/1: less help")))
                .count();
            assert_eq!(notes as u32, able.steps_less_help, "{events:?}");
            // The next session starts where this one ended.
            let levels = levels_from(&plan, &events).expect("the plan ran");
            assert!((levels[0].expect("a level") - able.dead_band_end_n).abs() < 1e-12, "{levels:?}");
            let (weak, _, _) = run("impaired", seed, None, 150.0);
            assert!(weak.dead_band_end_n < weak.dead_band_start_n, "impaired seed {seed}: {weak:?}");
            assert!(weak.steps_more_help > 0, "{weak:?}");
        }
    }

    #[test]
    fn the_rule_goes_on_from_a_dead_band_set_by_hand() {
        let mut edited = false;
        let (_, events, _) = run_with("healthy", 1, None, 120.0, |runner, t| {
            if !edited && t >= 30.0 {
                runner.set_dead_band(1.0);
                edited = true;
            }
        });
        let first_after = events
            .iter()
            .filter(|e| e.t_secs > 30.0)
            .find_map(|e| match &e.kind {
                EventKind::Note { text } if text.starts_with("progression") => Some(text.clone()),
                _ => None,
            })
            .expect("a step after the edit");
        assert!(first_after.contains("dead band 1.00 → 1.25 N"), "{first_after}");
    }

    #[test]
    fn a_session_of_another_plan_gives_no_levels() {
        let (_, events, plan) = run("healthy", 1, Some(1.5), 12.0);
        let other = Plan { name: "other".into(), ..plan.clone() };
        assert_eq!(levels_from(&other, &events), None);
        // A start level from the last session is where the block starts.
        assert!(
            events.iter().any(|e| matches!(&e.kind, EventKind::Note { text } if text.contains("dead band 1.50 N"))),
            "{events:?}"
        );
    }

    /// A three-block plan (passive 5 s, active-assistive 10 s with a rule, active 5 s) driven
    /// on the healthy patient by `act` at each tick's plan time: the events, the outcomes, the
    /// driver's state at the end and the plan.
    fn drive_with(
        act: impl FnMut(&mut PlanDriver, &mut HeadlessRunner, f64),
        secs: f64,
    ) -> (Vec<Event>, Vec<BlockOutcome>, PlanState, Plan) {
        let plan = Plan::from_ron(
            r#"(name: "three", blocks: [(stage: Passive, duration_secs: 5),
                (stage: ActiveAssistive, duration_secs: 10, dead_band_n: Some(3),
                 progression: Some((target_error_m: 0.002, consecutive: 2, step_factor: 0.8, min_dead_band_n: 0.2, max_dead_band_n: 10))),
                (stage: Active, duration_secs: 5)])"#,
        )
        .expect("plan");
        let (events, outcomes, state) = drive(&plan, None, "healthy", 1, &[], secs, act);
        (events, outcomes, state, plan)
    }

    fn stage_changes(events: &[Event]) -> Vec<(f64, Stage)> {
        events
            .iter()
            .filter_map(|e| match e.kind {
                EventKind::StageChange { to, .. } => Some((e.t_secs, to)),
                _ => None,
            })
            .collect()
    }

    fn has_note(events: &[Event], part: &str) -> bool {
        events.iter().any(|e| matches!(&e.kind, EventKind::Note { text } if text.contains(part)))
    }

    #[test]
    fn blocks_follow_each_other_and_the_plan_finishes() {
        let (events, outcomes, state, _) = drive_with(|_, _, _| {}, 21.0);
        let changes = stage_changes(&events);
        assert_eq!(changes.len(), 2, "{changes:?}");
        assert!((changes[0].0 - 5.0).abs() < 1e-9 && changes[0].1 == Stage::ActiveAssistive, "{changes:?}");
        assert!((changes[1].0 - 15.0).abs() < 1e-9 && changes[1].1 == Stage::Active, "{changes:?}");
        assert_eq!(outcomes.len(), 3);
        assert_eq!(state, PlanState::Finished);
        assert!(has_note(&events, "plan \"three\" finished"), "{events:?}");
    }

    #[test]
    fn a_skip_starts_the_next_block_now_and_an_extension_moves_the_rest() {
        let (mut skipped, mut extended) = (false, false);
        let (events, outcomes, state, plan) = drive_with(
            |d, r, t| {
                if !skipped && t >= 2.0 {
                    d.skip(r, t);
                    skipped = true;
                }
                if !extended && t >= 4.0 {
                    // In block 2, which started at 2 s: it now ends at 2 + 10 + 3 s.
                    assert!(!d.extend(r, -1.0) && !d.extend(r, f64::NAN) && !d.extend(r, 1e9));
                    assert!(d.extend(r, 3.0));
                    extended = true;
                }
            },
            21.0,
        );
        let changes = stage_changes(&events);
        assert!((changes[0].0 - 2.0).abs() < 1e-9, "{changes:?}");
        assert!((changes[1].0 - 15.0).abs() < 1e-9 && changes[1].1 == Stage::Active, "{changes:?}");
        assert!(has_note(&events, "block 1/3 skipped by the therapist after 2 s"), "{events:?}");
        assert!(has_note(&events, "block 2/3 extended by the therapist by 3 s"), "{events:?}");
        assert!((outcomes[1].duration_secs - 13.0).abs() < 1e-9 && (outcomes[1].start_secs - 2.0).abs() < 1e-9);
        assert_eq!(state, PlanState::Finished);
        // The block's level is read across the skip and the extension notes.
        let levels = levels_from(&plan, &events).expect("ran");
        assert!((levels[1].expect("level") - outcomes[1].dead_band_end_n).abs() < 1e-12, "{levels:?} {outcomes:?}");
    }

    #[test]
    fn after_a_take_over_the_plan_does_nothing_and_the_hand_edits_are_not_its_level() {
        let mut taken = false;
        let (events, _, state, plan) = drive_with(
            |d, r, t| {
                if !taken && t >= 8.0 {
                    d.take_over(r);
                    r.set_dead_band(7.5);
                    taken = true;
                }
            },
            21.0,
        );
        assert_eq!(state, PlanState::TakenOver);
        assert_eq!(stage_changes(&events).len(), 1, "no active block after the take-over");
        assert!(has_note(&events, "plan \"three\" taken over by hand in block 2/3"), "{events:?}");
        let levels = levels_from(&plan, &events).expect("ran");
        assert!(levels[1].is_some_and(|l| (l - 7.5).abs() > 1e-9), "{levels:?}");
    }

    #[test]
    fn the_plan_clock_holds_while_paused_and_tolerates_missing_samples() {
        let mut c = PlanClock::default();
        assert!((c.advance(0.0, false) - 0.0).abs() < 1e-12);
        assert!((c.advance(1.0, false) - 1.0).abs() < 1e-12);
        // Paused from 1 s to 3.5 s (samples at 2 s and 3.5 s missing in between is fine).
        assert!((c.advance(2.0, true) - 1.0).abs() < 1e-12);
        assert!((c.advance(3.5, true) - 1.0).abs() < 1e-12);
        assert!((c.advance(4.0, false) - 1.5).abs() < 1e-12);
        assert!((c.held_secs() - 2.5).abs() < 1e-12);
    }

    #[test]
    fn the_position_says_the_block_and_the_time_left() {
        let mut seen = None;
        let _ = drive_with(
            |d, _, t| {
                if seen.is_none() && t >= 7.0 {
                    seen = d.position(t);
                }
            },
            8.0,
        );
        let p = seen.expect("a position");
        assert_eq!((p.block, p.blocks, p.stage), (2, 3, Stage::ActiveAssistive));
        assert!((p.block_left_secs - 8.0).abs() < 1e-9 && (p.plan_left_secs - 13.0).abs() < 1e-9, "{p:?}");
    }
}
