//! The workspace view: the robot seen from above, in millimetres with a grid, the workspace
//! boundary, the path with its movement and cross directions, both links and joints, the
//! target, the arm cursor with its trail, the commanded (solid) and mechanical (dashed)
//! stiffness ellipses at the tip and the measured handle force as an arrow.
//!
//! World coordinates are metres with x to the right and y away from the patient (up on the
//! screen); the shoulder is at the origin.

use super::theme;
use control_core::Vec2;
use control_core::config::{RobotConfig, Workspace};
use control_core::model::kinematics::JointAngles;
use control_core::model::math::{Mat2, Mat2Ext, Vec2Ext};
use control_core::model::stiffness::StiffnessEllipse;
use control_core::model::trajectory::Trajectory;
use egui::{Color32, Pos2, Rect, Shape, Stroke, pos2, vec2};

/// Stiffness ellipse scale: this many metres of semi-axis per N/m.
pub const ELLIPSE_M_PER_N_PER_M: f64 = 0.0002;
/// Stiffness ellipse scale in force training and reach, whose stiffness is 1000 N/m (at the
/// other stages' scale a 200 mm circle over half the workspace), and of any commanded
/// stiffness above [`STIFF_COMMAND_N_PER_M`]: 100 N/m = 5 mm.
pub const FORCE_TRAINING_ELLIPSE_M_PER_N_PER_M: f64 = 0.00005;
/// A commanded stiffness above this (any entry), N/m, is drawn at the fine scale.
pub const STIFF_COMMAND_N_PER_M: f64 = 500.0;
/// Force arrow scale: metres of arrow per newton.
pub const ARROW_M_PER_N: f64 = 0.02;

/// Force arrow scale in force training, whose forces are tens of newtons: metres per newton
/// (30 N = 120 mm).
pub const FORCE_TRAINING_ARROW_M_PER_N: f64 = 0.004;

/// Longest force arrow drawn, m (7.5 N at the scale; a longer force is drawn this long and
/// thicker, so a force spike does not cover the view).
pub const ARROW_MAX_M: f64 = 0.15;

/// What the view shows at one instant.
#[derive(Clone, Debug, Default)]
pub struct WorkspaceScene {
    /// Joint angles of the arm.
    pub joints: JointAngles,
    /// Target position, m.
    pub target_m: Vec2,
    /// Tip (handle) position, m.
    pub tip_m: Vec2,
    /// Recent tip positions, oldest first, m.
    pub trail_m: Vec<Vec2>,
    /// Commanded control stiffness, N/m.
    pub commanded_n_per_m: Mat2,
    /// Mechanical stiffness, N/m (isotropic).
    pub mech_n_per_m: f64,
    /// Measured handle force, N.
    pub force_n: Vec2,
    /// Force training: the desired force `F_d` (drawn as a second arrow at the hand) and the
    /// circle the hand follows; `None` in the other stages.
    pub force_training: Option<(Vec2, control_core::model::trajectory::CirclePath)>,
    /// The patient's assessed stiffness and the posture it was measured at (seed 002), drawn
    /// as a second ellipse beside the robot's.
    pub patient_stiffness: Option<(Vec2, Mat2)>,
    /// Whether there is an arm to draw yet.
    pub live: bool,
}

/// Maps world metres to screen points, y flipped.
#[derive(Clone, Copy, Debug)]
pub struct View {
    origin: Pos2,
    px_per_m: f32,
    world_min: Vec2,
}

impl View {
    /// The largest square-pixel view of `world` (min, max) centred in `rect`.
    #[must_use]
    pub fn fit(rect: Rect, world_min: Vec2, world_max: Vec2) -> Self {
        let span = world_max - world_min;
        let px_per_m = (f64::from(rect.width()) / span.x).min(f64::from(rect.height()) / span.y) as f32;
        let used = vec2(span.x as f32 * px_per_m, span.y as f32 * px_per_m);
        let origin = rect.center() - used / 2.0;
        Self { origin: pos2(origin.x, origin.y + used.y), px_per_m, world_min }
    }

