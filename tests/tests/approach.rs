//! The approach end to end (issue 23, kind 10): `tonus simulate … --switch force-training@5`
//! brings the hand to the circle at a bounded speed and force, records it and `tonus report`
//! shows it (text and `--json`); a plan's block changes approach the same way; `--no-approach`
//! gives the old jump on the simulator and is refused on a device link.

use std::path::Path;
use tonus_tests::{json, stderr, stdout, temp_dir, tonus};

/// The protocol's approach speed (the shipped default), m/s.
const APPROACH_M_PER_S: f64 = 0.05;
/// The force-training circle's own speed: 150 mm at π/3 rad/s, m/s.
const CIRCLE_M_PER_S: f64 = 0.15 * std::f64::consts::FRAC_PI_3;
/// The hand's wobble about the command, m/s (as in control-core/tests/approach.rs).
const MARGIN_M_PER_S: f64 = 0.03;
/// The handle force an approach may take, N (`control::approach::APPROACH_FORCE_LIMIT_N`).
const FORCE_LIMIT_N: f64 = 15.0;

fn simulate(out: &Path, extra: &[&str]) {
    let mut args = vec!["simulate", "--patient", "healthy", "--fast", "--out", out.to_str().expect("utf-8")];
    args.extend_from_slice(extra);
    let o = tonus(&args);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The stage ramp (the shipped protocol's), s.
const RAMP_SECS: f64 = 1.0;

/// The hand's speed per tick from the CSV export: (t, |v|).
fn speeds(session: &Path) -> Vec<(f64, f64)> {
    ticks(session).into_iter().map(|(t, v, _)| (t, v)).collect()
}

/// The hand's speed and the handle force per tick from the CSV export: (t, |v|, |F|).
fn ticks(session: &Path) -> Vec<(f64, f64, f64)> {
    let csv = session.with_extension("csv");
    let o = tonus(&["export", session.to_str().expect("utf-8"), "--csv", csv.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}: {header:?}"));
    let (t, vx, vy) = (col("t_s"), col("tip_vx_m_per_s"), col("tip_vy_m_per_s"));
    let (fx, fy) = (col("force_x_n"), col("force_y_n"));
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect();
            (v[t], v[vx].hypot(v[vy]), v[fx].hypot(v[fy]))
        })
        .collect()
}

/// Holds the approach `a` of `session` (its ticks `ticks`) to the bounds: over its first two
/// stage ramps, in which what the stage left fades (force training's circle runs at 157 mm/s
/// against a 30 N push), the hand goes no faster, and the handle takes no more force, than in
/// the ramp before the change (or the approach's own bounds, when those are larger; 5 N over
/// for the push's noise, as in control-core/tests/approach.rs); after them, within the
/// approach's bounds. The report's settled peaks say the same. Returns how many ticks were
/// held to the approach's own bounds.
fn hold_to_bounds(what: &str, a: &serde_json::Value, ticks: &[(f64, f64, f64)]) -> usize {
    let (start, end) = (number(a, "start_secs"), number(a, "end_secs"));
    let before = ticks.iter().filter(|(t, _, _)| *t >= start - RAMP_SECS && *t < start);
    let (v_before, f_before) = before.fold((0.0_f64, 0.0_f64), |(v, f), &(_, tv, tf)| (v.max(tv), f.max(tf)));
    let mut settled = 0;
    for &(t, v, f) in ticks.iter().filter(|(t, _, _)| *t >= start && *t <= end) {
        let fading = t < start + 2.0 * RAMP_SECS;
        let v_max = if fading { APPROACH_M_PER_S.max(v_before) } else { APPROACH_M_PER_S } + MARGIN_M_PER_S;
        let f_max = if fading { FORCE_LIMIT_N.max(f_before) + 5.0 } else { FORCE_LIMIT_N };
        assert!(v <= v_max, "{what}: {:.0} mm/s at {t:.3} s (bound {:.0} mm/s): {a}", v * 1e3, v_max * 1e3);
        assert!(f <= f_max, "{what}: {f:.1} N at {t:.3} s (bound {f_max:.1} N): {a}");
        settled += usize::from(!fading);
    }
    if settled > 0 {
        assert!(number(a, "settled_peak_speed_m_per_s") <= APPROACH_M_PER_S + MARGIN_M_PER_S, "{what}: {a}");
        assert!(number(a, "settled_peak_force_n") <= FORCE_LIMIT_N, "{what}: {a}");
    }
    settled
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} is not a number: {v}"))
}

