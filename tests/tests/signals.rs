//! SIGINT, SIGTERM and SIGHUP end every long command promptly, the same way: `simulate` and
//! `run` save what they recorded, `identify` writes nothing, and a command that does not stop
//! by itself is ended at once with its half-written output removed. (Prompt means here: well
//! before the command would have ended; the bound of one second is not timed on this VM.)

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tonus_tests::{json, stderr, temp_dir, tonus, tonus_bin};

fn spawn(args: &[&str]) -> Child {
    Command::new(tonus_bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tonus")
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill").args([sig, &child.id().to_string()]).status().expect("kill");
    assert!(ok.success());
}

/// Waits until `path` exists (the command is under way), then a little.
fn wait_for_file(path: &std::path::Path) {
    let give_up = Instant::now() + Duration::from_mins(1);
    while !path.exists() {
        assert!(Instant::now() < give_up, "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
}

/// Sends `sig` and waits for the end; returns the output and how long the end took.
fn end_with(child: Child, sig: &str) -> (std::process::Output, Duration) {
    let sent = Instant::now();
    signal(&child, sig);
    let o = child.wait_with_output().expect("wait");
    (o, sent.elapsed())
}

#[test]
fn sighup_ends_a_real_time_simulation_which_saves_what_it_recorded() {
    let dir = temp_dir("sig-simulate");
    let out = dir.join("s.session");
    let p = out.to_str().expect("p");
    let child = spawn(&["simulate", "--stage", "passive", "--patient", "healthy", "--duration", "120", "--out", p]);
    wait_for_file(&out);
    let (o, took) = end_with(child, "-HUP");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(took < Duration::from_secs(10), "took {took:?}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("interrupted: the session was saved"), "{o:?}");
    let r = tonus(&["report", p, "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).is_empty(), "a closed file, not a recovered one: {}", stderr(&r));
}

#[test]
fn sigterm_and_sighup_end_a_real_time_run_which_saves_and_prints_its_summary() {
    for sig in ["-TERM", "-HUP", "-INT"] {
        let dir = temp_dir(&format!("sig-run{sig}"));
        let out = dir.join("r.session");
        let p = out.to_str().expect("p");
        let child = spawn(&["run", "--device", "sim", "--stage", "passive", "--duration", "120", "--out", p, "--json"]);
        wait_for_file(&out);
        let (o, took) = end_with(child, sig);
        assert!(o.status.success(), "{sig}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(took < Duration::from_secs(10), "{sig}: took {took:?}");
        let v = json(&o);
        assert!(v["loop"]["ticks"].as_u64().expect("ticks") < 60_000, "{sig}: {v}");
        assert_eq!(v["interrupted"], true, "{sig}: {v}");
        let r = tonus(&["report", p, "--json"]);
        assert!(r.status.success() && stderr(&r).is_empty(), "{sig}: {}", stderr(&r));
    }
}

#[test]
fn sigterm_ends_a_long_identification_within_its_level_and_writes_nothing() {
    let dir = temp_dir("sig-identify");
    let out = dir.join("robot.ron");
    let p = out.to_str().expect("p");
    // Levels of 60 s: the signal comes in the middle of the first one.
    let child = spawn(&["identify", "--device", "sim", "--out", p, "--level-secs", "60", "--levels", "50"]);
    std::thread::sleep(Duration::from_millis(1500));
    let (o, took) = end_with(child, "-TERM");
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(took < Duration::from_secs(10), "took {took:?}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted: nothing written"), "{o:?}");
    assert!(!out.exists());
}

#[test]
fn a_command_that_does_not_stop_by_itself_is_ended_and_leaves_nothing_half_written() {
    // `bench record` writes a long session to a temporary file, then reads it back.
    let child = spawn(&["bench", "record", "--minutes", "120"]);
    let path = std::env::temp_dir().join(format!("tonus-bench-record-{}.session", child.id()));
    wait_for_file(&path);
    let (o, took) = end_with(child, "-HUP");
    assert_eq!(o.status.code(), Some(128 + 1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(took < Duration::from_secs(10), "took {took:?}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted (SIGHUP)"), "{o:?}");
    assert!(!path.exists(), "the half-written file was removed");
}
