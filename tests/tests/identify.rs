//! `tonus identify`: on the simulator (the shipped simulator config is what it writes), the
//! config it writes drives `simulate`, bad input is named, and over the UDP link against
//! `tonus emulate --patient probe` in another process.

use std::path::Path;
use tonus_tests::{Emulator, json, stderr, temp_dir, tonus};

fn shipped_simulator_config() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/robot/simulator.ron");
    std::fs::read_to_string(path).expect("shipped config")
}

#[test]
fn identify_on_the_simulator_writes_the_shipped_config() {
    let dir = temp_dir("identify-sim");
    let out = dir.join("robot.ron");
    let o = tonus(&["identify", "--device", "sim", "--out", out.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["levels"].as_array().map(Vec::len), Some(18));
    for j in 0..3 {
        let b = v["pressure_map"][j]["b"].as_f64().expect("b");
        let range = &v["stiffness_range"][j];
        assert!(b > 0.0 && range["min_nm_per_rad"].as_f64() < range["max_nm_per_rad"].as_f64(), "{v}");
    }
    let written = std::fs::read_to_string(&out).expect("written");
    // The shipped simulator config is exactly what identify produces from it.
    assert_eq!(written, shipped_simulator_config(), "regenerate assets/robot/simulator.ron with tonus identify");
    assert!(written.contains("// tonus identify: pressure_map and stiffness_range measured by"));

    // It drives a session, and a second run refuses to replace the file without --overwrite.
    let session = dir.join("s.session");
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "none",
        "--duration",
        "2",
        "--fast",
        "--robot",
        out.to_str().expect("utf-8"),
        "--out",
        session.to_str().expect("utf-8"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tonus(&["identify", "--device", "sim", "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
}

#[test]
fn identify_names_bad_input() {
    let dir = temp_dir("identify-bad");
    let out = dir.join("robot.ron");
    let out = out.to_str().expect("utf-8");
    for (args, needle) in [
        (vec!["--device", "serial0"], "expected `sim` or `udp://HOST:PORT`"),
        (vec!["--device", "sim", "--levels", "2"], "must be from 3 to 50, a whole number, got 2"),
        (vec!["--device", "sim", "--level-secs", "0.2"], "must be from 1 to 60 s, got 0.2 s"),
        (vec!["--device", "sim", "--robot", "/nonexistent/robot.ron"], "/nonexistent/robot.ron"),
    ] {
        let mut all = vec!["identify", "--out", out];
        all.extend(args);
        let o = tonus(&all);
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        assert!(stderr(&o).contains(needle), "{all:?}: {}", stderr(&o));
        assert!(!Path::new(out).exists(), "nothing is written on bad input");
    }
    // A base config without the fields to replace is refused by name too.
    let bad_base = dir.join("base.ron");
    std::fs::write(&bad_base, "RobotConfig(name: \"x\")").expect("write");
    let o = tonus(&["identify", "--device", "sim", "--out", out, "--robot", bad_base.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("base.ron"), "{}", stderr(&o));
}

#[test]
fn identify_over_the_link_against_the_emulator_with_its_probe() {
    // A generous watchdog: this machine stalls (the behaviour under test is the protocol and
    // the fit, not the timing).
    let emu = Emulator::start(&["--patient", "probe", "--watchdog-ms", "500"]);
    let dir = temp_dir("identify-udp");
    let out = dir.join("robot.ron");
    let device = format!("udp://{}", emu.addr);
    let o = tonus(&[
        "identify",
        "--device",
        &device,
        "--out",
        out.to_str().expect("utf-8"),
        "--levels",
        "3",
        "--level-secs",
        "2.3",
        "--json",
    ]);
    let _stats = emu.stop();
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    // The same muscles as the simulator: b within 10 % of the analytic 1/β (a short run).
    for (j, b_true) in [37_580.0, 150_320.0, 37_580.0].into_iter().enumerate() {
        let m = &v["pressure_map"][j];
        let (a, b, c) = (m["a"].as_f64().expect("a"), m["b"].as_f64().expect("b"), m["c"].as_f64().expect("c"));
        let k = 400_000.0 / b_true;
        let p = a * k * k + b * k + c;
        assert!((p - 400_000.0).abs() < 40_000.0, "pair {}: {m} gives {p} Pa at k = {k}", j + 1);
    }
    let written = std::fs::read_to_string(&out).expect("written");
    assert!(written.contains(&format!("tonus identify --device {device}")));
}
