//! The session as it is drawn in the console's middle and side: the workspace (the arm, the
//! target, the ellipses, the forces) and the live numbers read from across the room.

use super::session::Session;
use super::theme;
use super::workspace_view::{WorkspaceScene, workspace_ui};
use control_core::model::math::{Mat2, Vec2Ext};

/// The workspace filling the central panel.
pub fn workspace_panel_ui(ui: &mut egui::Ui, s: &Session) {
    let rect = ui.available_rect_before_wrap();
    let protocol = s.protocol();
    let scene = match s.telemetry() {
        Some(t) => WorkspaceScene {
            joints: t.sample.joints,
            target_m: t.sample.target_m,
            tip_m: t.sample.tip_m,
            trail_m: s.trail().iter().copied().collect(),
            // Tripped, the muscles are vented: no stiffness to show.
            commanded_n_per_m: if t.trip.is_some() { Mat2::zeros() } else { t.control_stiffness_n_per_m },
            mech_n_per_m: if t.trip.is_some() { 0.0 } else { t.mech_stiffness_n_per_m },
            force_n: t.sample.force_n,
            force_training: (t.sample.stage == control_core::Stage::ForceTraining)
                .then_some((t.sample.desired_force_n, protocol.force_training.path)),
            patient_stiffness: patient_stiffness(s),
            live: true,
        },
        None => WorkspaceScene { patient_stiffness: patient_stiffness(s), ..WorkspaceScene::default() },
    };
    workspace_ui(ui, rect, &s.cfg().robot, &protocol.trajectory, &scene);
    ui.allocate_rect(rect, egui::Sense::hover());
}

/// The patient's stiffness to draw: in a replay the last assessment recorded up to the
/// playback time, else the latest one made in this console.
fn patient_stiffness(s: &Session) -> Option<(control_core::Vec2, Mat2)> {
    if let Some(r) = s.replay() {
        return r.session.events.iter().filter(|e| e.t_secs <= r.t_secs + 1e-9).rev().find_map(|e| match e.kind {
            control_core::session::EventKind::Assessment { posture_m, stiffness_n_per_m: k, .. } => Some((
                control_core::Vec2::new(posture_m[0], posture_m[1]),
                Mat2::new(k[0][0], k[0][1], k[1][0], k[1][1]),
            )),
            _ => None,
        });
    }
    s.assessment().map(|a| (a.posture_m, a.fit.stiffness_n_per_m))
}

/// The tracking error and the forces along and across the path, big.
pub fn live_numbers_ui(ui: &mut egui::Ui, s: &Session) {
    let (err, fm, fc) = s.telemetry().map_or((f64::NAN, f64::NAN, f64::NAN), |t| {
        let u = s.protocol().trajectory.movement_dir();
        let s = t.sample;
        ((s.tip_m - s.target_m).norm() * 1000.0, s.force_n.dot(&u), s.force_n.dot(&u.perp_ccw()))
    });
    // Rounded first, so that a small negative value does not show as "-0.0".
    let fmt = |v: f64, digits: usize| {
        let scale = 10_f64.powi(i32::try_from(digits).unwrap_or(6));
        let v = (v * scale).round() / scale + 0.0;
        if v.is_finite() { format!("{v:.digits$}") } else { "--".into() }
    };
    theme::big_value(ui, "tracking error", &fmt(err, 1), "mm");
    theme::big_value(ui, "force, movement", &fmt(fm, 1), "N");
    theme::big_value(ui, "force, cross", &fmt(fc, 1), "N");
}
