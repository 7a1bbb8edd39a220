//! A therapy plan run on the headless runner (`tonus simulate --plan`): each block entered at
//! its start time — its stage (a bumpless change), its stiffness along and across the path, its
//! force dead band — with a note naming the block; and, in a block with a progression rule,
//! every whole movement judged against the rule's target and the dead band stepped when the
//! rule says so, each step recorded as the parameter edit and a note with its reason and
//! numbers. A plan's next session starts each block where the last session of the plan left it
//! ([`levels_from`]).

use crate::config::Plan;
use crate::control::progression::ProgressionState;
use crate::control::stage::DirectionalStiffness;
use crate::model::math::Vec2;
use crate::runtime::Param;
use crate::session::movement::MovementTracker;
use crate::session::runner::HeadlessRunner;
use crate::session::{Event, EventKind, Sample};
use serde::Serialize;

/// What a block did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct BlockOutcome {
    /// The stage, as the command line names it (`active-assistive`).
    pub stage: &'static str,
    /// Its start, s.
    pub start_secs: f64,
    /// Its length, s.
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

/// A plan driving a [`HeadlessRunner`].
#[derive(Clone, Debug)]
pub struct PlanDriver {
    plan: Plan,
    start_levels: Vec<Option<f64>>,
    tracker: MovementTracker,
    /// The block under way.
    block: Option<usize>,
    state: Option<ProgressionState>,
    outcomes: Vec<BlockOutcome>,
    /// The protocol's dead band, as it was before the first block.
    protocol_dead_band_n: Option<f64>,
}

/// The note that opens block `i` of `plan` (also how [`levels_from`] knows the plan ran).
fn block_note_prefix(plan: &Plan) -> String {
    format!("plan \"{}\" block ", plan.name)
}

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
            state: None,
            outcomes: Vec::new(),
            protocol_dead_band_n: None,
        }
    }

    /// The plan.
    #[must_use]
    pub const fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Before each tick: enters the block whose time has come.
    pub fn before_tick(&mut self, runner: &mut HeadlessRunner, t_secs: f64) {
        let n = self.plan.blocks.len();
        let next = self.block.map_or(0, |b| b + 1);
        if next >= n || t_secs + 1e-9 < self.plan.block_start_secs(next) {
            return;
        }
        self.close_block(runner);
        let b = self.plan.blocks[next].clone();
        runner.set_stage(b.stage);
        let now = runner.stage_stiffness(b.stage);
        let s = DirectionalStiffness {
            movement_n_per_m: b.movement_stiffness_n_per_m.unwrap_or(now.movement_n_per_m),
            cross_n_per_m: b.cross_stiffness_n_per_m.unwrap_or(now.cross_n_per_m),
        };
        if s != now {
            runner.set_stage_stiffness(b.stage, s);
        }
        let resumed = if b.progression.is_some() { self.start_levels[next] } else { None };
        // A block that names no dead band has the protocol's, not the one a rule left before it.
        let protocol_dead_band = *self.protocol_dead_band_n.get_or_insert_with(|| runner.dead_band_n());
        let dead_band = resumed.or(b.dead_band_n).unwrap_or(protocol_dead_band);
        let state = b.progression.map(|r| ProgressionState::new(r, dead_band));
        let dead_band = state.map_or(dead_band, |s| s.dead_band_n);
        if (dead_band - runner.dead_band_n()).abs() > 1e-12 {
            runner.set_dead_band(dead_band);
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
        runner.note(format!(
            "{}{}/{n}: {}, {:.0} s, stiffness along/across the path {:.0}/{:.0} N/m, dead band {dead_band:.2} N{rule}",
            block_note_prefix(&self.plan),
            next + 1,
            b.stage.name(),
            b.duration_secs,
            s.movement_n_per_m,
            s.cross_n_per_m
        ));
        self.block = Some(next);
        self.state = state;
        self.outcomes.push(BlockOutcome {
            stage: b.stage.name(),
            start_secs: self.plan.block_start_secs(next),
            duration_secs: b.duration_secs,
            dead_band_start_n: dead_band,
            dead_band_end_n: dead_band,
            steps_less_help: 0,
            steps_more_help: 0,
            movements_judged: 0,
            movements_met: 0,
        });
    }

    fn close_block(&mut self, runner: &HeadlessRunner) {
        if let (Some(_), Some(o)) = (self.block, self.outcomes.last_mut()) {
            o.dead_band_end_n = runner.dead_band_n();
        }
    }

    /// After each sample: a movement that ended is judged by the block's rule, and a step
    /// applied and recorded.
    pub fn after_sample(&mut self, runner: &mut HeadlessRunner, sample: &Sample) {
        let ended = self.tracker.push(sample);
        let (Some(b), Some(state), Some((span, error_m))) = (self.block, self.state.as_mut(), ended) else { return };
        let stage = self.plan.blocks[b].stage;
        if span.stage != stage {
            return;
        }
        let met = error_m <= state.rule.target_error_m;
        let step = state.movement(error_m);
        let rule = state.rule;
        if let Some(o) = self.outcomes.last_mut() {
            o.movements_judged += 1;
            o.movements_met += u32::from(met);
        }
        let Some(step) = step else { return };
        runner.set_dead_band(step.to_n);
        runner.note(format!("progression, block {}/{}: {}", b + 1, self.plan.blocks.len(), step.reason(&rule)));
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
    pub fn outcomes(&mut self, runner: &HeadlessRunner) -> Vec<BlockOutcome> {
        self.close_block(runner);
        self.outcomes.clone()
    }
}

/// The dead band each block of `plan` with a rule ended at in a session that ran it (its
/// `events`): the last edit of the dead band within the block's time; `None` for a block the
/// session did not reach or that has no rule. `None` altogether when the session did not run
/// this plan.
#[must_use]
pub fn levels_from(plan: &Plan, events: &[Event]) -> Option<Vec<Option<f64>>> {
    let prefix = block_note_prefix(plan);
    let ran = events.iter().any(|e| matches!(&e.kind, EventKind::Note { text } if text.starts_with(&prefix)));
    if !ran {
        return None;
    }
    Some(
        plan.blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.progression?;
                let (from, to) = (plan.block_start_secs(i), plan.block_start_secs(i + 1));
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
        let plan = Plan::from_ron(&format!(
            r#"(name: "aan", blocks: [(stage: ActiveAssistive, duration_secs: {secs}, dead_band_n: Some(3),
                progression: Some((target_error_m: 0.002, consecutive: 2, step_factor: 0.8, min_dead_band_n: 0.2, max_dead_band_n: 10)))])"#
        ))
        .expect("plan");
        let mut protocol = Protocol::seed000();
        protocol.trajectory.omega_rad_per_s = 0.3;
        let setup = SessionSetup {
            robot: RobotConfig::simulator_default(),
            protocol,
            patient: PatientConfig::builtin(patient).expect("patient"),
            stage: plan.blocks[0].stage,
            duration_secs: plan.duration_secs(),
            seed,
            patient_pseudonym: "P-plan".into(),
            faults: Vec::new(),
        };
        let u = setup.protocol.trajectory.movement_dir();
        let mut runner = HeadlessRunner::new(setup).expect("runner");
        let mut driver = PlanDriver::new(plan.clone(), u, &[start]);
        let dt = runner.header().dt_secs;
        loop {
            let t = runner.ticks_done() as f64 * dt;
            driver.before_tick(&mut runner, t);
            let Some(s) = runner.step() else { break };
            driver.after_sample(&mut runner, &s);
        }
        let outcome = driver.outcomes(&runner)[0];
        (outcome, runner.finish(), plan)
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
}
