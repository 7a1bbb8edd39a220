//! The UDP device link end to end against `tonus emulate` in a separate process: a session over
//! the link, garbage datagrams dropped and counted without a trip, the emulator's watchdog, and
//! each side noticing when the other freezes (SIGSTOP); a second console refused; the pairing
//! key, forged and replayed datagrams (through a proxy in the middle); the device's own safe
//! state named on the PC. Generous timeouts; behaviour only.

use control_core::device::link::{Datagram, LinkKey, MAX_DATAGRAM, Message, Nonces, encode};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tonus_tests::{Emulator, json, stderr, temp_dir, tonus, tonus_bin};

#[test]
fn a_session_over_the_link_with_garbage_dropped_and_a_bye_after() {
    // A watchdog longer than this VM's stalls (10-90 ms), as identify's test has: at the default
    // 10 ms a stall of the PC sends the emulator to its safe state mid-session, and the PC then
    // rightly trips device_link_lost (the device's safe state) — not what this test is about.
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
    // The PC said bye at the end: the emulator is in its safe state and free.
    let left = emu.wait_for("peer_left", Duration::from_secs(10)).expect("peer_left event");
    assert!(left["at_secs"].as_f64().is_some());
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

/// A man in the middle between `tonus run` and `tonus emulate`, on the loopback address: it
/// forwards both ways, and does what `Mischief` says.
struct Proxy {
    addr: String,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
    /// The first datagram the console sent (its hello), as recorded.
    first: Arc<Mutex<Option<Vec<u8>>>>,
}

#[derive(Clone, Copy, Default)]
struct Mischief {
    /// Every datagram is sent twice, the copy right after (a replay; the receiver drops it).
    replay_everything: bool,
    /// Every this many commands, also a command tagged with a wrong key and one with none,
    /// from the console's side of the proxy (the device's peer address).
    forge_every: Option<u64>,
    /// Commands to the device are dropped in this window after the first one forwarded, s.
    blackhole_commands_secs: Option<(f64, f64)>,
}

impl Proxy {
    fn start(device: &str, m: Mischief) -> Self {
        let front = UdpSocket::bind("127.0.0.1:0").expect("bind");
        let back = UdpSocket::bind("127.0.0.1:0").expect("bind");
        back.connect(device).expect("connect");
        for s in [&front, &back] {
            s.set_read_timeout(Some(Duration::from_millis(20))).expect("timeout");
        }
        let addr = front.local_addr().expect("addr").to_string();
        let stop = Arc::new(AtomicBool::new(false));
        let console: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
        let first: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
        let first_up = first.clone();
        let (f2, b2) = (front.try_clone().expect("clone"), back.try_clone().expect("clone"));
        let (stop1, stop2, console1, console2) = (stop.clone(), stop.clone(), console.clone(), console);
        let up = std::thread::Builder::new().name("proxy-up".into()).spawn(move || {
            let mut buf = [0_u8; 2048];
            let mut first: Option<Instant> = None;
            let mut n_commands = 0_u64;
            let wrong = LinkKey::from_hex(&"5a".repeat(32)).expect("key");
            while !stop1.load(Ordering::Relaxed) {
                let Ok((n, from)) = front.recv_from(&mut buf) else { continue };
                *console1.lock().expect("lock") = Some(from);
                first_up.lock().expect("lock").get_or_insert_with(|| buf[..n].to_vec());
                let since = first.get_or_insert_with(Instant::now).elapsed().as_secs_f64();
                if m.blackhole_commands_secs.is_some_and(|(a, b)| (a..b).contains(&since)) {
                    continue;
                }
                let _ = back.send(&buf[..n]);
                if m.replay_everything {
                    let _ = back.send(&buf[..n]);
                }
                n_commands += 1;
                if m.forge_every.is_some_and(|k| n_commands.is_multiple_of(k)) {
                    for key in [&wrong, &LinkKey::none()] {
                        let mut out = [0_u8; MAX_DATAGRAM];
                        let forged = Datagram {
                            seq: u32::MAX - 1,
                            timestamp_us: 0,
                            message: Message::Command { pressures_pa: [600_000.0; 6], active: true },
                        };
                        let len = encode(&forged, key, Nonces::default(), &mut out);
                        let _ = back.send(&out[..len]);
                    }
                }
            }
        });
        let down = std::thread::Builder::new().name("proxy-down".into()).spawn(move || {
            let mut buf = [0_u8; 2048];
            while !stop2.load(Ordering::Relaxed) {
                let Ok(n) = b2.recv(&mut buf) else { continue };
                let Some(to) = *console2.lock().expect("lock") else { continue };
                let _ = f2.send_to(&buf[..n], to);
                if m.replay_everything {
                    let _ = f2.send_to(&buf[..n], to);
                }
            }
        });
        Self { addr, stop, threads: vec![up.expect("thread"), down.expect("thread")], first }
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

const KEY_HEX: &str = "3c1f9a0b7d2e4c6a8b0d1f3e5a7c9b1d2f4e6a8c0b2d4f6e8a1c3e5b7d9f0a2c";

fn key_file(dir: &std::path::Path, name: &str, hex: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, format!("{hex}\n")).expect("key file");
    p.to_str().expect("p").to_owned()
}

fn run_args<'a>(device: &'a str, duration: &'a str, out: &'a str) -> Vec<&'a str> {
    vec!["run", "--device", device, "--stage", "active-assistive", "--duration", duration, "--out", out, "--json"]
}

