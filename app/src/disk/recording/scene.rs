//! The 3D view of format 3: 50 times a second a `foxglove.SceneUpdate` on `/tonus/scene`, which
//! Foxglove's 3D panel draws without any set-up — the robot's two links, the target, the hand,
//! the path, the commanded stiffness ellipse around the hand (a line loop) and the hand force
//! as an arrow, in the frame `robot` (metres, the shoulder at the origin, the robot's plane as
//! the ground plane). The schema is Foxglove's own, from the `foxglove` crate (compiled without
//! its live server: no async runtime next to the recorder).
//!
//! Coordinates are rounded to multiples of 2⁻¹² m (0.24 mm, below what the view shows) before
//! they are stored as the schema's doubles: their mantissas are then mostly zero bits, which
//! compress to almost nothing (the scene costs a few bytes per tick of the file).

use control_core::Mat2;
use control_core::config::Protocol;
use control_core::model::kinematics::ArmGeometry;
use control_core::model::stage::stage_stiffness_matrix;
use control_core::model::stiffness::StiffnessEllipse;
use control_core::session::{SafetyState, Sample, SessionHeader};
use control_core::{Stage, Vec2};
use foxglove::messages::{
    ArrowPrimitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    Timestamp, Vector3, line_primitive,
};

/// Scene updates per second.
pub const SCENE_HZ: f64 = 50.0;
/// The stiffness ellipse's scale: metres of semi-axis per N/m (400 N/m: 8 cm), as in the console.
const ELLIPSE_M_PER_N_PER_M: f64 = 0.0002;
/// Segments of the ellipse's outline.
const ELLIPSE_SEGMENTS: usize = 32;
/// The force arrow: metres per newton, and its longest.
const ARROW_M_PER_N: f64 = 0.02;
const ARROW_MAX_M: f64 = 0.15;

/// Makes the scene of a sample; keeps the ellipse of the stage in force, which changes only
/// with the stage.
pub struct SceneMaker {
    arm: ArmGeometry,
    protocol: Protocol,
    every_ticks: u64,
    ellipse: Option<(Stage, Vec<Point3>)>,
}

/// Foxglove's timestamp of a session time, s: the same ns as the message's `log_time`.
pub(super) fn timestamp(t_secs: f64) -> Timestamp {
    let ns = super::message::nanos(t_secs);
    Timestamp::new(u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX), (ns % 1_000_000_000) as u32)
}

/// `v` rounded to a multiple of 2⁻¹².
fn r(v: f64) -> f64 {
    const STEP: f64 = 1.0 / 4096.0;
    (v / STEP).round() * STEP
}

fn point(v: Vec2) -> Point3 {
    Point3 { x: r(v.x), y: r(v.y), z: 0.0 }
}

fn at(v: Vec2) -> Pose {
    Pose { position: Some(Vector3 { x: r(v.x), y: r(v.y), z: 0.0 }), orientation: Some(turn(0.0)) }
}

/// A rotation by `angle_rad` about z.
fn turn(angle_rad: f64) -> Quaternion {
    let half = 0.5 * angle_rad;
    Quaternion { x: 0.0, y: 0.0, z: r(half.sin()), w: r(half.cos()) }
}

const fn color(r: f64, g: f64, b: f64) -> Color {
    Color { r, g, b, a: 1.0 }
}

impl SceneMaker {
    /// For a session of `header`.
    #[must_use]
    pub fn new(header: &SessionHeader) -> Self {
        let every_ticks = (1.0 / (SCENE_HZ * header.dt_secs)).round().max(1.0) as u64;
        Self { arm: header.robot.arm, protocol: header.protocol.clone(), every_ticks, ellipse: None }
    }

    /// Whether tick `index` (from 0) gets a scene.
    #[must_use]
    pub const fn due(&self, index: u64) -> bool {
        index.is_multiple_of(self.every_ticks)
    }

    fn ellipse(&mut self, stage: Stage) -> Vec<Point3> {
        if let Some((s, points)) = &self.ellipse
            && *s == stage
        {
            return points.clone();
        }
        let p = &self.protocol;
        let k: Mat2 = stage_stiffness_matrix(p.stage_stiffness.get(stage), p.trajectory.direction_rad);
        let points: Vec<Point3> =
            StiffnessEllipse::of(k).outline(ELLIPSE_M_PER_N_PER_M, ELLIPSE_SEGMENTS).into_iter().map(point).collect();
        self.ellipse = Some((stage, points.clone()));
        points
    }

