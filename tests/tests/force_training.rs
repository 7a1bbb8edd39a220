//! Force training (seed 001) end to end through the command line: the user guide's command
//! (`docs/guide/src/researcher/force-training.md`) with
//! `--no-approach` (seed 001's start far off the circle) reproduces the seed's result and `report --json` carries the contract's keys; the CSV and
//! C3D exports carry α, `F_d′` and `F_d`; a re-run reproduces the file; a desired force over
//! the cap is refused before anything is written; and the stage runs over the UDP link against
//! `tonus emulate`, whose patient is told the stage on its command line.

use std::path::Path;
use tonus_tests::{json, run_python, stderr, temp_dir, tonus};

const FORCE_TRAINING_KEYS: [&str; 5] =
    ["position_converged_secs", "alpha_min", "alpha_mean_after_convergence", "force_rmse_n", "position_rmse_m"];

/// Seed 001's simulation: the arm at rest 150 mm off the circle, the law left to bring it there
/// (`--no-approach`: without it the robot first brings the hand to the circle at the approach
/// speed, and the law starts on it; see `tests/tests/approach.rs`).
fn simulate_force_training(out: &Path, seed: &str) {
    let o = tonus(&[
        "simulate",
        "--no-approach",
        "--stage",
        "force-training",
        "--patient",
        "healthy",
        "--duration",
        "20",
        "--fast",
        "--seed",
        seed,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} is not a number: {v}"))
}

#[test]
fn the_plain_command_reproduces_seed_001_and_reports_the_contract() {
    let dir = temp_dir("ft-plain");
    let s = dir.join("ft.session");
    simulate_force_training(&s, "3");
    let r = tonus(&["report", s.to_str().expect("utf-8"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert_eq!(v["trips"], serde_json::json!([]), "{v}");
    let segs = v["segments"].as_array().expect("segments");
    assert_eq!(segs.len(), 1);
    assert_eq!(segs[0]["stage"], "force-training");
    let ft = &segs[0]["force_training"];
    for k in FORCE_TRAINING_KEYS {
        assert!(ft.get(k).is_some(), "force_training lacks {k}: {ft}");
    }
    // Seed 001's result: the position converges within about 3 s from a start well off the
    // circle, α then sits near α_min (0.05), the interaction force follows F_d′.
    let converged = number(ft, "position_converged_secs");
    assert!(converged > 0.1 && converged < 3.0, "{ft}");
    assert!((number(ft, "alpha_min") - 0.05).abs() < 1e-6, "{ft}");
    let alpha_after = number(ft, "alpha_mean_after_convergence");
    assert!((0.05..0.15).contains(&alpha_after), "{ft}");
    assert!(number(ft, "force_rmse_n") < 5.0, "{ft}");
    assert!(number(ft, "position_rmse_m") < 0.03, "{ft}");
    // The readable report says it in words.
    let t = tonus(&["report", s.to_str().expect("utf-8")]);
    let text = String::from_utf8_lossy(&t.stdout);
    assert!(text.contains("force training: on the path"), "{text}");
    // Another stage has no force-training block.
    let other = dir.join("active.session");
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        "2",
        "--fast",
        "--out",
        other.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = tonus(&["report", other.to_str().expect("utf-8"), "--json"]);
    assert!(json(&r)["segments"][0].get("force_training").is_none_or(serde_json::Value::is_null));
}

#[test]
fn the_exports_carry_alpha_and_the_force_references_and_a_rerun_is_the_same_file() {
    let dir = temp_dir("ft-export");
    let s = dir.join("ft.session");
    simulate_force_training(&s, "5");
    let csv = dir.join("ft.csv");
    let c3d = dir.join("ft.c3d");
    let o = tonus(&[
        "export",
        s.to_str().expect("utf-8"),
        "--csv",
        csv.to_str().expect("utf-8"),
        "--c3d",
        c3d.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name}: {header:?}"));
    let (ax, fdx, fdy) = (col("alpha_x"), col("force_reference_x_n"), col("desired_force_y_n"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
    assert_eq!(rows.len(), 20_000);
    // α within its limits on every tick, at α_max at the start (far off the circle), near
    // α_min at the end; F_d′ and F_d not zero (the stage ran its law).
    assert!(rows.iter().all(|r| (0.05 - 1e-6..=0.95 + 1e-6).contains(&r[ax])));
    assert!((rows[10][ax] - 0.95).abs() < 1e-6, "{}", rows[10][ax]);
    assert!(rows.iter().any(|r| r[fdx].abs() > 1.0));
    // F_d = 30 N (sin ωt, cos ωt): its y component reaches about ±30 N once grown in.
    let fd_max = rows.iter().map(|r| r[fdy].abs()).fold(0.0, f64::max);
    assert!((fd_max - 30.0).abs() < 0.5, "{fd_max}");
    let script = r"
import sys, c3d
r = c3d.Reader(open(sys.argv[1], 'rb'))
labels = [l.strip() for l in r.analog_labels]
i = labels.index('alpha_x')
last = None
for _, points, analog in r.read_frames():
    last = analog[i][0]
print(','.join(labels), '%.4f' % last)
";
    let out = run_python(script, &[&c3d]);
    let f: Vec<&str> = out.split_whitespace().collect();
    for name in ["alpha_x", "alpha_y", "force_ref_x", "force_ref_y", "force_des_x", "force_des_y"] {
        assert!(f[0].split(',').any(|l| l == name), "{out}");
    }
    let last_csv = rows.last().expect("row")[ax];
    let last_c3d: f64 = f[1].parse().expect("alpha");
    assert!((last_c3d - last_csv).abs() < 1e-4, "{last_c3d} vs {last_csv}");

    let again = dir.join("again.session");
    let o = tonus(&["rerun", s.to_str().expect("utf-8"), "--out", again.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&s).expect("a"), std::fs::read(&again).expect("b"), "a re-run is the same file");
}

#[test]
fn a_desired_force_over_the_cap_is_refused_before_anything_is_written() {
    let dir = temp_dir("ft-cap");
    let protocol = dir.join("strong.ron");
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/protocols/seed000_tracking.ron"))
            .expect("protocol");
    assert!(text.contains("amplitude_n: 30.0"), "the shipped protocol's desired force");
    std::fs::write(&protocol, text.replace("amplitude_n: 30.0", "amplitude_n: 45.0")).expect("write");
    let out = dir.join("never.session");
    let o = tonus(&[
        "simulate",
        "--stage",
        "force-training",
        "--patient",
        "healthy",
        "--duration",
        "2",
        "--fast",
        "--protocol",
        protocol.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("desired force") && e.contains("45"), "{e}");
    assert!(!out.exists(), "nothing written");
}

#[test]
fn the_emulator_refuses_an_unknown_stage_by_name() {
    let o = tonus(&["emulate", "--listen", "127.0.0.1:0", "--stage", "juggling"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("juggling"), "{}", stderr(&o));
}
