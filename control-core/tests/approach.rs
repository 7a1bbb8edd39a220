//! The approach (issue 23, kind 10): a change of stage, or a session's start, that puts the
//! stage's target away from the hand brings the hand there first, at a bounded speed and force.
//!
//! What is bounded, on the healthy and the impaired virtual patients, every pair of stages
//! switched both ways (a session starting in one, switched to the other, and back), and a
//! plan's block changes. At each change, `D` is the distance from the hand to where the new
//! stage's course starts, as the first sample after the change shows it (its target; across the
//! path only in active-assistive and resistive, whose command along the path stays where it is;
//! none in active). When `D` exceeds 2 mm:
//! - an approach starts at the change;
//! - for `T = max(1.875·D/v, ramp)` — the time a minimum-jerk path over `D` needs at the
//!   approach speed `v` (50 mm/s), at least the stage ramp (1 s) — the hand's speed stays within
//!   `v` + [`SPEED_MARGIN_M_PER_S`] and the handle force within [`APPROACH_FORCE_LIMIT_N`] (15 N);
//! - but for the first two stage ramps of it, in which what the stage left gave the hand may fade:
//!   its speed (force training's circle runs at 157 mm/s) and the patient's push (force
//!   training's 30 N against the desired force, which fades out over the ramp). Then the bound
//!   is the larger of the above and what the first sample had (and, leaving force training,
//!   the desired force's peak), plus the margin (speed) or 5 N (force: the patient's push is
//!   noisy and follows the turning desired force as it fades).
//!
//! Before the approach there was none, and passive → force training moved the hand to the
//! circle at up to 346 mm/s with 41.7 N at the handle: the test failed.

use control_core::config::{PatientConfig, Plan, Protocol, RobotConfig};
use control_core::control::approach::APPROACH_FORCE_LIMIT_N;
use control_core::model::math::Vec2Ext;
use control_core::model::stage::Stage;
use control_core::session::plan::PlanDriver;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use control_core::session::{Event, EventKind, Sample};

/// Over the approach speed: the hand's own wobble about the command (tremor, motor noise, the
/// encoders' quantization through the velocity filter), m/s.
const SPEED_MARGIN_M_PER_S: f64 = 0.04;

/// Closer than this the new stage's course starts where the hand is: no approach, m.
const NEAR_M: f64 = 0.002;

fn setup(stage: Stage, patient: &str, duration_secs: f64, protocol: Protocol) -> SessionSetup {
    SessionSetup {
        robot: RobotConfig::simulator_default(),
        protocol,
        patient: PatientConfig::builtin(patient).expect("patient"),
        stage,
        duration_secs,
        seed: 7,
        patient_pseudonym: "P-approach".into(),
        faults: Vec::new(),
    }
}

/// A session's samples and events.
struct Run {
    samples: Vec<Sample>,
    events: Vec<Event>,
}

/// Runs `s`, changing stage at the `switches` (tick, stage).
fn run(s: SessionSetup, switches: &[(u64, Stage)]) -> Run {
    let mut r = HeadlessRunner::new(s).expect("runner");
    let mut samples = Vec::new();
    loop {
        for &(at, stage) in switches {
            if r.ticks_done() == at {
                r.set_stage(stage);
            }
        }
        let Some(sample) = r.step() else { break };
        samples.push(sample);
    }
    assert!(r.trip().is_none(), "tripped: {:?}", r.trip());
    Run { samples, events: r.finish() }
}

/// The approaches of a run: (start, end) in s.
fn approaches(events: &[Event]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start = None;
    for e in events {
        match e.kind {
            EventKind::ApproachStarted { .. } => start = Some(e.t_secs),
            EventKind::ApproachEnded { .. } => {
                if let Some(s) = start.take() {
                    out.push((s, e.t_secs));
                }
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, f64::INFINITY));
    }
    out
}

