//! Seed 002 through the command line: `tonus assess --csv` on recordings of known spring–mass
//! systems (1-D and 2-D, with an encoder's steps and a force sensor's noise), its refusals of
//! malformed files, and `tonus damping` from given values and from the table, with its
//! refusals.

use std::f64::consts::PI;
use std::fmt::Write as _;
use tonus_tests::{Emulator, json, stderr, temp_dir, tonus};

/// `A sin⁴(π s / T)` along `dir` from `start`: position, velocity, acceleration.
fn pulse(t: f64, start: f64, amplitude: f64) -> (f64, f64, f64) {
    let (len, s) = (0.2, t - start);
    if !(0.0..=len).contains(&s) {
        return (0.0, 0.0, 0.0);
    }
    let c = PI / len;
    let (sn, cs) = (c * s).sin_cos();
    (
        amplitude * sn.powi(4),
        4.0 * amplitude * c * sn.powi(3) * cs,
        4.0 * amplitude * c * c * (3.0 * sn * sn * cs * cs - sn.powi(4)),
    )
}

/// Deterministic sensor noise (a linear congruential generator, two uniforms summed: a
/// triangular distribution of s.d. `sd`).
struct Noise(u64);

impl Noise {
    fn next(&mut self, sd: f64) -> f64 {
        let mut u = || {
            self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (self.0 >> 11) as f64 / (1_u64 << 53) as f64
        };
        (u() + u() - 1.0) * sd * 6_f64.sqrt()
    }
}