    /// Screen point of a world point.
    #[must_use]
    pub fn to_screen(&self, p: Vec2) -> Pos2 {
        let d = p - self.world_min;
        pos2(self.origin.x + d.x as f32 * self.px_per_m, self.origin.y - d.y as f32 * self.px_per_m)
    }

    /// Screen length of `m` metres.
    #[must_use]
    pub fn len(&self, m: f64) -> f32 {
        m as f32 * self.px_per_m
    }
}

/// The region shown: the workspace boundary, the shoulder and the elbow at rest, with a margin.
#[must_use]
pub fn world_bounds(robot: &RobotConfig) -> (Vec2, Vec2) {
    let w: &Workspace = &robot.safety.workspace;
    let margin = 0.03;
    let elbow = robot
        .arm
        .inverse(robot.rest_tip_m, robot.elbow, robot.singularity_margin)
        .map_or(Vec2::zeros(), |q| robot.arm.elbow(q));
    (
        // The elbow swings below its rest position as the hand moves: twice the margin there.
        Vec2::new(w.x_min_m.min(0.0).min(elbow.x) - margin, w.y_min_m.min(0.0).min(elbow.y) - 2.0 * margin),
        Vec2::new(w.x_max_m.max(0.0).max(elbow.x) + margin, w.y_max_m.max(0.0).max(elbow.y) + margin),
    )
}

/// Draws the scene into `rect`.
pub fn workspace_ui(ui: &mut egui::Ui, rect: Rect, robot: &RobotConfig, path: &Trajectory, scene: &WorkspaceScene) {
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, Color32::WHITE);
    let (lo, hi) = world_bounds(robot);
    let view = View::fit(rect.shrink(8.0), lo, hi);
    grid(&painter, &view, lo, hi);
    boundary(&painter, &view, &robot.safety.workspace);
    match &scene.force_training {
        Some((_, circle)) => circle_ui(&painter, &view, circle),
        None => path_ui(&painter, &view, path),
    }
    let stiff =
        scene.force_training.is_some() || scene.commanded_n_per_m.iter().any(|k| k.abs() > STIFF_COMMAND_N_PER_M);
    legend(&painter, rect, scene.force_training.is_some(), stiff);
    if let Some((posture, k)) = scene.patient_stiffness {
        let pen = Pen(Stroke::new(2.5, theme::PATIENT_STIFFNESS), Line::Dashed);
        ellipse(&painter, &view, posture, k, ELLIPSE_M_PER_N_PER_M, pen);
        let at = view.to_screen(posture) + vec2(12.0, -12.0);
        let font = egui::FontId::proportional(13.0);
        painter.text(
            at,
            egui::Align2::LEFT_BOTTOM,
            "patient (assessed), 100 N/m = 20 mm",
            font,
            theme::PATIENT_STIFFNESS,
        );
    }
    if !scene.live {
        return;
    }
    arm(&painter, &view, robot, scene.joints);
    let target = view.to_screen(scene.target_m);
    painter.circle_stroke(target, 11.0, Stroke::new(3.0, theme::TARGET));
    painter.line_segment([target - vec2(15.0, 0.0), target + vec2(15.0, 0.0)], Stroke::new(2.0, theme::TARGET));
    painter.line_segment([target - vec2(0.0, 15.0), target + vec2(0.0, 15.0)], Stroke::new(2.0, theme::TARGET));
    let trail: Vec<Pos2> = scene.trail_m.iter().map(|p| view.to_screen(*p)).collect();
    painter.add(Shape::line(trail, Stroke::new(2.0, theme::CURSOR.gamma_multiply(0.45))));
    let tip = view.to_screen(scene.tip_m);
    let k_scale = if stiff { FORCE_TRAINING_ELLIPSE_M_PER_N_PER_M } else { ELLIPSE_M_PER_N_PER_M };
    let commanded = Pen(Stroke::new(2.5, theme::COMMANDED), Line::Solid);
    ellipse(&painter, &view, scene.tip_m, scene.commanded_n_per_m, k_scale, commanded);
    let mech = Mat2::diag(scene.mech_n_per_m, scene.mech_n_per_m);
    ellipse(&painter, &view, scene.tip_m, mech, k_scale, Pen(Stroke::new(2.0, theme::MECHANICAL), Line::Dashed));
    painter.circle_filled(tip, 8.0, theme::CURSOR);
    painter.circle_stroke(tip, 8.0, Stroke::new(2.0, Color32::WHITE));
    let scale = if scene.force_training.is_some() { FORCE_TRAINING_ARROW_M_PER_N } else { ARROW_M_PER_N };
    if let Some((desired, _)) = scene.force_training {
        force_arrow(&painter, &view, tip, desired * scale, theme::DESIRED_FORCE);
    }
    force_arrow(&painter, &view, tip, scene.force_n * scale, theme::FORCE);
}

