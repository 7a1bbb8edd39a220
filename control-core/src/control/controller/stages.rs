//! Changing stage: the stage's terms, the bumpless ramp from the stage left to the stage
//! entered, and a restart from where the arm is.

use super::{Controller, StageTerms, Transition};
use crate::config::CommandParams;
use crate::control::approach::ApproachChange;
use crate::control::command::{Command, CommandGenerator, CommandInputs};
use crate::model::math::Vec2;
use crate::model::stage::{Stage, StageRamp};

impl Controller {
    /// Starts a bumpless change to `stage`: both the new command and the stiffness ramp in
    /// over the protocol's ramp time; the new command starts where the old one is.
    ///
    /// A change during a ramp starts a new ramp from where the blend is: the command and the
    /// stage terms of the last tick. Asking again for the stage being moved to changes nothing.
    pub fn set_stage(&mut self, stage: Stage) {
        if stage == self.current.stage() {
            return;
        }
        let from = self.current;
        self.current = CommandGenerator::new(stage, self.last_command.position_m);
        self.transition = Some(Transition {
            from,
            offset: None,
            from_terms: self.last_terms,
            ramp: StageRamp::start(self.ramp_secs),
        });
        self.approach_check = true;
    }

    /// Restarts the control after a safety trip, bumplessly from the arm's present tip
    /// `tip_m` (with `force_n` on the handle): the stage's command starts there and joins the
    /// stage's own course over the ramp time (in passive, the target shifted by the distance
    /// to it, the shift fading out), the control stiffness and the resistive load ramp in from
    /// zero (the compliant safe state) over the same time, and the filters forget the motion
    /// they did not see while tripped — a stale last tip would read as a velocity spike and the
    /// damping would turn it into a force spike.
    pub fn restart_from(&mut self, tip_m: Vec2, force_n: Vec2) {
        let stage = self.current.stage();
        self.current = CommandGenerator::new(stage, tip_m);
        self.last_command = Command { position_m: tip_m, velocity_m_per_s: Vec2::zeros() };
        self.transition = Some(Transition {
            from: CommandGenerator::new(stage, tip_m),
            offset: None,
            from_terms: StageTerms::default(),
            ramp: StageRamp::start(self.ramp_secs),
        });
        self.last_terms = StageTerms::default();
        self.last_tip_m = None;
        self.tip_velocity_m_per_s.reset(Vec2::zeros());
        self.command_velocity_m_per_s.reset(Vec2::zeros());
        self.load_velocity_m_per_s.reset(Vec2::zeros());
        self.filtered_force_n.reset(if force_n.x.is_finite() && force_n.y.is_finite() {
            force_n
        } else {
            Vec2::zeros()
        });
        self.last_q_cmd = None;
        // The trip cut any approach short; from the arm's tip, the stage's path is approached
        // anew (the stiffness ramps in from zero over it).
        if let Some(a) = self.approach.take() {
            self.push_approach_change(ApproachChange::Ended {
                t_secs: self.last_t_secs,
                approach: a,
                completed: false,
            });
        }
        self.approach_check = true;
    }

    /// What a stage asks of the feedback: its stiffness along and across the path and the
    /// weight of the resistive load.
    pub(super) fn stage_terms(&self, stage: Stage) -> StageTerms {
        let k = self.stage_stiffness.get(stage);
        let load = if stage == Stage::Resistive { 1.0 } else { 0.0 };
        StageTerms { movement_n_per_m: k.movement_n_per_m, cross_n_per_m: k.cross_n_per_m, load }
    }

    /// The command, stage terms and blend of this tick when not paused: the stage's command
    /// generator, blended with the previous stage's during a ramp.
    pub(super) fn next_command(
        &mut self,
        params: &CommandParams,
        cmd_in: &CommandInputs,
        dt_secs: f64,
    ) -> (Command, StageTerms, f64) {
        let new_cmd = self.current.update(params, cmd_in, dt_secs);
        let new_terms = self.stage_terms(self.current.stage());
        let (command, terms, blend) = match self.transition {
            None => (new_cmd, new_terms, 1.0),
            Some(mut tr) => {
                let w = tr.ramp.advance(dt_secs);
                // Leaving force training, its desired force fades out with the ramp.
                let from_in = CommandInputs { desired_force_n: cmd_in.desired_force_n * (1.0 - w), ..*cmd_in };
                let old_cmd = tr.from.update(params, &from_in, dt_secs);
                let last = self.last_command;
                let offset = *tr.offset.get_or_insert(Command {
                    position_m: last.position_m - old_cmd.position_m,
                    velocity_m_per_s: last.velocity_m_per_s - old_cmd.velocity_m_per_s,
                });
                let old_terms = tr.from_terms;
                self.transition = Some(tr);
                let cmd = Command {
                    position_m: (old_cmd.position_m + offset.position_m) * (1.0 - w) + new_cmd.position_m * w,
                    velocity_m_per_s: (old_cmd.velocity_m_per_s + offset.velocity_m_per_s) * (1.0 - w)
                        + new_cmd.velocity_m_per_s * w,
                };
                (cmd, old_terms.lerp(new_terms, w), w)
            }
        };
        if self.transition.is_some_and(|t| t.ramp.is_done()) {
            self.transition = None;
            // The finished stage now owns the command: carry on from the blended value.
            self.current.settle_at(command.position_m);
        }
        (command, terms, blend)
    }
}
