//! Outputs never collide and never half-exist (issue 10, item 2): an output onto an input, two
//! outputs on one path and a second writer of a path being written are refused, and what was
//! there is untouched.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tonus_tests::{json, stderr, temp_dir, tonus, tonus_bin};

fn simulate_fast(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["simulate", "--stage", "active", "--patient", "healthy", "--duration", "1", "--fast"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", out.to_str().expect("utf-8")]);
    tonus(&args)
}

fn samples_in(session: &Path) -> u64 {
    let o = tonus(&["report", session.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    json(&o)["samples"].as_u64().expect("samples")
}

#[test]
fn an_export_onto_its_input_is_refused_and_the_session_kept() {
    let dir = temp_dir("out-onto-input");
    let s = dir.join("s.session");
    assert!(simulate_fast(&s, &[]).status.success());
    let before = std::fs::read(&s).expect("read");
    for opt in ["--csv", "--c3d"] {
        let same = dir.join(".").join("s.session");
        let o = tonus(&["export", s.to_str().expect("p"), opt, same.to_str().expect("p"), "--overwrite"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(&format!("{opt} ")) && stderr(&o).contains("is the input FILE"), "{}", stderr(&o));
    }
    let o = tonus(&["rerun", s.to_str().expect("p"), "--out", s.to_str().expect("p"), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--out ") && stderr(&o).contains("is the input FILE"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&s).expect("read"), before, "the session is untouched");
}

#[test]
fn two_outputs_on_one_path_are_refused_before_either_is_written() {
    let dir = temp_dir("out-two-on-one");
    let s = dir.join("s.session");
    assert!(simulate_fast(&s, &[]).status.success());
    let x = dir.join("x.out");
    let o =
        tonus(&["export", s.to_str().expect("p"), "--csv", x.to_str().expect("p"), "--c3d", x.to_str().expect("p")]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--csv and --c3d name one file"), "{}", stderr(&o));
    assert!(!x.exists());
    // An output that is a folder is named by the option that gave it.
    let o = tonus(&["export", s.to_str().expect("p"), "--c3d", dir.to_str().expect("p")]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("--c3d {} is a folder", dir.display())), "{}", stderr(&o));
    // Apart, both are written whole, and nothing is left beside them.
    let (csv, c3d) = (dir.join("x.csv"), dir.join("x.c3d"));
    let o = tonus(&[
        "export",
        s.to_str().expect("p"),
        "--csv",
        csv.to_str().expect("p"),
        "--c3d",
        c3d.to_str().expect("p"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv_text = std::fs::read_to_string(&csv).expect("csv");
    assert_eq!(csv_text.lines().count(), 1 + 1000, "a header and a row a tick");
    assert!(c3d.metadata().expect("c3d").len() > 512);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".partial")), "{names:?}");
}

#[test]
fn a_second_writer_of_a_session_being_written_is_refused_and_the_first_is_undisturbed() {
    let dir = temp_dir("out-two-writers");
    let s = dir.join("s.session");
    // The first writer: 8 s in real time (room for a loaded machine to start the second).
    let mut first = Command::new(tonus_bin())
        .args(["simulate", "--stage", "active", "--patient", "healthy", "--duration", "8", "--out"])
        .arg(&s)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let give_up = Instant::now() + Duration::from_secs(20);
    while !s.exists() {
        assert!(Instant::now() < give_up, "the first writer never created its file");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = simulate_fast(&s, &["--overwrite"]);
    let status = first.wait().expect("wait");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is being written by another process"), "{}", stderr(&o));
    assert!(status.success(), "the first writer failed");
    assert_eq!(samples_in(&s), 8000, "the first writer's session is whole");
    // Once the first has ended, the path is free.
    assert!(simulate_fast(&s, &["--overwrite"]).status.success());
    assert_eq!(samples_in(&s), 1000);
}

#[test]
fn identify_does_not_write_over_its_pairing_key() {
    let dir = temp_dir("out-identify-key");
    let key = dir.join("pairing.key");
    let hex = "3c1f9a0b7d2e4c6a8b0d1f3e5a7c9b1d2f4e6a8c0b2d4f6e8a1c3e5b7d9f0a2c";
    std::fs::write(&key, hex).expect("key");
    let k = key.to_str().expect("p");
    let o = tonus(&["identify", "--device", "sim", "--out", k, "--pairing-key-file", k, "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input --pairing-key-file"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&key).expect("key"), hex, "the key file untouched");
}

#[test]
fn links_at_an_output_or_its_partial_name_are_not_followed_and_identify_keeps_its_base() {
    let dir = temp_dir("out-links");
    let session = dir.join("s.session");
    let s = session.to_str().expect("p");
    let o = tonus(&["simulate", "--stage", "passive", "--patient", "none", "--duration", "0.5", "--fast", "--out", s]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A link put at the partial name does not redirect the write.
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "keep me").expect("victim");
    std::os::unix::fs::symlink(&victim, dir.join(".y.csv.partial")).expect("link");
    let y = dir.join("y.csv");
    let o = tonus(&["export", s, "--csv", y.to_str().expect("p")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&victim).expect("victim"), "keep me");
    assert!(!std::fs::symlink_metadata(&y).expect("y").file_type().is_symlink(), "y.csv is a file of its own");
    // A dangling link at the output is something there, and not a regular file: refused even
    // with --overwrite (issue 23: an output never replaces a link), and it stays.
    let dangling = dir.join("dangling.csv");
    std::os::unix::fs::symlink(dir.join("nowhere.csv"), &dangling).expect("link");
    for extra in [&[][..], &["--overwrite"][..]] {
        let mut args = vec!["export", s, "--csv", dangling.to_str().expect("p")];
        args.extend_from_slice(extra);
        let o = tonus(&args);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("is a symbolic link"), "{}", stderr(&o));
    }
    assert!(std::fs::symlink_metadata(&dangling).expect("link").file_type().is_symlink());
    assert!(!dir.join("nowhere.csv").exists(), "nothing was created through it");
    // identify does not write over its base config.
    let base = dir.join("robot.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/robot/simulator.ron"), &base).expect("copy");
    let b = base.to_str().expect("p");
    let o = tonus(&["identify", "--device", "sim", "--robot", b, "--out", b, "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input --robot"), "{}", stderr(&o));
}