/// An arrow of `f_m` (already scaled to metres) from `from`, at most [`ARROW_MAX_M`] long (and
/// thicker when cut short).
fn force_arrow(painter: &egui::Painter, view: &View, from: Pos2, f_m: Vec2, color: Color32) {
    let len = f_m.norm();
    if len > 1e-4 && len.is_finite() {
        let (f, width) = if len > ARROW_MAX_M { (f_m * (ARROW_MAX_M / len), 5.0) } else { (f_m, 3.0) };
        painter.arrow(from, vec2(view.len(f.x), -view.len(f.y)), Stroke::new(width, color));
    }
}

/// Force training's desired path: the circle, dashed.
fn circle_ui(painter: &egui::Painter, view: &View, c: &control_core::model::trajectory::CirclePath) {
    let points: Vec<Pos2> =
        (0..=96).map(|i| view.to_screen(c.point(std::f64::consts::TAU * f64::from(i) / 96.0))).collect();
    painter.extend(Shape::dashed_line(&points, Stroke::new(1.5, theme::TARGET), 6.0, 4.0));
}

fn grid(painter: &egui::Painter, view: &View, lo: Vec2, hi: Vec2) {
    let font = egui::FontId::proportional(12.0);
    // Lines every 10 mm, stronger and labelled every 50 mm; x lines first, then y (whose 0
    // label would sit on the x labels).
    for vertical in [true, false] {
        let (from, to) = if vertical { (lo.x, hi.x) } else { (lo.y, hi.y) };
        for i in ((from * 100.0).ceil() as i32)..=((to * 100.0).floor() as i32) {
            let v = f64::from(i) / 100.0;
            let major = i % 5 == 0;
            let (a, b) = if vertical {
                (view.to_screen(Vec2::new(v, lo.y)), view.to_screen(Vec2::new(v, hi.y)))
            } else {
                (view.to_screen(Vec2::new(lo.x, v)), view.to_screen(Vec2::new(hi.x, v)))
            };
            painter.line_segment([a, b], Stroke::new(1.0, if major { theme::GRID_MAJOR } else { theme::GRID }));
            if major && (vertical || i != 0) {
                let label = format!("{}", i * 10);
                painter.text(a + vec2(2.0, -2.0), egui::Align2::LEFT_BOTTOM, label, font.clone(), theme::LINK);
            }
        }
    }
    painter.text(
        view.to_screen(Vec2::new(hi.x, lo.y)) + vec2(-4.0, -4.0),
        egui::Align2::RIGHT_BOTTOM,
        "mm",
        font,
        theme::LINK,
    );
}

fn boundary(painter: &egui::Painter, view: &View, w: &Workspace) {
    let a = view.to_screen(Vec2::new(w.x_min_m, w.y_max_m));
    let b = view.to_screen(Vec2::new(w.x_max_m, w.y_min_m));
    painter.rect_stroke(Rect::from_two_pos(a, b), 0.0, Stroke::new(2.0, theme::INK), egui::StrokeKind::Middle);
    painter.text(
        a + vec2(4.0, 4.0),
        egui::Align2::LEFT_TOP,
        "workspace limit",
        egui::FontId::proportional(13.0),
        theme::INK,
    );
}