#[test]
fn a_switch_to_force_training_approaches_the_circle_and_the_report_shows_it() {
    let dir = temp_dir("approach-switch");
    let s = dir.join("switch.session");
    simulate(&s, &["--stage", "passive", "--switch", "force-training@5", "--duration", "16", "--seed", "3"]);
    let r = tonus(&["report", s.to_str().expect("utf-8"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert_eq!(v["trips"], serde_json::json!([]), "{v}");
    let approaches = v["approaches"].as_array().expect("approaches");
    assert_eq!(approaches.len(), 1, "{v}");
    let a = &approaches[0];
    assert_eq!(a["stage"], "force-training");
    assert_eq!(a["completed"], true);
    // 150 mm from the seed-000 path's start to the circle's, at 50 mm/s: 5.6 s.
    let (start, end) = (number(a, "start_secs"), number(a, "end_secs"));
    assert!((start - 5.0).abs() < 0.01, "{a}");
    assert!((number(a, "distance_m") - 0.15).abs() < 0.01, "{a}");
    assert!((end - start - 1.875 * number(a, "distance_m") / APPROACH_M_PER_S).abs() < 0.05, "{a}");
    assert!(number(a, "peak_speed_m_per_s") <= APPROACH_M_PER_S + MARGIN_M_PER_S, "{a}");
    assert!(number(a, "peak_force_n") <= FORCE_LIMIT_N, "{a}");
    // While the approach runs the hand never outruns it (before the approach: 346 mm/s). After
    // it, force training's own law moves the hand with the patient's push (up to ~240 mm/s on
    // the healthy patient): that is the stage, not the change, and is not bounded here.
    let bound = APPROACH_M_PER_S + MARGIN_M_PER_S;
    for (t, speed) in speeds(&s).into_iter().filter(|(t, _)| *t >= start && *t <= end) {
        assert!(speed <= bound, "{:.0} mm/s at {t:.3} s (bound {:.0} mm/s)", speed * 1e3, bound * 1e3);
    }
    let text = stdout(&tonus(&["report", s.to_str().expect("utf-8")]));
    assert!(text.contains("approach to the force-training path at 5.0 s: 15") && text.contains(" mm from ("), "{text}");
}

#[test]
fn no_approach_gives_the_old_jump_and_is_refused_on_a_device_link() {
    let dir = temp_dir("approach-none");
    let s = dir.join("jump.session");
    simulate(
        &s,
        &["--stage", "passive", "--switch", "force-training@5", "--duration", "9", "--seed", "3", "--no-approach"],
    );
    let v = json(&tonus(&["report", s.to_str().expect("utf-8"), "--json"]));
    assert_eq!(v["approaches"], serde_json::json!([]), "{v}");
    let peak = speeds(&s).into_iter().map(|(_, v)| v).fold(0.0, f64::max);
    assert!(peak > APPROACH_M_PER_S + CIRCLE_M_PER_S + MARGIN_M_PER_S, "{:.0} mm/s", peak * 1e3);
    // Over the device link: refused before anything is connected or written.
    let out = dir.join("link.session");
    let o = tonus(&[
        "run",
        "--device",
        "udp://127.0.0.1:9",
        "--stage",
        "force-training",
        "--duration",
        "1",
        "--no-approach",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--no-approach") && stderr(&o).contains("simulator only"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn a_plans_block_changes_approach_within_the_bounds() {
    // The shipped plan's stages with force training and reach between, shortened.
    let dir = temp_dir("approach-plan");
    let plan = dir.join("plan.ron");
    std::fs::write(
        &plan,
        r#"(
    name: "approach check",
    blocks: [
        (stage: Passive, duration_secs: 6),
        (stage: ForceTraining, duration_secs: 12),
        (stage: ActiveAssistive, duration_secs: 8, dead_band_n: Some(3)),
        (stage: Reach, duration_secs: 8),
        (stage: Active, duration_secs: 6),
    ],
)"#,
    )
    .expect("plan");
    for patient in ["healthy", "impaired"] {
        let s = dir.join(format!("{patient}.session"));
        let o = tonus(&[
            "simulate",
            "--plan",
            plan.to_str().expect("utf-8"),
            "--patient",
            patient,
            "--fast",
            "--out",
            s.to_str().expect("utf-8"),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v = json(&tonus(&["report", s.to_str().expect("utf-8"), "--json"]));
        assert_eq!(v["trips"], serde_json::json!([]), "{patient}: {v}");
        let approaches = v["approaches"].as_array().expect("approaches");
        let stages: Vec<&str> = approaches.iter().filter_map(|a| a["stage"].as_str()).collect();
        // Into force training (the circle), back to the line, into the reach's start, and out.
        for stage in ["force-training", "active-assistive", "reach"] {
            assert!(stages.contains(&stage), "{patient}: {stages:?}");
        }
        // Every approach, leaving force training too: there the hand enters moving with the
        // circle and the patient pushing 30 N, which the approach brakes and fades out.
        let ticks = ticks(&s);
        for a in approaches {
            hold_to_bounds(patient, a, &ticks);
        }
        let left_force_training = approaches.iter().find(|a| a["stage"] == "active-assistive").expect("left");
        assert!(hold_to_bounds(patient, left_force_training, &ticks) > 1000, "{patient}: {left_force_training}");
        // The case is real: the healthy patient pushes 30 N at the change.
        if patient == "healthy" {
            assert!(number(left_force_training, "entry_force_n") > FORCE_LIMIT_N, "{left_force_training}");
        }
    }
}
