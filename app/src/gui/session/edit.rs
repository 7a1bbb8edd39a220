//! The session's edited settings: the live ones (stiffness, mechanical stiffness, `v_max`,
//! dead band, adaptive damping, force training's law) reach the control loop at once and are
//! recorded as events; the path, force training's circle, the reach, the duration and the
//! virtual patient apply to the next session. A setting that fails its check is refused with
//! the reason, never clamped.

use super::Session;
use crate::gui::action::{Applies, Edit};
use crate::gui::notice::{Outcome, refuse};
use control_core::runtime::RuntimeCommand;

impl Session {
    /// Applies an edited setting.
    ///
    /// # Errors
    /// A setting that fails its check (the muscles cannot realise it, infeasible, over a cap).
    pub fn edit(&mut self, e: Edit) -> Outcome {
        let p = &mut self.protocol;
        match e {
            Edit::StageStiffness(stage, s) => {
                *p.stage_stiffness.get_mut(stage) = s;
                self.send(RuntimeCommand::SetStageStiffness(stage, s));
            }
            Edit::MechStiffness(k) => {
                if let Err(e) = control_core::session::runner::check_path(&self.cfg.robot, &p.trajectory, k) {
                    return refuse(format!("Mechanical stiffness {k:.0} N/m refused: {e}"));
                }
                p.mech_stiffness_n_per_m = k;
                self.send(RuntimeCommand::SetMechStiffness(k));
            }
            Edit::Command(c) => {
                p.command = c;
                self.send(RuntimeCommand::SetCommandParams(c));
            }
            Edit::AdaptiveDamping(a) => {
                if let Err(e) = a.check_feasible(0.0) {
                    return refuse(format!("Adaptive damping refused: {e}"));
                }
                p.adaptive_damping = a;
                self.send(RuntimeCommand::SetAdaptiveDamping(a));
            }
            Edit::ForceTraining(ft, applies) => return self.set_force_training(ft, applies),
            Edit::Reach(r) => {
                if let Err(e) = r.check_feasible() {
                    return refuse(format!("Reach refused: {e}"));
                }
                p.reach = r;
            }
            Edit::Trajectory(tr) => p.trajectory = tr,
            Edit::DurationSecs(d) => self.duration_secs = d,
            Edit::VirtualPatient(name) => self.patient = name,
        }
        Ok(())
    }

    /// Takes an edited force training when it passes its check (a desired force above the cap —
    /// 2/3 of the supervisor's force limit — is refused with the reason, not clamped); a live
    /// edit also reaches the running loop, which records it.
    fn set_force_training(&mut self, ft: control_core::config::ForceTraining, applies: Applies) -> Outcome {
        if ft == self.protocol.force_training {
            return Ok(());
        }
        if let Err(e) = ft.check(self.cfg.robot.safety.force_limit_n) {
            return refuse(format!("Force training setting refused: {e}"));
        }
        self.protocol.force_training = ft;
        if applies == Applies::Live {
            self.send(RuntimeCommand::SetForceLaw { desired_force: ft.desired_force, hybrid: ft.hybrid });
        }
        Ok(())
    }
}