fn path_ui(painter: &egui::Painter, view: &View, path: &Trajectory) {
    let u = path.movement_dir();
    let n = u.perp_ccw();
    let c = path.centre_m;
    let (a, b) = (c - u * path.amplitude_m, c + u * path.amplitude_m);
    let dashes = Shape::dashed_line(&[view.to_screen(a), view.to_screen(b)], Stroke::new(1.5, theme::TARGET), 6.0, 4.0);
    painter.extend(dashes);
    // Movement (along the path) and cross directions, labelled, off to the side of the path.
    let base = c + n * 0.06 - u * path.amplitude_m;
    let font = egui::FontId::proportional(13.0);
    let s = view.to_screen(base);
    let mv = u * 0.03;
    let cr = n * 0.02;
    painter.arrow(s, vec2(view.len(mv.x), -view.len(mv.y)), Stroke::new(2.0, theme::LINK));
    painter.arrow(s, vec2(view.len(cr.x), -view.len(cr.y)), Stroke::new(2.0, theme::LINK));
    painter.text(view.to_screen(base + u * 0.034), egui::Align2::CENTER_BOTTOM, "movement", font.clone(), theme::LINK);
    painter.text(view.to_screen(base + n * 0.032), egui::Align2::CENTER_CENTER, "cross", font, theme::LINK);
}

fn arm(painter: &egui::Painter, view: &View, robot: &RobotConfig, q: JointAngles) {
    let shoulder = view.to_screen(Vec2::zeros());
    let elbow = view.to_screen(robot.arm.elbow(q));
    let tip = view.to_screen(robot.arm.forward(q));
    let stroke = Stroke::new(7.0, theme::LINK);
    painter.line_segment([shoulder, elbow], stroke);
    painter.line_segment([elbow, tip], stroke);
    for j in [shoulder, elbow] {
        painter.circle_filled(j, 7.0, Color32::WHITE);
        painter.circle_stroke(j, 7.0, Stroke::new(2.5, theme::INK));
    }
}

/// How a line is drawn: colour never carries meaning alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Line {
    /// A solid line (the commanded stiffness).
    Solid,
    /// A dashed line (the mechanical and the patient's stiffness).
    Dashed,
}

/// A stroke and how it is drawn.
#[derive(Clone, Copy, Debug)]
struct Pen(Stroke, Line);

/// The stiffness ellipse of `k` at `centre`: semi-axes along the eigenvectors, proportional to
/// the eigenvalues (`m_per_n_per_m`).
fn ellipse(painter: &egui::Painter, view: &View, centre: Vec2, k: Mat2, m_per_n_per_m: f64, Pen(stroke, line): Pen) {
    let pts = ellipse_points(centre, k, m_per_n_per_m, 64).into_iter().map(|p| view.to_screen(p)).collect::<Vec<_>>();
    if pts.is_empty() {
        return;
    }
    if line == Line::Dashed {
        painter.extend(Shape::dashed_line(&pts, stroke, 5.0, 4.0));
    } else {
        painter.add(Shape::closed_line(pts, stroke));
    }
}

/// Points on the stiffness ellipse of `k` around `centre` (none for a non-positive `k`).
#[must_use]
pub fn ellipse_points(centre: Vec2, k: Mat2, m_per_n_per_m: f64, n: usize) -> Vec<Vec2> {
    StiffnessEllipse::of(k).outline(m_per_n_per_m, n).into_iter().map(|p| centre + p).collect()
}

