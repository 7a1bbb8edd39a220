//! The UDP device link end to end against `tonus emulate` in a separate process: a session over
//! the link, garbage datagrams dropped and counted without a trip, the emulator's watchdog, and
//! each side noticing when the other freezes (SIGSTOP). Generous timeouts; behaviour only.

use std::process::{Command, Stdio};
use std::time::Duration;
use tonus_tests::{Emulator, json, stderr, temp_dir, tonus, tonus_bin};

#[test]
fn a_session_over_the_link_with_garbage_dropped_and_the_watchdog_after() {
    // A watchdog longer than this VM's stalls (10-90 ms), as identify's test has: at the default
    // 10 ms a stall of the PC sends the emulator to its safe state mid-session, and the PC then
    // trips pressure_limit with a valve sentence — issue 10's item 1 (the frames' safe-state
    // flag is not yet read on the PC side), not what this test is about.
    let emu = Emulator::start(&["--patient", "healthy", "--watchdog-ms", "250"]);
    // Garbage first: counted and dropped, nothing breaks.
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    for i in 0..20_u8 {
        sock.send_to(&[i; 37], &emu.addr).expect("send");
    }
    let dir = temp_dir("link");
    let out = dir.join("udp.session");
    let device = format!("udp://{}", emu.addr);
    let o = tonus(&[
        "run",
        "--device",
        &device,
        "--stage",
        "active-assistive",
        "--duration",
        "1.5",
        "--out",
        out.to_str().expect("p"),
        "--json",
    ]);
    // A trip ends the run with exit 3 and says why on stdout (the JSON): show both.
    assert!(o.status.success(), "exit {:?}: {} {}", o.status.code(), stderr(&o), String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!(v["trips"], serde_json::json!([]), "{v}");
    assert!(v["loop"]["ticks"].as_u64().expect("ticks") > 700);
    // The PC stopped sending: the emulator goes to its safe state by itself.
    let wd = emu.wait_for("watchdog_safe_state", Duration::from_secs(10)).expect("watchdog event");
    assert!(wd["at_secs"].as_f64().is_some());
    let stats = emu.stop();
    assert!(stats["bad_packets"].as_u64().expect("bad") >= 20, "{stats}");
    let r = tonus(&["report", out.to_str().expect("p"), "--json"]);
    assert!(r.status.success());
    assert!(json(&r)["device"].as_str().expect("device").starts_with("udp://"));
}

#[test]
fn a_frozen_emulator_trips_device_link_lost_on_the_pc() {
    let emu = Emulator::start(&["--patient", "healthy"]);
    let dir = temp_dir("link-freeze");
    let out = dir.join("s");
    let device = format!("udp://{}", emu.addr);
    let mut run = Command::new(tonus_bin())
        .args([
            "run",
            "--device",
            &device,
            "--stage",
            "passive",
            "--duration",
            "20",
            "--out",
            out.to_str().expect("p"),
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn run");
    emu.wait_for("active", Duration::from_secs(20)).expect("the PC drives the emulator");
    emu.signal("-STOP");
    let status = run.wait().expect("wait");
    emu.signal("-CONT");
    let mut text = String::new();
    std::io::Read::read_to_string(run.stdout.as_mut().expect("stdout"), &mut text).expect("read");
    assert_eq!(status.code(), Some(3), "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["trips"][0]["cause"], "device_link_lost", "{v}");
    let _stats = emu.stop();
}

#[test]
fn a_frozen_pc_sends_the_emulator_to_its_safe_state() {
    let emu = Emulator::start(&["--patient", "healthy"]);
    let dir = temp_dir("pc-freeze");
    let out = dir.join("s");
    let device = format!("udp://{}", emu.addr);
    let mut run = Command::new(tonus_bin())
        .args(["run", "--device", &device, "--stage", "passive", "--duration", "20", "--out", out.to_str().expect("p")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn run");
    emu.wait_for("active", Duration::from_secs(20)).expect("the PC drives the emulator");
    let pid = run.id().to_string();
    assert!(Command::new("kill").args(["-STOP", &pid]).status().expect("kill").success());
    let wd = emu.wait_for("watchdog_safe_state", Duration::from_secs(10));
    assert!(Command::new("kill").args(["-CONT", &pid]).status().expect("kill").success());
    assert!(Command::new("kill").args(["-TERM", &pid]).status().expect("kill").success());
    let _ = run.wait();
    assert!(wd.is_some(), "the emulator did not go to its safe state when the PC froze");
    let _stats = emu.stop();
}