#[test]
fn a_second_console_is_refused_and_the_first_session_goes_on_undisturbed() {
    let emu = Emulator::start(&["--patient", "healthy", "--watchdog-ms", "250"]);
    let dir = temp_dir("link-second");
    let (first, second) = (dir.join("first.session"), dir.join("second.session"));
    let device = format!("udp://{}", emu.addr);
    let run = Command::new(tonus_bin())
        .args(run_args(&device, "3", first.to_str().expect("p")))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn run");
    emu.wait_for("active", Duration::from_secs(20)).expect("the first console drives the emulator");
    let o = tonus(&run_args(&device, "1", second.to_str().expect("p")));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("another console drives it"), "{}", stderr(&o));
    assert!(!second.exists(), "the refused console wrote no session");
    let refused = emu.wait_for("hello_refused", Duration::from_secs(5)).expect("the emulator reports the attempt");
    assert_eq!(refused["reason"], "busy");
    let o = run.wait_with_output().expect("wait");
    assert!(o.status.success(), "{} {}", stderr(&o), String::from_utf8_lossy(&o.stdout));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["trips"], serde_json::json!([]), "the first session undisturbed: {v}");
    // It said bye: the device is free for the next console.
    emu.wait_for("peer_left", Duration::from_secs(5)).expect("the first console left");
    let o = tonus(&run_args(&device, "0.5", second.to_str().expect("p")));
    assert!(o.status.success(), "{}", stderr(&o));
    let stats = emu.stop();
    assert_eq!(stats["refused_hellos"], 1, "{stats}");
}