fn quantize(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// A 1-D recording of `(m, b, k)` moved out and back by 4 mm, 5 µm encoder steps, 0.05 N noise.
fn csv_1d(m: f64, b: f64, k: f64) -> String {
    let mut noise = Noise(7);
    let mut out = "t,x,f\n".to_owned();
    for i in 0..1000 {
        let t = f64::from(i) / 1000.0;
        let (p1, v1, a1) = pulse(t, 0.1, 0.004);
        let (p2, v2, a2) = pulse(t, 0.5, -0.004);
        let (x, v, a) = (p1 + p2, v1 + v2, a1 + a2);
        let f = 10.0 - (m * a + b * v + k * x) + noise.next(0.05);
        let _ = writeln!(out, "{t:.3},{:.6},{:.3}", quantize(0.3 + x, 5e-6), quantize(f, 0.025));
    }
    out
}

#[test]
fn assess_finds_a_known_spring_mass_within_the_bounds() {
    let dir = temp_dir("assess-1d");
    let file = dir.join("p.csv");
    let (m, b, k) = (2.444, 30.0, 1722.0);
    std::fs::write(&file, csv_1d(m, b, k)).expect("write");
    let o = tonus(&["assess", "--csv", file.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["dimensions"], 1);
    let num = |key: &str| v[key].as_f64().unwrap_or_else(|| panic!("{key}: {v}"));
    assert!((num("stiffness_n_per_m") - k).abs() < 0.01 * k, "{v}");
    assert!((num("damping_ns_per_m") - b).abs() < 0.05 * b, "{v}");
    assert!((num("mass_kg") - m).abs() < 0.05, "{v}");
    assert!(num("r_squared") > 0.99 && num("residual_rms_n") < 0.1, "{v}");
    // Text by default.
    let t = tonus(&["assess", "--csv", file.to_str().expect("utf-8")]);
    assert!(String::from_utf8_lossy(&t.stdout).contains("stiffness"), "{}", stderr(&t));
}

#[test]
fn assess_in_two_dimensions_gives_matrices() {
    let (m, b, k) = ([[1.8, 0.4], [0.4, 1.2]], [[12.0, 3.0], [3.0, 8.0]], [[600.0, 150.0], [150.0, 300.0]]);
    let mut noise = Noise(11);
    let mut text = "t,x,y,fx,fy\n".to_owned();
    for i in 0..6800 {
        let t = f64::from(i) / 1000.0;
        let (mut x, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for d in 0..8 {
            let angle = f64::from(d) * PI / 4.0;
            let dir = [angle.cos(), angle.sin()];
            let start = 0.1 + f64::from(d) * 0.8;
            for (s, amp) in [(start, 0.004), (start + 0.4, -0.004)] {
                let (p, pv, pa) = pulse(t, s, amp);
                for j in 0..2 {
                    x[j] += p * dir[j];
                    v[j] += pv * dir[j];
                    a[j] += pa * dir[j];
                }
            }
        }
        let f: Vec<f64> = (0..2)
            .map(|i| {
                let r: f64 = (0..2).map(|j| m[i][j] * a[j] + b[i][j] * v[j] + k[i][j] * x[j]).sum();
                quantize(-r + noise.next(0.05), 0.025)
            })
            .collect();
        let _ = writeln!(
            text,
            "{t:.3},{:.6},{:.6},{:.3},{:.3}",
            quantize(0.35 + x[0], 5e-6),
            quantize(0.15 + x[1], 5e-6),
            f[0],
            f[1]
        );
    }
    let dir = temp_dir("assess-2d");
    let file = dir.join("p2.csv");
    std::fs::write(&file, text).expect("write");
    let o = tonus(&["assess", "--csv", file.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["dimensions"], 2);
    for (key, truth, tol) in [("stiffness_n_per_m", k, 6.0), ("damping_ns_per_m", b, 0.6), ("mass_kg", m, 0.05)] {
        for i in 0..2 {
            for j in 0..2 {
                let got = v[key][i][j].as_f64().unwrap_or_else(|| panic!("{key}: {v}"));
                assert!((got - truth[i][j]).abs() < tol, "{key}[{i}][{j}] {got} vs {}", truth[i][j]);
            }
        }
    }
}

#[test]
fn malformed_recordings_exit_2_naming_the_problem() {
    let dir = temp_dir("assess-bad");
    let good = csv_1d(2.0, 20.0, 1000.0);
    let lines: Vec<&str> = good.lines().collect();
    let nan = good.replacen(lines[301], "0.300,NaN,1.0", 1);
    let backwards = good.replacen(lines[400], &lines[400].replacen("0.399", "0.398", 1), 1);
    let still: String = std::iter::once("t,x,f".to_owned())
        .chain((0..1000).map(|i| format!("{:.3},0.3,{}", f64::from(i) / 1000.0, 10.0)))
        .collect::<Vec<_>>()
        .join("\n");
    let short = lines[..50].join("\n");
    let cases: [(&str, String, &str); 6] = [
        ("missing.csv", good.replacen("t,x,f", "t,x,force", 1), "missing column f"),
        ("nan.csv", nan, "x is not a finite number at row 301"),
        ("backwards.csv", backwards, "time does not increase at row 400"),
        ("short.csv", short, "too short"),
        ("still.csv", still, "no perturbation"),
        ("text.csv", good.replacen(lines[10], "0.009,zero,1", 1), "row 10: column x is 'zero'"),
    ];
    for (name, text, needle) in cases {
        let file = dir.join(name);
        std::fs::write(&file, text).expect("write");
        let o = tonus(&["assess", "--csv", file.to_str().expect("utf-8"), "--json"]);
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains(name), "{name}: the file is named: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{name}");
    }
    let o = tonus(&["assess", "--csv", dir.join("absent.csv").to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("absent.csv"), "{}", stderr(&o));
}

#[test]
fn damping_from_values_and_from_the_table() {
    // Seed 002 Table I, subject A, condition I, 85 cm, 20 N: M_e 4.47 kg, B_e 87.07 N·s/m,
    // K_e 1799.9 N/m; the seed's robot M_r 2 kg, K_r 500 N/m; ζ = 0.65:
    // B_r = 2 · 0.65 · √(6.47 · 2299.9) − 87.07 = 71.5106 N·s/m.
    let o = tonus(&["damping", "--zeta", "0.65", "--me", "4.47", "--be", "87.07", "--ke", "1799.9", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    for key in ["robot_damping_ns_per_m", "me", "be", "ke"] {
        assert!(v[key].is_number(), "{key}: {v}");
    }
    assert!((v["robot_damping_ns_per_m"].as_f64().expect("b") - 71.5106).abs() < 1e-3, "{v}");
    let t = tonus(&[
        "damping",
        "--zeta",
        "0.65",
        "--table",
        "A",
        "--condition",
        "I",
        "--distance-cm",
        "85",
        "--force-n",
        "20",
        "--json",
    ]);
    assert!(t.status.success(), "{}", stderr(&t));
    let w = json(&t);
    assert_eq!(w["robot_damping_ns_per_m"], v["robot_damping_ns_per_m"]);
    assert_eq!((w["me"].as_f64(), w["be"].as_f64(), w["ke"].as_f64()), (Some(4.47), Some(87.07), Some(1799.9)));
    // Other robot values.
    let o =
        tonus(&["damping", "--zeta", "1", "--me", "0", "--be", "0", "--ke", "0", "--mr", "1", "--kr", "1", "--json"]);
    assert!((json(&o)["robot_damping_ns_per_m"].as_f64().expect("b") - 2.0).abs() < 1e-12);
}

#[test]
fn damping_refuses_the_infeasible_and_what_the_table_lacks() {
    let refused = |args: &[&str], needle: &str| {
        let o = tonus(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty());
    };
    refused(&["damping", "--zeta", "0.3", "--me", "4.47", "--be", "87.07", "--ke", "1799.9", "--json"], "infeasible");
    let table = |subject: &str, condition: &str, l: &str, f: &str| {
        ["damping", "--zeta", "0.65", "--table", subject, "--condition", condition, "--distance-cm", l, "--force-n", f]
            .map(str::to_owned)
    };
    let args = table("C", "II", "85", "20");
    refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), "not measured in condition II");
    let args = table("A", "I", "96", "20");
    refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), "outside the table");
    let args = table("A", "I", "85", "41");
    refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), "outside the table");
    let args = table("Z", "I", "85", "20");
    refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), "no subject");
    refused(&["damping", "--zeta", "0.65", "--me", "4.47"], "--be");
    refused(&["damping", "--zeta", "-1", "--me", "1", "--be", "1", "--ke", "1"], "--zeta");
}

