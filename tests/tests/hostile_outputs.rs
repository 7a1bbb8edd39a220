//! Issue 23, kinds 1, 2, 7 and 9 driven through the binary: outputs never land on anything but
//! a regular file, never on an input or a file of a data folder, temporary files never follow
//! a planted link, error paths survive a closed standard error, an interrupted assessment
//! leaves nothing half-written, advice is accepted when followed, and drops are counted.

use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;
use tonus_tests::{json, simulate_healthy, stderr, temp_dir, tonus, tonus_bin};

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn simulate_fast(out: &Path) {
    let o = simulate_healthy(&["--stage", "active", "--duration", "1", "--out", p(out)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn mkfifo(path: &Path) {
    let o = Command::new("mkfifo").arg(path).output().expect("mkfifo");
    assert!(o.status.success(), "mkfifo: {}", String::from_utf8_lossy(&o.stderr));
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn overwrite_onto_a_link_a_fifo_or_a_socket_is_refused_and_the_node_stays() {
    let dir = temp_dir("hostile-special");
    let s = dir.join("s.session");
    simulate_fast(&s);
    // A link to a file the user cares about: with --overwrite the old code replaced the link
    // with a regular file (and, through rename, would have done the same to /dev/full).
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, b"keep me").expect("victim");
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(&victim, &link).expect("symlink");
    let fifo = dir.join("fifo.csv");
    mkfifo(&fifo);
    let sock_path = dir.join("sock.csv");
    let _sock = std::os::unix::net::UnixListener::bind(&sock_path).expect("socket");
    for (out, kind) in [(&link, "a symbolic link"), (&fifo, "a fifo"), (&sock_path, "a socket")] {
        for opt in ["--csv", "--c3d"] {
            let o = tonus(&["export", p(&s), opt, p(out), "--overwrite"]);
            assert_eq!(o.status.code(), Some(2), "{opt} {}: {}", out.display(), stderr(&o));
            let e = stderr(&o);
            assert!(e.contains(&format!("{opt} {} is {kind}", out.display())), "{e}");
            assert!(e.contains("only to a regular file"), "{e}");
        }
    }
    assert!(std::fs::symlink_metadata(&link).expect("link").file_type().is_symlink(), "the link is still a link");
    assert_eq!(std::fs::read(&victim).expect("victim"), b"keep me");
    assert!(std::fs::symlink_metadata(&fifo).expect("fifo").file_type().is_fifo(), "the fifo is still a fifo");
    assert!(std::fs::symlink_metadata(&sock_path).expect("sock").file_type().is_socket());
    // The same for a session output, a robot config and the HTML progress report.
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        "1",
        "--fast",
        "--out",
        p(&link),
        "--overwrite",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a symbolic link"), "{}", stderr(&o));
    let o = tonus(&["identify", "--device", "sim", "--out", p(&fifo), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a fifo"), "{}", stderr(&o));
    let data = dir.join("data");
    let o = tonus(&["patient", "add", "P-001", "--data", p(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tonus(&["progress", "P-001", "--data", p(&data), "--html", p(&link), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--html") && stderr(&o).contains("is a symbolic link"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).expect("victim"), b"keep me");
    // Nothing was left beside them.
    assert_eq!(names(&dir), ["data", "fifo.csv", "link.csv", "s.session", "sock.csv", "victim.txt"]);
}

#[test]
fn an_output_onto_an_input_is_refused_even_with_overwrite() {
    let dir = temp_dir("hostile-input");
    let plan = dir.join("plan.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/plans/assist_as_needed.ron"), &plan)
        .expect("plan");
    let before = std::fs::read(&plan).expect("plan");
    let o =
        tonus(&["simulate", "--plan", p(&plan), "--patient", "healthy", "--fast", "--out", p(&plan), "--overwrite"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input --plan"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&plan).expect("plan"), before, "the plan is untouched");
    let robot = dir.join("robot.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/robot/simulator.ron"), &robot).expect("robot");
    let before = std::fs::read(&robot).expect("robot");
    let o = tonus(&["assess", "--device", "sim", "--posture", "0.35,0.175", "--robot", p(&robot), "--out", p(&robot)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input --robot"), "{}", stderr(&o));
    let o = tonus(&[
        "assess",
        "--device",
        "sim",
        "--posture",
        "0.35,0.175",
        "--robot",
        p(&robot),
        "--out",
        p(&robot),
        "--overwrite",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&robot).expect("robot"), before, "the robot config is untouched");
}

#[test]
fn an_output_onto_a_file_of_a_data_folder_is_refused() {
    let dir = temp_dir("hostile-datafolder");
    let data = dir.join("data");
    let o = tonus(&["patient", "add", "P-002", "--data", p(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        "1",
        "--fast",
        "--pseudonym",
        "P-002",
        "--data",
        p(&data),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let session = std::fs::read_dir(data.join("sessions"))
        .expect("sessions")
        .map(|e| e.expect("entry").path())
        .find(|p| p.extension().is_some_and(|e| e == "session"))
        .expect("a session");
    let index = data.join("registry.sqlite");
    let patient = std::fs::read_dir(data.join("patients")).expect("patients").next().expect("one").expect("e").path();
    let outside = dir.join("s.session");
    simulate_fast(&outside);
    let kept: Vec<(std::path::PathBuf, Vec<u8>)> =
        [&session, &index, &patient].iter().map(|f| ((*f).clone(), std::fs::read(f).expect("read"))).collect();
    for target in [&session, &index, &patient] {
        let o = tonus(&["export", p(&outside), "--csv", p(target), "--overwrite"]);
        assert_eq!(o.status.code(), Some(2), "{}: {}", target.display(), stderr(&o));
        assert!(stderr(&o).contains("is in the data folder"), "{}", stderr(&o));
        let o = tonus(&["progress", "P-002", "--data", p(&data), "--html", p(target), "--overwrite"]);
        assert_eq!(o.status.code(), Some(2), "{}: {}", target.display(), stderr(&o));
        assert!(stderr(&o).contains("is in the data folder"), "{}", stderr(&o));
    }
    // A new file in the folder too (a session there would be one the index never knows).
    let stray = data.join("sessions").join("stray.session");
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        "1",
        "--fast",
        "--out",
        p(&stray),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stray.exists());
    for (f, bytes) in kept {
        assert_eq!(std::fs::read(&f).expect("read"), bytes, "{} is untouched", f.display());
    }
    let o = tonus(&["registry", "check", "--data", p(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_planted_link_at_a_partial_name_is_never_written_through() {
    let dir = temp_dir("hostile-partial");
    let s = dir.join("s.session");
    simulate_fast(&s);
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, b"keep me").expect("victim");
    // Links at the names the old code used, and at names of the new form.
    for name in [".x.csv.partial", ".x.csv.AAAAAAAAAAAA.partial", ".x.c3d.partial", ".x.c3d.zzzzzzzzzzzz.partial"] {
        std::os::unix::fs::symlink(&victim, dir.join(name)).expect("plant");
    }
    let (csv, c3d) = (dir.join("x.csv"), dir.join("x.c3d"));
    let o = tonus(&["export", p(&s), "--csv", p(&csv), "--c3d", p(&c3d)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).expect("victim"), b"keep me", "nothing was written through a link");
    assert!(std::fs::read_to_string(&csv).expect("csv").starts_with("t_s,"), "the CSV is whole");
    assert!(std::fs::symlink_metadata(&csv).expect("csv").file_type().is_file());
    assert!(std::fs::metadata(&c3d).expect("c3d").len() > 512);
    // The assessment writes its session whole beside --out the same way.
    for name in [".a.session.partial", ".a.session.recording", ".a.session.assessed"] {
        std::os::unix::fs::symlink(&victim, dir.join(name)).expect("plant");
    }
    let a = dir.join("a.session");
    let o = tonus(&["assess", "--device", "sim", "--posture", "0.35,0.175", "--pulse-rounds", "1", "--out", p(&a)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&victim).expect("victim"), b"keep me");
    let r = tonus(&["report", p(&a), "--json"]);
    assert!(r.status.success() && stderr(&r).is_empty(), "a whole, closed file: {}", stderr(&r));
}

#[test]
fn an_error_with_standard_error_a_closed_pipe_is_no_panic() {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let status = Command::new(tonus_bin())
        .args(["report", "/nonexistent/tonus-test.session"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(writer)
        .status()
        .expect("run");
    assert_eq!(status.code(), Some(2), "an error, not a panic (101)");
    // And with both standard output and standard error closed pipes, a command that prints.
    let dir = temp_dir("hostile-pipes");
    let s = dir.join("s.session");
    simulate_fast(&s);
    let (r1, w1) = std::io::pipe().expect("pipe");
    let (r2, w2) = std::io::pipe().expect("pipe");
    drop((r1, r2));
    let status = Command::new(tonus_bin())
        .args(["report", p(&s)])
        .stdin(Stdio::null())
        .stdout(w1)
        .stderr(w2)
        .status()
        .expect("run");
    assert_ne!(status.code(), Some(101), "no panic");
}

#[test]
fn an_interrupted_simulated_assessment_leaves_nothing_half_written() {
    let dir = temp_dir("hostile-assess-int");
    // Signals at several moments: before, during and after the writing. Whatever the moment,
    // --out is either absent or a whole, closed session, and no partial file stays.
    for (i, wait_ms) in [30_u64, 150, 400, 800, 1500].into_iter().enumerate() {
        let out = dir.join(format!("a{i}.session"));
        let mut child = Command::new(tonus_bin())
            .args(["assess", "--device", "sim", "--posture", "0.35,0.175", "--out", p(&out)])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        std::thread::sleep(Duration::from_millis(wait_ms));
        let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
        let status = child.wait().expect("wait");
        if out.exists() {
            let r = tonus(&["report", p(&out), "--json"]);
            assert!(r.status.success() && stderr(&r).is_empty(), "after {wait_ms} ms ({status}): {}", stderr(&r));
        }
    }
    let left: Vec<String> = names(&dir).into_iter().filter(|n| n.starts_with('.')).collect();
    assert!(left.is_empty(), "partial files left: {left:?}");
}

#[test]
fn the_advised_damping_ratio_is_accepted() {
    // Patients' damping on a sweep: each refusal's advice, followed, is accepted.
    for be in ["10.03", "20.07", "30.11", "41.29", "52.37", "63.41", "74.57", "85.63", "96.71", "107.89"] {
        let o = tonus(&["damping", "--zeta", "0.01", "--me", "2", "--be", be, "--ke", "300"]);
        assert_eq!(o.status.code(), Some(2), "B_e {be}: {}", stderr(&o));
        let e = stderr(&o);
        let advised = e.rsplit_once("choose ζ ≥ ").map(|(_, a)| a.trim().to_owned()).expect("advice");
        let o = tonus(&["damping", "--zeta", &advised, "--me", "2", "--be", be, "--ke", "300", "--json"]);
        assert!(o.status.success(), "B_e {be}: advised {advised}, refused: {}", stderr(&o));
    }
}

#[test]
fn messages_give_numbers_and_reasons_in_words() {
    let o = tonus(&["damping", "--zeta", "0.5", "--me", "1e300", "--be", "1e300", "--ke", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("00000000"), "no 300-digit numbers: {}", stderr(&o));
    let o = tonus(&["assess", "--device", "sim", "--posture", "5,5", "--out", "/tmp/tonus-never.session"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("Some(") && !stderr(&o).contains("[["), "no Rust debug text: {}", stderr(&o));
    assert!(stderr(&o).contains("(5.0000, 5.0000) m") || stderr(&o).contains("5,5"), "{}", stderr(&o));
    let dir = temp_dir("hostile-messages");
    let protocol = dir.join("far.ron");
    let shipped =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/protocols/seed000_tracking.ron"))
            .expect("protocol");
    std::fs::write(&protocol, shipped.replacen("amplitude_m: 0.040", "amplitude_m: 0.45", 1)).expect("write");
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--duration",
        "1",
        "--protocol",
        p(&protocol),
        "--out",
        p(&dir.join("x.session")),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(!e.trim_end().ends_with("cannot be followed"), "a reason is given: {e}");
}

#[test]
fn report_counts_what_the_loop_and_the_recorder_dropped() {
    let dir = temp_dir("hostile-dropped");
    let s = dir.join("s.session");
    let o = tonus(&["run", "--device", "sim", "--stage", "active", "--duration", "1", "--out", p(&s), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = tonus(&["report", p(&s), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert!(v["dropped_events"].is_u64(), "{v}");
    assert!(v["dropped_samples"].is_u64(), "{v}");
}

#[test]
fn an_output_given_by_a_relative_path_is_written_readable_as_a_plain_file() {
    // Every whole-file output by a relative path was refused as "being written by another
    // process" (its own partial file, spelled another way), and written 0600.
    let dir = temp_dir("hostile-relative");
    let s = dir.join("s.session");
    simulate_fast(&s);
    std::fs::create_dir_all(dir.join("sub")).expect("sub");
    for out in ["plain.csv", "./dot.csv", "sub/in.csv"] {
        let o = Command::new(tonus_bin())
            .current_dir(&dir)
            .args(["export", "s.session", "--csv", out])
            .output()
            .expect("tonus");
        assert!(o.status.success(), "{out}: {}", stderr(&o));
        let m = std::fs::metadata(dir.join(out)).expect("written");
        // The umask of the test run decides the rest; the group and others may read as they
        // would a file written directly (tempfile's own mode is 0600).
        let umask_allows_read = {
            let probe = dir.join(format!(".probe-{}", out.replace('/', "_")));
            std::fs::write(&probe, b"x").expect("probe");
            let mode =
                std::os::unix::fs::PermissionsExt::mode(&std::fs::metadata(&probe).expect("probe").permissions());
            std::fs::remove_file(&probe).expect("probe");
            mode & 0o777
        };
        assert_eq!(std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o777, umask_allows_read, "{out}");
    }
    assert_eq!(names(&dir), ["dot.csv", "plain.csv", "s.session", "sub"]);
}

#[test]
fn a_hard_link_or_a_linked_path_into_a_data_folder_cannot_be_recorded_into() {
    let dir = temp_dir("hostile-hardlink");
    let data = dir.join("data");
    assert!(tonus(&["patient", "add", "P-001", "--data", p(&data)]).status.success());
    let o = simulate_healthy(&["--stage", "passive", "--duration", "1", "--data", p(&data), "--pseudonym", "P-001"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let session = std::fs::read_dir(data.join("sessions")).expect("sessions").next().expect("one").expect("e").path();
    let before = std::fs::read(&session).expect("session");
    let record = |out: &Path, overwrite: bool| {
        let mut args = vec!["--stage", "passive", "--duration", "0.2", "--out", p(out)];
        if overwrite {
            args.push("--overwrite");
        }
        simulate_healthy(&args)
    };
    // A hard link to the registered session: recording grows a file in place, so it went
    // through the link and rewrote the session.
    let hard = dir.join("hard.session");
    std::fs::hard_link(&session, &hard).expect("hard link");
    let o = record(&hard, true);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("has 2 names (hard links)"), "{}", stderr(&o));
    // A link to a data subfolder, then a folder still to be made and `..` back: lexically no
    // ancestor is the data folder; the kernel resolves it to the session, without --overwrite.
    std::os::unix::fs::symlink(data.join("plans"), dir.join("plink")).expect("link");
    let name = session.file_name().expect("name").to_str().expect("utf-8");
    let sneaky = dir.join(format!("plink/fresh/../../sessions/{name}"));
    let o = record(&sneaky, false);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is in the data folder"), "{}", stderr(&o));
    let planted = dir.join("plink/new/../../sessions/planted.session");
    let o = record(&planted, false);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!data.join("sessions/planted.session").exists());
    assert_eq!(std::fs::read(&session).expect("session"), before, "the registered session is untouched");
    let o = tonus(&["registry", "check", "--data", p(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn an_output_with_a_name_of_nearly_255_bytes_is_written() {
    // The partial file's name adds 22 bytes to the output's: a valid name of 234–255 bytes
    // could not be written ("File name too long").
    let dir = temp_dir("hostile-long-name");
    let s = dir.join("s.session");
    simulate_fast(&s);
    let name = format!("{}.csv", "a".repeat(250));
    let out = dir.join(&name);
    let o = tonus(&["export", p(&s), "--csv", p(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.is_file());
    assert_eq!(names(&dir), [name, "s.session".to_owned()]);
}
