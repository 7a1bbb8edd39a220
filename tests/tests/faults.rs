//! Fault injection end to end: every fault trips the supervisor with the right cause, in time;
//! the run exits 3, the session is saved and `report` lists the trip.

use tonus_tests::{json, stderr, temp_dir, tonus};

const FAULT_AT_SECS: f64 = 1.5;

/// Runs a passive session with a healthy patient and one fault; returns (cause, delay in s).
fn trip_of(fault: &str, robot: Option<&str>) -> (String, f64) {
    trip_in_stage(fault, "passive", robot)
}

/// The same in `stage`.
fn trip_in_stage(fault: &str, stage: &str, robot: Option<&str>) -> (String, f64) {
    let dir = temp_dir(&format!("fault-{fault}-{stage}"));
    let out = dir.join("s");
    let out_s = out.to_str().expect("p");
    let spec = format!("{fault}@{FAULT_AT_SECS}");
    let mut args = vec![
        "simulate",
        "--stage",
        stage,
        "--patient",
        "healthy",
        "--duration",
        "3",
        "--fast",
        "--fault",
        &spec,
        "--out",
        out_s,
        "--json",
    ];
    if let Some(r) = robot {
        args.extend(["--robot", r]);
    }
    let o = tonus(&args);
    assert_eq!(o.status.code(), Some(3), "{fault}: {}", stderr(&o));
    let sim = json(&o);
    assert_eq!(sim["trips"].as_array().map(Vec::len), Some(1), "{sim}");
    let r = tonus(&["report", out_s, "--json"]);
    assert!(r.status.success(), "the tripped session is saved and readable: {}", stderr(&r));
    let v = json(&r);
    let trip = &v["trips"][0];
    let cause = trip["cause"].as_str().expect("cause").to_owned();
    let at = trip["at_secs"].as_f64().expect("at_secs");
    assert!(trip["detail"].as_str().is_some_and(|d| !d.is_empty()));
    (cause, at - FAULT_AT_SECS)
}

fn hardware_template() -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/robot/hardware-template.ron");
    p.to_str().expect("path").to_owned()
}

#[test]
fn force_spike_trips_force_limit_within_5_ms() {
    let (cause, delay) = trip_of("force-spike", None);
    assert_eq!(cause, "force_limit");
    assert!((0.0..=0.005).contains(&delay), "{delay} s");
}

#[test]
fn sensor_nan_trips_sensor_invalid_within_5_ms() {
    let (cause, delay) = trip_of("sensor-nan", None);
    assert_eq!(cause, "sensor_invalid");
    assert!((0.0..=0.005).contains(&delay), "{delay} s");
}

#[test]
fn a_stuck_encoder_trips_sensor_invalid_within_100_ms() {
    let (cause, delay) = trip_of("encoder-stuck", None);
    assert_eq!(cause, "sensor_invalid");
    assert!((0.0..=0.1005).contains(&delay), "{delay} s");
}

#[test]
fn a_stuck_encoder_is_caught_in_every_stage_within_100_ms() {
    // In the active stages the command stands still and the patient moves the arm: there the
    // evidence is the target moving under a hand that pushes (see SafetyConfig).
    for stage in ["active-assistive", "active", "resistive"] {
        let (cause, delay) = trip_in_stage("encoder-stuck", stage, None);
        assert_eq!(cause, "sensor_invalid", "{stage}");
        assert!((0.0..=0.1005).contains(&delay), "{stage}: {delay} s");
    }
}

#[test]
fn a_jammed_valve_trips_pressure_limit_within_5_ms() {
    let (cause, delay) = trip_of("valve-stuck", None);
    assert_eq!(cause, "pressure_limit");
    assert!((0.0..=0.005).contains(&delay), "{delay} s");
}

#[test]
fn a_dropped_link_trips_device_link_lost_after_its_timeout_plus_one_tick() {
    // The simulator config's tolerant 250 ms timeout, and the hardware template's 10 ms.
    let (cause, delay) = trip_of("link-drop", None);
    assert_eq!(cause, "device_link_lost");
    assert!((0.2495..=0.2515).contains(&delay), "{delay} s");
    let (cause, delay) = trip_of("link-drop", Some(&hardware_template()));
    assert_eq!(cause, "device_link_lost");
    assert!((0.0095..=0.0115).contains(&delay), "{delay} s");
}

#[test]
fn without_faults_nothing_trips() {
    let dir = temp_dir("no-fault");
    let out = dir.join("s");
    for stage in ["passive", "active-assistive", "active", "resistive"] {
        for patient in ["none", "healthy", "impaired"] {
            let o = tonus(&[
                "simulate",
                "--stage",
                stage,
                "--patient",
                patient,
                "--duration",
                "20",
                "--fast",
                "--overwrite",
                "--out",
                out.to_str().expect("p"),
                "--json",
            ]);
            assert!(o.status.success(), "{stage}/{patient}: {}", stderr(&o));
            assert_eq!(json(&o)["trips"], serde_json::json!([]), "{stage}/{patient}");
        }
    }
}
