//! The Cartesian feedback of a tick: the tip's velocity, and the stiffness, damping and
//! resistive load that make the feedback force.

use super::{Controller, FeedbackTerms, StageTerms};
use crate::control::command::Command;
use crate::model::math::{Mat2, Mat2Ext, Vec2};

impl Controller {
    /// The tip velocity from the difference to the last tip, low-passed (unchanged on the first
    /// tick, which has no last tip), m/s.
    pub(super) fn tip_velocity(&mut self, tip: Vec2, dt_secs: f64) -> Vec2 {
        if let Some(last) = self.last_tip_m {
            let raw = (tip - last) * (1.0 / dt_secs);
            self.tip_velocity_m_per_s.update(raw, dt_secs);
        }
        self.last_tip_m = Some(tip);
        self.tip_velocity_m_per_s.value()
    }

    /// The Cartesian feedback of this tick: control stiffness and damping in the path frame on
    /// the error to the command, plus the resistive load.
    pub(super) fn feedback_terms(
        &mut self,
        terms: &StageTerms,
        command: &Command,
        tip: Vec2,
        vel: Vec2,
        dt_secs: f64,
    ) -> FeedbackTerms {
        // The relay of eq. 12 makes the command velocity jump; smooth it before it meets the
        // damping so the jumps do not become force steps.
        let command_velocity = self.command_velocity_m_per_s.update(command.velocity_m_per_s, dt_secs);

        let u = self.movement_dir;
        let k_mech = self.mech_stiffness_n_per_m;
        let zeta2 = 2.0 * self.feedback.damping_ratio;
        let m = self.feedback.nominal_mass_kg;
        let d_move = zeta2 * (m * (terms.movement_n_per_m + k_mech)).sqrt();
        let d_cross = zeta2 * (m * (terms.cross_n_per_m + k_mech)).sqrt();
        let frame = self.path_frame;
        // R diag Rᵀ, R = the path frame.
        let k_ctrl = frame.transpose().congruence(Mat2::diag(terms.movement_n_per_m, terms.cross_n_per_m));
        let d_ctrl = frame.transpose().congruence(Mat2::diag(d_move, d_cross));
        let along = (tip - self.trajectory.centre_m).dot(&u);
        // The viscous load acts on a smoothed velocity: the encoders' quantization would
        // otherwise turn into force noise.
        let load_velocity = self.load_velocity_m_per_s.update(vel, dt_secs);
        let viscous = self.adaptive_ns_per_m.map_or(self.resistive.viscous_ns_per_m, |(_, resistive)| resistive);
        let resistive_force =
            u * (-terms.load * (viscous * load_velocity.dot(&u) + self.resistive.elastic_n_per_m * along));
        let feedback = k_ctrl * (command.position_m - tip) + d_ctrl * (command_velocity - vel) + resistive_force;
        FeedbackTerms {
            control_stiffness_n_per_m: k_ctrl,
            control_damping_ns_per_m: d_ctrl,
            resistive_force_n: resistive_force,
            feedback_force_n: feedback,
        }
    }
}