#[test]
fn assess_on_the_simulator_records_the_assessment_and_report_shows_it() {
    let dir = temp_dir("assess-sim");
    let out = dir.join("assess.session");
    let o = out.to_str().expect("utf-8");
    let r = tonus(&["assess", "--device", "sim", "--posture", "0.35,0.175", "--out", o, "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert_eq!((v["dimensions"].as_u64(), v["posture_m"][0].as_f64()), (Some(2), Some(0.35)), "{v}");
    for key in ["mass_kg", "damping_ns_per_m", "stiffness_n_per_m"] {
        assert!(v[key][1][1].as_f64().is_some_and(f64::is_finite), "{key}: {v}");
    }
    // Issue 13: within 5% of the virtual patient's true endpoint impedance.
    for key in ["mass", "damping", "stiffness"] {
        let e = v["truth"]["relative_error"][key].as_f64().expect("an error");
        assert!(e < 0.05, "{key} off by {e}: {v}");
    }
    // The session holds it as an event; report shows it, as text and JSON.
    let rep = json(&tonus(&["report", o, "--json"]));
    let a = &rep["assessments"][0];
    assert_eq!(a["posture_m"], v["posture_m"], "{rep}");
    assert_eq!(a["stiffness_n_per_m"], v["stiffness_n_per_m"], "{rep}");
    let text = tonus(&["report", o]);
    assert!(
        String::from_utf8_lossy(&text.stdout).contains("assessment at (350, 175) mm"),
        "{}",
        String::from_utf8_lossy(&text.stdout)
    );
    // An assessment is not a session to re-run.
    let again = dir.join("again.session");
    let r = tonus(&["rerun", o, "--out", again.to_str().expect("utf-8")]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("assessment"), "{}", stderr(&r));
    assert!(!again.exists());
}

#[test]
fn assess_on_a_device_refuses_what_it_cannot_do_before_writing() {
    let dir = temp_dir("assess-sim-bad");
    let out = dir.join("a.session");
    let o = out.to_str().expect("utf-8");
    for (args, needle) in [
        (vec!["--device", "udp://127.0.0.1:9", "--posture", "0.35,0.175", "--seed", "3", "--out", o], "--seed"),
        (vec!["--device", "sim", "--posture", "0.35,0.175", "--pulse-rounds", "0", "--out", o], "--pulse-rounds"),
        (vec!["--device", "sim", "--posture", "0.35,9", "--out", o], "--posture"),
        (vec!["--device", "sim", "--posture", "0.35", "--out", o], "--posture"),
        (vec!["--device", "sim", "--out", o], "--posture"),
        (vec!["--device", "sim", "--posture", "0.58,0.35", "--out", o], "0.58"),
    ] {
        let mut all = vec!["assess"];
        all.extend(args.iter().copied());
        let r = tonus(&all);
        assert_eq!(r.status.code(), Some(2), "{all:?}: {}", stderr(&r));
        assert!(stderr(&r).contains(needle), "{all:?}: {}", stderr(&r));
        assert!(!out.exists(), "{all:?} wrote a file");
    }
}

#[test]
fn assess_over_the_device_link_against_the_emulator() {
    // `tonus emulate` in its own process, its virtual patient holding the posture; two rounds
    // of pulses (some 9 s in real time) over the UDP link.
    let emu = Emulator::start(&["--patient", "healthy", "--hold", "0.35,0.175", "--watchdog-ms", "250"]);
    let truth: Vec<f64> = emu.listening["hold_stiffness_n_per_m"]
        .as_array()
        .expect("the emulated patient's stiffness")
        .iter()
        .flat_map(|r| r.as_array().expect("a row").iter().map(|v| v.as_f64().expect("a number")))
        .collect();
    let dir = temp_dir("assess-udp");
    let out = dir.join("udp.session");
    let o = out.to_str().expect("utf-8");
    let device = format!("udp://{}", emu.addr);
    let r =
        tonus(&["assess", "--device", &device, "--posture", "0.35,0.175", "--pulse-rounds", "2", "--out", o, "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert!(v["truth"].is_null(), "over the link the truth is the emulator's: {v}");
    let k: Vec<f64> = v["stiffness_n_per_m"]
        .as_array()
        .expect("K")
        .iter()
        .flat_map(|r| r.as_array().expect("a row").iter().map(|v| v.as_f64().expect("a number")))
        .collect();
    let scale = truth.iter().fold(0.0_f64, |m, t| m.max(t.abs()));
    for (e, t) in k.iter().zip(&truth) {
        // Two rounds, not eight, and a loop that stalls: within 10% of the largest entry.
        assert!((e - t).abs() < 0.10 * scale, "K {k:?} against {truth:?}");
    }
    let rep = json(&tonus(&["report", o, "--json"]));
    assert_eq!(rep["assessments"][0]["stiffness_n_per_m"], v["stiffness_n_per_m"], "{rep}");
    assert!(!dir.join(".udp.session.recording").exists(), "the raw recording is removed");
}