#[test]
fn a_paired_link_drops_forged_and_replayed_datagrams_without_a_trip() {
    let dir = temp_dir("link-paired");
    let key = key_file(&dir, "pairing.key", KEY_HEX);
    let emu = Emulator::start(&["--patient", "healthy", "--watchdog-ms", "250", "--pairing-key-file", &key]);
    let proxy =
        Proxy::start(&emu.addr, Mischief { replay_everything: true, forge_every: Some(100), ..Mischief::default() });
    let out = dir.join("paired.session");
    let device = format!("udp://{}", proxy.addr);
    let mut args = run_args(&device, "1.5", out.to_str().expect("p"));
    args.extend(["--pairing-key-file", &key]);
    let o = tonus(&args);
    assert!(o.status.success(), "{} {}", stderr(&o), String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!(v["trips"], serde_json::json!([]), "{v}");
    assert!(v["link"]["replayed"].as_u64().expect("replayed") > 500, "every frame came twice: {v}");
    drop(proxy);
    let stats = emu.stop();
    assert!(stats["replayed"].as_u64().expect("replayed") > 500, "every command came twice: {stats}");
    assert!(stats["unauthenticated"].as_u64().expect("unauthenticated") >= 20, "forged commands: {stats}");
    // None of the forged 600 kPa commands reached the valves: the session never saw them.
    let r = tonus(&["report", out.to_str().expect("p"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
}

#[test]
fn a_recorded_hello_sent_again_takes_nothing_and_the_next_console_gets_the_device() {
    let dir = temp_dir("link-replayed-hello");
    let key = key_file(&dir, "pairing.key", KEY_HEX);
    let emu = Emulator::start(&["--patient", "healthy", "--watchdog-ms", "250", "--pairing-key-file", &key]);
    let proxy = Proxy::start(&emu.addr, Mischief::default());
    let out = dir.join("first.session");
    let device = format!("udp://{}", proxy.addr);
    let mut args = run_args(&device, "0.5", out.to_str().expect("p"));
    args.extend(["--pairing-key-file", &key]);
    let o = tonus(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let hello = proxy.first.lock().expect("lock").clone().expect("the hello was recorded");
    drop(proxy);
    // An attacker sends the recorded hello from other ports, over and over, while the next
    // console connects.
    let stop = Arc::new(AtomicBool::new(false));
    let (stop2, target) = (stop.clone(), emu.addr.clone());
    let flood = std::thread::Builder::new()
        .name("replayer".into())
        .spawn(move || {
            while !stop2.load(Ordering::Relaxed) {
                let s = UdpSocket::bind("127.0.0.1:0").expect("bind");
                let _ = s.send_to(&hello, &target);
                std::thread::sleep(Duration::from_millis(5));
            }
        })
        .expect("thread");
    let next = dir.join("next.session");
    let device = format!("udp://{}", emu.addr);
    let mut args = run_args(&device, "0.5", next.to_str().expect("p"));
    args.extend(["--pairing-key-file", &key]);
    let o = tonus(&args);
    stop.store(true, Ordering::Relaxed);
    flood.join().expect("join");
    assert!(o.status.success(), "the next console gets the device: {}", stderr(&o));
    let stats = emu.stop();
    assert!(stats["replayed"].as_u64().expect("replayed") >= 10, "the replays dropped and counted: {stats}");
}

#[test]
fn sim_only_options_are_refused_for_a_device() {
    let emu = Emulator::start(&["--patient", "healthy"]);
    let dir = temp_dir("link-sim-only");
    let out = dir.join("s.session");
    let device = format!("udp://{}", emu.addr);
    for extra in [["--patient", "impaired"], ["--seed", "9"]] {
        let mut args = run_args(&device, "0.5", out.to_str().expect("p"));
        args.extend(extra);
        let o = tonus(&args);
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        assert!(stderr(&o).contains("on --device udp://"), "{extra:?}: {}", stderr(&o));
    }
    assert!(!out.exists());
    let _stats = emu.stop();
}

#[test]
fn a_keyed_device_refuses_a_console_without_its_key() {
    let dir = temp_dir("link-keys");
    let key = key_file(&dir, "pairing.key", KEY_HEX);
    let wrong = key_file(&dir, "wrong.key", &"77".repeat(32));
    let emu = Emulator::start(&["--patient", "healthy", "--pairing-key-file", &key]);
    let device = format!("udp://{}", emu.addr);
    let out = dir.join("s.session");
    let o = tonus(&run_args(&device, "0.5", out.to_str().expect("p")));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("it needs the pairing key; give it with --pairing-key-file"), "{}", stderr(&o));
    let mut args = run_args(&device, "0.5", out.to_str().expect("p"));
    args.extend(["--pairing-key-file", &wrong]);
    let o = tonus(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no answer from the device"), "{}", stderr(&o));
    assert!(!out.exists());
    let refused = emu.wait_for("hello_refused", Duration::from_secs(5)).expect("refusal reported");
    assert_eq!(refused["reason"], "key_required");
    let stats = emu.stop();
    assert!(stats["unauthenticated"].as_u64().expect("n") >= 2, "{stats}");
    // A key file that holds no key is named.
    let bad = key_file(&dir, "bad.key", "12ab");
    let o = tonus(&["emulate", "--listen", "127.0.0.1:0", "--pairing-key-file", &bad]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--pairing-key-file") && stderr(&o).contains("64 hexadecimal digits"),
        "{}",
        stderr(&o)
    );
    // Without a key, only the loopback address.
    let o = tonus(&["emulate", "--listen", "0.0.0.0:0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("allowed only on the loopback address"), "{}", stderr(&o));
}

#[test]
fn the_device_s_watchdog_mid_session_trips_device_link_lost_naming_it() {
    let emu = Emulator::start(&["--patient", "healthy", "--watchdog-ms", "20"]);
    // The commands vanish for 300 ms while the frames still come: the device's watchdog sends it
    // to its safe state, and its frames say so.
    let proxy = Proxy::start(&emu.addr, Mischief { blackhole_commands_secs: Some((1.0, 1.3)), ..Mischief::default() });
    let dir = temp_dir("link-safe-state");
    let out = dir.join("s.session");
    let device = format!("udp://{}", proxy.addr);
    let mut args = run_args(&device, "4", out.to_str().expect("p"));
    args.extend(["--watchdog-ms", "1000"]);
    let o = tonus(&args);
    assert_eq!(o.status.code(), Some(3), "{} {}", stderr(&o), String::from_utf8_lossy(&o.stdout));
    let v = json(&o);
    assert_eq!(v["trips"][0]["cause"], "device_link_lost", "{v}");
    let detail = v["trips"][0]["detail"].as_str().expect("detail");
    assert!(detail.contains("the device's own watchdog put it in its safe state"), "{detail}");
    emu.wait_for("watchdog_safe_state", Duration::from_secs(5)).expect("the emulator's own report");
    drop(proxy);
    let _stats = emu.stop();
}