/// Checks the bounds of the header over a run whose stage changes happened at `changes`
/// (time, stage entered), the session's start among them. Returns the worst speed (m/s) and
/// force (N) seen after the first ramp of the approaches.
fn check(what: &str, run: &Run, changes: &[(f64, Stage)], p: &Protocol) -> (f64, f64) {
    let v_a = p.approach_speed_m_per_s;
    let ramp = p.stage_ramp_secs;
    let u = p.trajectory.movement_dir();
    let n = u.perp_ccw();
    let spans = approaches(&run.events);
    let (mut worst_v, mut worst_f): (f64, f64) = (0.0, 0.0);
    for (i, &(at, stage)) in changes.iter().enumerate() {
        // Leaving force training, the patient pushes against its desired force, fading out.
        let push_n = if i > 0 && changes[i - 1].1 == Stage::ForceTraining {
            p.force_training.desired_force.peak_n()
        } else {
            0.0
        };
        let Some(first) = run.samples.iter().find(|s| s.t_secs >= at - 1e-9) else { continue };
        let gap = first.target_m - first.tip_m;
        let d = match stage {
            Stage::Passive | Stage::ForceTraining | Stage::Reach => gap.norm(),
            Stage::ActiveAssistive | Stage::Resistive => gap.dot(&n).abs(),
            Stage::Active => 0.0,
        };
        if d <= NEAR_M {
            continue;
        }
        assert!(
            spans.iter().any(|&(a, _)| (a - at).abs() < 0.0015),
            "{what}: the change to {stage} at {at} s put the target {:.0} mm from the hand, and no approach started",
            d * 1e3
        );
        let secs = (1.875 * d / v_a).max(ramp);
        let (v0, f0) = (first.tip_velocity_m_per_s.norm(), first.force_n.norm());
        for s in run.samples.iter().filter(|s| s.t_secs >= at && s.t_secs <= at + secs) {
            let (v, f) = (s.tip_velocity_m_per_s.norm(), s.force_n.norm());
            let fading = s.t_secs < at + 2.0 * ramp;
            let v_max = if fading { v_a.max(v0) } else { v_a } + SPEED_MARGIN_M_PER_S;
            let f_max = if fading { APPROACH_FORCE_LIMIT_N.max(f0).max(push_n) + 5.0 } else { APPROACH_FORCE_LIMIT_N };
            if !fading {
                worst_v = worst_v.max(v);
                worst_f = worst_f.max(f);
            }
            assert!(
                v <= v_max,
                "{what}: the hand moved at {:.0} mm/s at {:.3} s, {:.3} s after the change to {stage} ({:.0} mm away; bound {:.0} mm/s)",
                v * 1e3,
                s.t_secs,
                s.t_secs - at,
                d * 1e3,
                v_max * 1e3
            );
            assert!(
                f <= f_max,
                "{what}: {f:.1} N at the handle at {:.3} s, {:.3} s after the change to {stage} ({:.0} mm away; bound {f_max:.1} N)",
                s.t_secs,
                s.t_secs - at,
                d * 1e3
            );
        }
    }
    (worst_v, worst_f)
}

#[test]
fn every_pair_of_stages_switched_both_ways_stays_within_the_approach_bounds() {
    let p = Protocol::seed000();
    let mut table = Vec::new();
    for patient in ["healthy", "impaired"] {
        for (i, &a) in Stage::ALL.iter().enumerate() {
            for &b in &Stage::ALL[i + 1..] {
                // Start in a, to b at 10 s, back to a at 20 s; 30 s in all.
                let run = run(setup(a, patient, 30.0, p.clone()), &[(10_000, b), (20_000, a)]);
                let what = format!("{patient}: {a} → {b} → {a}");
                let (v, f) = check(&what, &run, &[(0.0, a), (10.0, b), (20.0, a)], &p);
                table.push(format!("{what}: approach peak {:.0} mm/s, {f:.1} N", v * 1e3));
            }
        }
    }
    // The known bad case approaches at all: force training's circle lies 150 mm from the path.
    let run = run(setup(Stage::Passive, "healthy", 12.0, p.clone()), &[(5_000, Stage::ForceTraining)]);
    let spans = approaches(&run.events);
    assert_eq!(spans.len(), 1, "{:?}", run.events);
    let (start, end) = spans[0];
    let EventKind::ApproachStarted { from_m, to_m, .. } = run.events[2].kind else { panic!("{:?}", run.events) };
    let d = (to_m[0] - from_m[0]).hypot(to_m[1] - from_m[1]);
    // From the path at 5 s, (350, 179) mm, to the circle's point at 5 s, (425, 45) mm: 154 mm,
    // at 50 mm/s 1.875 · 0.1535 / 0.05 = 5.76 s.
    assert!((d - 0.1535).abs() < 0.002, "{d}");
    assert!((start - 5.0).abs() < 0.01 && (end - start - 1.875 * d / 0.05).abs() < 0.002, "{spans:?}");
    println!("{}", table.join("\n"));
}