fn legend(painter: &egui::Painter, rect: Rect, force_training: bool, stiff: bool) {
    let font = egui::FontId::proportional(13.0);
    let height = if force_training { 106.0 } else { 90.0 };
    let box_rect = Rect::from_min_size(pos2(rect.right() - 330.0, rect.bottom() - height - 8.0), vec2(322.0, height));
    painter.rect_filled(box_rect, 4.0, Color32::from_white_alpha(235));
    painter.rect_stroke(box_rect, 4.0, Stroke::new(1.0, theme::GRID_MAJOR), egui::StrokeKind::Inside);
    let mut y = box_rect.top() + 12.0;
    let x = box_rect.left() + 10.0;
    let rows: [(&str, Color32, Line); 4] = [
        ("target (ring)", theme::TARGET, Line::Solid),
        ("hand (disc), trail of 4 s", theme::CURSOR, Line::Solid),
        (
            if stiff {
                "commanded stiffness (solid), 100 N/m = 5 mm"
            } else {
                "commanded stiffness (solid), 100 N/m = 20 mm"
            },
            theme::COMMANDED,
            Line::Solid,
        ),
        ("mechanical stiffness (dashed)", theme::MECHANICAL, Line::Dashed),
    ];
    for (text, color, line) in rows {
        let a = pos2(x, y);
        let b = pos2(x + 24.0, y);
        if line == Line::Dashed {
            painter.extend(Shape::dashed_line(&[a, b], Stroke::new(2.0, color), 5.0, 3.0));
        } else {
            painter.line_segment([a, b], Stroke::new(2.5, color));
        }
        painter.text(pos2(x + 30.0, y), egui::Align2::LEFT_CENTER, text, font.clone(), theme::INK);
        y += 16.0;
    }
    painter.arrow(pos2(x, y), vec2(24.0, 0.0), Stroke::new(2.5, theme::FORCE));
    let force_text = if force_training {
        "handle force, 10 N = 40 mm (longest 37.5 N)"
    } else {
        "handle force, 1 N = 20 mm (longest 7.5 N)"
    };
    painter.text(pos2(x + 30.0, y), egui::Align2::LEFT_CENTER, force_text, font.clone(), theme::INK);
    if force_training {
        y += 16.0;
        painter.arrow(pos2(x, y), vec2(24.0, 0.0), Stroke::new(2.5, theme::DESIRED_FORCE));
        painter.text(pos2(x + 30.0, y), egui::Align2::LEFT_CENTER, "desired force F_d (same scale)", font, theme::INK);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_view_keeps_y_up_and_square_pixels() {
        let v = View::fit(Rect::from_min_size(pos2(0.0, 0.0), vec2(200.0, 100.0)), Vec2::zeros(), Vec2::new(1.0, 1.0));
        // 100 px per metre (the height limits), centred horizontally.
        let o = v.to_screen(Vec2::zeros());
        let up = v.to_screen(Vec2::new(0.0, 1.0));
        assert!((o.x - 50.0).abs() < 1e-4 && (o.y - 100.0).abs() < 1e-4, "{o:?}");
        assert!((up.y - 0.0).abs() < 1e-4, "y grows upward on screen: {up:?}");
        assert!((v.len(0.5) - 50.0).abs() < 1e-4);
    }

    #[test]
    fn the_ellipse_points_along_the_stiff_direction() {
        // 400 N/m along x, 100 N/m along y: semi-axes 80 mm and 20 mm.
        let pts = ellipse_points(Vec2::zeros(), Mat2::diag(400.0, 100.0), ELLIPSE_M_PER_N_PER_M, 4);
        assert_eq!(pts.len(), 5);
        assert!((pts[0] - Vec2::new(0.08, 0.0)).norm() < 1e-12, "{:?}", pts[0]);
        assert!((pts[1].y.abs() - 0.02).abs() < 1e-12 && pts[1].x.abs() < 1e-12, "{:?}", pts[1]);
        assert!(ellipse_points(Vec2::zeros(), Mat2::diag(-1.0, 1.0), ELLIPSE_M_PER_N_PER_M, 8).is_empty());
        assert!(
            ellipse_points(Vec2::zeros(), Mat2::diag(0.0, 0.0), ELLIPSE_M_PER_N_PER_M, 8).is_empty(),
            "vented: nothing"
        );
        // Resistive: 0 N/m along the path, 400 across: a line 160 mm long.
        let line = ellipse_points(Vec2::zeros(), Mat2::diag(0.0, 400.0), ELLIPSE_M_PER_N_PER_M, 4);
        assert!((line[0] - Vec2::new(0.0, 0.08)).norm() < 1e-12 && line[1].norm() < 1e-12, "{line:?}");
    }
}
