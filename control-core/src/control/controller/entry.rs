//! Entering a stage's path: the target shown while a stage is held or moved to, where the
//! path is entered, and the approach that brings the arm there at a bounded speed and force.

use super::{Controller, StageTerms};
use crate::control::approach::{Approach, ApproachChange};
use crate::control::command::{Command, CommandGenerator};
use crate::model::math::{Vec2, Vec2Ext};
use crate::model::stage::{Stage, StageRamp};
use crate::model::trajectory::TargetState;

impl Controller {
    /// The target shown and recorded: the path of the stage held or being moved to.
    pub(super) fn shown_target(&self, line_target: TargetState, desired: TargetState) -> TargetState {
        match self.current.stage() {
            Stage::ForceTraining => desired,
            // The reach's start, waiting while the approach brings the hand there (and in the
            // tick it ends, before the reach's first).
            Stage::Reach => match self.current.reach_state() {
                Some((position_m, _)) if self.approach.is_none() => {
                    TargetState { position_m, velocity_m_per_s: Vec2::zeros() }
                }
                _ if self.approach_enabled => {
                    TargetState { position_m: self.reach_start_m(), velocity_m_per_s: Vec2::zeros() }
                }
                _ => line_target,
            },
            _ => line_target,
        }
    }

    /// Where the stage's own course starts from the command `command_m`: its target in
    /// passive and force training, the target's line across the path (the command's own place
    /// along it) in active-assistive and resistive, the command itself in active, the reach's
    /// start in reach.
    fn entry_point(&self, stage: Stage, command_m: Vec2, line_target: &TargetState, desired: &TargetState) -> Vec2 {
        let u = self.movement_dir;
        let n = u.perp_ccw();
        match stage {
            Stage::Passive => line_target.position_m,
            Stage::ActiveAssistive | Stage::Resistive => u * command_m.dot(&u) + n * line_target.position_m.dot(&n),
            Stage::Active => command_m,
            Stage::ForceTraining => desired.position_m,
            Stage::Reach => self.reach_start_m(),
        }
    }

    /// The reach's start.
    fn reach_start_m(&self) -> Vec2 {
        self.reach.ends(self.trajectory.centre_m, self.movement_dir).0
    }

    /// After a change: when the stage's course starts away from the command (or, on the first
    /// tick, from the hand), an approach takes the command there; one under way is replaced by
    /// one from where it is now.
    pub(super) fn check_approach(
        &mut self,
        t_secs: f64,
        tip_m: Vec2,
        line_target: &TargetState,
        desired: &TargetState,
    ) {
        if !self.approach_enabled {
            return;
        }
        let stage = self.current.stage();
        // From the hand: where the command was (a stage's own law may hold it well away from
        // the hand: the patient's push in force training, a low stiffness along the path) is
        // kept as a force that fades out over the ramp.
        let from_m = tip_m;
        let to_m = self.entry_point(stage, from_m, line_target, desired);
        let under_way = self.approach.take();
        if let Some(a) = under_way {
            self.push_approach_change(ApproachChange::Ended { t_secs, approach: a, completed: false });
        }
        if under_way.is_none() && (to_m - from_m).norm() <= crate::control::approach::APPROACH_MIN_DISTANCE_M {
            return;
        }
        if self.first_tick {
            // The session starts here: the command starts at the hand, with the stage's
            // stiffness (there is no stage to blend from).
            self.last_command = Command { position_m: from_m, velocity_m_per_s: Vec2::zeros() };
            self.last_terms = self.stage_terms(stage);
            self.command_velocity_m_per_s.reset(Vec2::zeros());
        }
        let approach = Approach::plan(stage, from_m, to_m, self.approach_speed_m_per_s, self.ramp_secs);
        self.approach_terms = (self.last_terms, StageRamp::start(self.ramp_secs));
        let gap = self.last_command.position_m - tip_m;
        let u = self.movement_dir;
        self.approach_gap_m = Vec2::new(gap.dot(&u), gap.dot(&u.perp_ccw()));
        // The approach owns the command now: the stage left no longer blends in.
        self.transition = None;
        self.approach = Some(approach);
        self.push_approach_change(ApproachChange::Started { t_secs, approach });
    }

    /// One tick of the approach: the command on its minimum-jerk path, the stage terms
    /// blending in over the ramp; at its end the stage's own course starts there.
    pub(super) fn approach_step(
        &mut self,
        t_secs: f64,
        mut a: Approach,
        (tip_m, tip_velocity_m_per_s): (Vec2, Vec2),
        dt_secs: f64,
    ) -> (Command, StageTerms, f64) {
        a.advance(dt_secs);
        let (mut position_m, mut velocity_m_per_s) = a.state();
        let u = self.movement_dir;
        let n = u.perp_ccw();
        if self.current.stage() == Stage::Resistive {
            // Resistive's law: the command follows the hand along the path (the load is the
            // therapist's resistance alone); only across it is the path approached.
            position_m = u * tip_m.dot(&u) + n * position_m.dot(&n);
            velocity_m_per_s = u * tip_velocity_m_per_s.dot(&u) + n * velocity_m_per_s.dot(&n);
        }
        let (from_terms, mut ramp) = self.approach_terms;
        let w = ramp.advance(dt_secs);
        self.approach_terms.1 = ramp;
        let terms = from_terms.lerp(self.stage_terms(self.current.stage()), w);
        // The force the command's gap from the hand made when the approach began,
        // (k_old + k_mech)·gap along and across the path, fades out with the ramp: the command
        // is set off from the approach's path by that force over the stiffness of the moment.
        let k_mech = self.mech_stiffness_n_per_m;
        let along = |k_old: f64, k_now: f64, gap: f64| {
            let (old, now) = (k_old + k_mech, k_now + k_mech);
            if now > 1e-9 { gap * (old / now) * (1.0 - w) } else { gap * (1.0 - w) }
        };
        let gap = self.approach_gap_m;
        let off_move = along(from_terms.movement_n_per_m, terms.movement_n_per_m, gap.x);
        let off_cross = along(from_terms.cross_n_per_m, terms.cross_n_per_m, gap.y);
        let offset = u * off_move + n * off_cross;
        let position_m = position_m + offset;
        if a.is_done() {
            self.approach = None;
            self.current = CommandGenerator::new(self.current.stage(), a.to_m);
            self.push_approach_change(ApproachChange::Ended { t_secs, approach: a, completed: true });
        } else {
            self.approach = Some(a);
        }
        (Command { position_m, velocity_m_per_s }, terms, w)
    }

    pub(super) fn push_approach_change(&mut self, change: ApproachChange) {
        // Two slots: an end and a start between two takes. Should a caller never take them,
        // the oldest is overwritten.
        if let Some(slot) = self.approach_changes.iter_mut().find(|c| c.is_none()) {
            *slot = Some(change);
        } else {
            self.approach_changes = [self.approach_changes[1], Some(change)];
        }
    }

    /// The approaches started and ended since the last call, oldest first.
    pub fn take_approach_changes(&mut self) -> [Option<ApproachChange>; 2] {
        std::mem::take(&mut self.approach_changes)
    }

    /// The approach under way.
    #[must_use]
    pub const fn approach(&self) -> Option<&Approach> {
        self.approach.as_ref()
    }
}
