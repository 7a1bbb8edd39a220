//! `tonus run --device sim`: the real-time control thread end to end. Only behaviour is
//! asserted (keys, counts, causes, exit codes), never microseconds: this machine stalls.

use tonus_tests::{json, stderr, temp_dir, tonus};

#[test]
fn a_real_time_run_reports_its_loop_and_saves_the_session() {
    let dir = temp_dir("run");
    let out = dir.join("rt.session");
    let o = tonus(&[
        "run",
        "--device",
        "sim",
        "--stage",
        "active-assistive",
        "--duration",
        "1",
        "--out",
        out.to_str().expect("p"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let l = &v["loop"];
    // An integer, as the contract writes it.
    assert_eq!(l["rate_hz"], serde_json::json!(1000));
    for k in [
        "ticks",
        "period_error_p50_us",
        "period_error_p99_us",
        "period_error_p9999_us",
        "period_error_max_us",
        "overruns",
    ] {
        assert!(l.get(k).is_some_and(serde_json::Value::is_number), "loop.{k} missing: {v}");
    }
    // Missed periods are skipped, not run late: ticks + missed = the planned 1000 (± the one
    // tick a stall at the very end may cost).
    let ticks = l["ticks"].as_u64().expect("ticks");
    assert!(ticks <= 1000 && ticks > 500, "{ticks}");
    assert_eq!(v["link"]["bad_packets"], serde_json::json!(0));
    assert_eq!(v["link"]["lost_frames"], serde_json::json!(0));
    assert_eq!(v["trips"], serde_json::json!([]));
    let r = tonus(&["report", out.to_str().expect("p"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(json(&r)["samples"].as_u64(), Some(ticks));
}

#[test]
fn a_fault_in_a_real_time_run_exits_3_with_the_trip_recorded() {
    let dir = temp_dir("run-fault");
    let out = dir.join("rt.session");
    let o = tonus(&[
        "run",
        "--device",
        "sim",
        "--stage",
        "passive",
        "--duration",
        "3",
        "--fault",
        "force-spike@0.5",
        "--out",
        out.to_str().expect("p"),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert_eq!(json(&o)["trips"][0]["cause"], "force_limit");
    let r = tonus(&["report", out.to_str().expect("p"), "--json"]);
    assert!(r.status.success());
    assert_eq!(json(&r)["trips"][0]["cause"], "force_limit");
}

#[test]
fn bad_devices_exit_2() {
    let dir = temp_dir("run-bad");
    let out = dir.join("x");
    let out_s = out.to_str().expect("p");
    // Not a device, not an address, and an address where nobody answers.
    for (dev, needle) in [
        ("serial:/dev/ttyS0", "--device"),
        ("udp://nowhere", "--device"),
        ("udp://127.0.0.1:9", "no answer from the device at udp://127.0.0.1:9"),
        ("udp://localhost:0", "port 0 is no device's port"),
        // Without a pairing key only the loopback address, and no warning for a refused link.
        ("udp://192.0.2.7:9870", "allowed only on the loopback address"),
    ] {
        let o = tonus(&["run", "--device", dev, "--stage", "passive", "--duration", "1", "--out", out_s]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(needle), "{dev}: {}", stderr(&o));
        if dev.contains("192.0.2.7") {
            assert!(!stderr(&o).contains("warning"), "{dev}: {}", stderr(&o));
        }
    }
}