#[test]
fn a_session_that_starts_away_from_its_path_approaches_it() {
    let p = Protocol::seed000();
    for stage in [Stage::ForceTraining, Stage::Reach] {
        let run = run(setup(stage, "healthy", 10.0, p.clone()), &[]);
        let spans = approaches(&run.events);
        assert_eq!(spans.len(), 1, "{stage}: {:?}", run.events);
        assert!(spans[0].0 < 0.01, "{stage}: the approach starts at once: {spans:?}");
        check(&format!("start in {stage}"), &run, &[(0.0, stage)], &p);
        // The stage's clock waited: the target stood where the approach went.
        let EventKind::ApproachStarted { to_m, .. } = run.events[1].kind else { panic!("{:?}", run.events) };
        let end = spans[0].1;
        for s in run.samples.iter().filter(|s| s.t_secs > 0.01 && s.t_secs < end) {
            assert!((s.target_m.x - to_m[0]).abs() < 1e-9 && (s.target_m.y - to_m[1]).abs() < 1e-9, "{s:?}");
        }
    }
    // In passive the hand starts on the path: no approach.
    let run = run(setup(Stage::Passive, "healthy", 2.0, p), &[]);
    assert!(approaches(&run.events).is_empty(), "{:?}", run.events);
}

#[test]
fn without_the_approach_the_old_jump_is_back() {
    // `no_approach` (the simulator's `--no-approach`): passive → force training moves the hand
    // far faster than the bound, as before the approach; and nothing records an approach.
    let mut p = Protocol::seed000();
    p.no_approach = true;
    let run = run(setup(Stage::Passive, "healthy", 9.0, p.clone()), &[(5_000, Stage::ForceTraining)]);
    assert!(approaches(&run.events).is_empty());
    let peak = run.samples.iter().map(|s| s.tip_velocity_m_per_s.norm()).fold(0.0, f64::max);
    let bound = p.approach_speed_m_per_s + p.force_training.path.speed_m_per_s() + SPEED_MARGIN_M_PER_S;
    assert!(peak > bound, "without the approach the hand peaks at {:.0} mm/s", peak * 1e3);
}

#[test]
fn a_plans_block_changes_stay_within_the_approach_bounds() {
    // The shipped plan, its blocks shortened (passive 8 s, active-assistive 10 s, active 8 s),
    // and the same with force training and reach blocks between, on both patients.
    let text = include_str!("../../assets/plans/assist_as_needed.ron");
    let shipped = Plan::from_ron(text).expect("the shipped plan");
    let mut plans = Vec::new();
    let mut short = shipped.clone();
    for (b, secs) in short.blocks.iter_mut().zip([8.0, 10.0, 8.0]) {
        b.duration_secs = secs;
    }
    plans.push(short.clone());
    let mut mixed = short;
    let mut ft = mixed.blocks[0].clone();
    ft.stage = Stage::ForceTraining;
    let mut reach = mixed.blocks[0].clone();
    reach.stage = Stage::Reach;
    mixed.blocks.insert(1, ft);
    mixed.blocks.insert(3, reach);
    plans.push(mixed);
    let p = Protocol::seed000();
    for plan in plans {
        for patient in ["healthy", "impaired"] {
            let duration = plan.duration_secs();
            let mut r = HeadlessRunner::new(setup(plan.blocks[0].stage, patient, duration, p.clone())).expect("runner");
            let mut driver = PlanDriver::new(plan.clone(), p.trajectory.movement_dir(), &[]);
            let mut samples = Vec::new();
            let mut changes = vec![(0.0, plan.blocks[0].stage)];
            let mut stage = plan.blocks[0].stage;
            loop {
                let t = r.ticks_done() as f64 * 0.001;
                driver.before_tick(&mut r, t);
                let Some(s) = r.step() else { break };
                driver.after_sample(&mut r, &s);
                if s.stage != stage {
                    stage = s.stage;
                    changes.push((s.t_secs, stage));
                }
                samples.push(s);
            }
            assert!(r.trip().is_none(), "{}: tripped {:?}", plan.name, r.trip());
            let run = Run { samples, events: r.finish() };
            assert_eq!(changes.len(), plan.blocks.len(), "{changes:?}");
            check(
                &format!("{patient}, plan {:?}", plan.blocks.iter().map(|b| b.stage).collect::<Vec<_>>()),
                &run,
                &changes,
                &p,
            );
        }
    }
}
