//! The controller's settings, changed between ticks or live by the therapist, and what it
//! reports of them.

use super::Controller;
use crate::config::{CommandParams, ForceTraining, LawError};
use crate::model::impedance::perturbation::PerturbationPlan;
use crate::model::stage::{DirectionalStiffness, Stage, StageStiffnessTable};
use crate::model::trajectory::Trajectory;

impl Controller {
    /// Sets the mechanical stiffness (open-loop co-contraction), N/m.
    pub const fn set_mech_stiffness(&mut self, n_per_m: f64) {
        self.mech_stiffness_n_per_m = n_per_m;
    }

    /// Sets one stage's control stiffness.
    pub const fn set_stage_stiffness(&mut self, stage: Stage, s: DirectionalStiffness) {
        *self.stage_stiffness.get_mut(stage) = s;
    }

    /// Sets command creation parameters (`v_max`, dead band, law, force filter).
    pub const fn set_command_params(&mut self, p: CommandParams) {
        self.command_params = p;
        self.filtered_force_n.set_cutoff_hz(p.force_filter_hz);
    }

    /// Sets the force-training stage's path, desired force and hybrid law. A desired force
    /// above the cap (2/3 of the supervisor's force limit) or an invalid value is refused and
    /// nothing changes.
    ///
    /// # Errors
    /// Why it was refused.
    pub fn set_force_training(&mut self, ft: ForceTraining) -> Result<(), LawError> {
        ft.check(self.force_limit_n)?;
        self.force_training = ft;
        // A moved circle is approached like a change of stage.
        if self.current.stage() == Stage::ForceTraining {
            self.approach_check = true;
        }
        Ok(())
    }

    /// Adds the impedance assessment's pulses to the target (`None`: none). Meant for a held
    /// posture (a path of zero amplitude) in the passive stage, whose command is the target:
    /// the robot then moves the hand out and back in eight directions with its stiffness.
    pub const fn set_perturbation(&mut self, plan: Option<PerturbationPlan>) {
        self.perturbation = plan;
    }

    /// Sets adaptive damping (live: its viscosity follows from the next tick).
    ///
    /// # Errors
    /// A law whose smallest ζ needs a negative robot damping (refused, the old one kept).
    pub fn set_adaptive_damping(&mut self, a: crate::config::AdaptiveDamping) -> Result<(), LawError> {
        a.check_feasible(0.0)?;
        self.adaptive = a;
        Ok(())
    }

    /// Adaptive damping as set.
    #[must_use]
    pub const fn adaptive_damping(&self) -> &crate::config::AdaptiveDamping {
        &self.adaptive
    }

    /// Adaptive damping's robot viscosity along the path in the last tick, active and
    /// resistive, N·s/m (`None`: off).
    #[must_use]
    pub const fn adaptive_damping_ns_per_m(&self) -> Option<(f64, f64)> {
        self.adaptive_ns_per_m
    }

    /// The force-training settings in force.
    #[must_use]
    pub const fn force_training(&self) -> &ForceTraining {
        &self.force_training
    }

    /// Pauses (`true`) or resumes the exercise: while paused the target stops where it is and
    /// the command holds still (with the stage's stiffness); on resume both carry on from there.
    pub const fn set_paused(&mut self, paused: bool) {
        self.held = paused;
    }

    /// Whether the exercise is paused.
    #[must_use]
    pub const fn paused(&self) -> bool {
        self.held
    }

    /// The mechanical stiffness in force, N/m.
    #[must_use]
    pub const fn mech_stiffness_n_per_m(&self) -> f64 {
        self.mech_stiffness_n_per_m
    }

    /// The stage stiffness table in force.
    #[must_use]
    pub const fn stage_stiffness(&self) -> &StageStiffnessTable {
        &self.stage_stiffness
    }

    /// The command creation parameters in force.
    #[must_use]
    pub const fn command_params(&self) -> &CommandParams {
        &self.command_params
    }

    /// The target trajectory.
    #[must_use]
    pub const fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }
}