    /// The lines of the scene at sample `s`: the arm's links, the path, and (unless tripped)
    /// the commanded stiffness ellipse at the tip.
    fn lines(&mut self, s: &Sample) -> Vec<LinePrimitive> {
        let elbow = self.arm.elbow(s.joints);
        let links = LinePrimitive {
            r#type: line_primitive::Type::LineStrip.into(),
            pose: Some(at(Vec2::zeros())),
            thickness: 0.012,
            points: vec![point(Vec2::zeros()), point(elbow), point(s.tip_m)],
            color: Some(color(0.375, 0.4375, 0.5)),
            ..LinePrimitive::default()
        };
        let tr = &self.protocol.trajectory;
        let along = Vec2::new(tr.direction_rad.cos(), tr.direction_rad.sin()) * tr.amplitude_m;
        let path = LinePrimitive {
            r#type: line_primitive::Type::LineStrip.into(),
            pose: Some(at(Vec2::zeros())),
            thickness: 0.003,
            points: vec![point(tr.centre_m - along), point(tr.centre_m + along)],
            color: Some(color(0.625, 0.625, 0.625)),
            ..LinePrimitive::default()
        };
        let mut lines = vec![links, path];
        // Tripped: the muscles are vented, no stiffness is commanded.
        if s.safety == SafetyState::Ok {
            let outline = self.ellipse(s.stage);
            if !outline.is_empty() {
                lines.push(LinePrimitive {
                    r#type: line_primitive::Type::LineStrip.into(),
                    pose: Some(at(s.tip_m)),
                    thickness: 0.004,
                    points: outline,
                    color: Some(color(0.125, 0.4375, 0.875)),
                    ..LinePrimitive::default()
                });
            }
        }
        lines
    }

    /// The scene at sample `s`.
    pub fn scene(&mut self, s: &Sample) -> SceneUpdate {
        let timestamp = Some(timestamp(s.t_secs));
        let lines = self.lines(s);
        let sphere = |centre: Vec2, size: f64, c: Option<Color>| SpherePrimitive {
            pose: Some(at(centre)),
            size: Some(Vector3 { x: size, y: size, z: size }),
            color: c,
        };
        let spheres = vec![
            sphere(s.target_m, 0.018, Some(color(1.0, 0.5625, 0.125))),
            sphere(s.tip_m, 0.025, Some(color(0.125, 0.4375, 0.875))),
        ];
        let arrows = force_arrow(s);
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![SceneEntity {
                timestamp,
                frame_id: "robot".into(),
                id: "arm".into(),
                lines,
                spheres,
                arrows,
                ..SceneEntity::default()
            }],
        }
    }
}

/// The arrow of the handle's force at sample `s`, when there is one to draw.
fn force_arrow(s: &Sample) -> Vec<ArrowPrimitive> {
    let force = s.force_n.norm();
    if force.is_finite() && force > 0.05 {
        let shaft = (force * ARROW_M_PER_N).min(ARROW_MAX_M);
        vec![ArrowPrimitive {
            pose: Some(Pose {
                position: at(s.tip_m).position,
                orientation: Some(turn(s.force_n.y.atan2(s.force_n.x))),
            }),
            shaft_length: r(shaft),
            shaft_diameter: 0.006,
            head_length: 0.015,
            head_diameter: 0.014,
            color: Some(color(0.8125, 0.125, 0.125)),
        }]
    } else {
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::disk::recording::tests::{header, sample};

    #[test]
    fn the_scene_draws_the_links_to_the_hand_and_the_ellipse_around_it() {
        let h = header();
        let mut m = SceneMaker::new(&h);
        assert!(m.due(0) && !m.due(1) && m.due(20), "50 Hz at 1 kHz");
        let mut s = sample(1);
        s.safety = SafetyState::Ok;
        let scene = m.scene(&s);
        let e = &scene.entities[0];
        let links = &e.lines[0].points;
        // Shoulder, elbow, hand: the links are l1 and l2 long.
        let len = |a: &Point3, b: &Point3| (a.x - b.x).hypot(a.y - b.y);
        // (Rounded to 2⁻¹² m: within 0.2 mm.)
        let near = |a: f64, b: f64| (a - b).abs() < 2e-4;
        assert!(near(len(&links[0], &links[1]), h.robot.arm.l1_m));
        assert!(near(links[2].x, s.tip_m.x) && near(links[2].y, s.tip_m.y));
        // The ellipse is centred on the hand, closed, and its size the stage's stiffness.
        let ellipse = &e.lines[2];
        let centre = ellipse.pose.as_ref().and_then(|p| p.position.as_ref()).expect("at the hand");
        assert!(near(centre.x, s.tip_m.x) && near(centre.y, s.tip_m.y));
        assert_eq!(ellipse.points.len(), ELLIPSE_SEGMENTS + 1);
        let k = h.protocol.stage_stiffness.get(s.stage);
        let reach = ellipse.points.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f64::max);
        let major = k.movement_n_per_m.max(k.cross_n_per_m) * ELLIPSE_M_PER_N_PER_M;
        assert!(near(reach, major), "{reach} vs {major}");
        // Tripped: no ellipse.
        s.safety = SafetyState::Tripped;
        assert_eq!(m.scene(&s).entities[0].lines.len(), 2);
    }
}
