//! `tonus simulate` and `tonus report` end to end: the JSON contract, determinism, real time,
//! and bad input.

use std::time::Instant;
use tonus_tests::{json, stderr, stdout, temp_dir, tonus};

const SEGMENT_KEYS: [&str; 8] = [
    "stage",
    "start_secs",
    "duration_secs",
    "mean_distance_m",
    "mean_abs_error_movement_m",
    "mean_abs_error_cross_m",
    "mean_abs_force_movement_n",
    "mean_abs_force_cross_n",
];

#[test]
fn simulate_then_report_json_contract() {
    let dir = temp_dir("contract");
    let out = dir.join("run.session");
    let out_s = out.to_str().expect("path");
    let o = tonus(&[
        "simulate",
        "--stage",
        "active-assistive",
        "--patient",
        "healthy",
        "--duration",
        "6",
        "--seed",
        "4",
        "--fast",
        "--out",
        out_s,
        "--switch",
        "active@3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // With --json and no terminal: one JSON line on stdout, nothing on stderr.
    assert!(stderr(&o).is_empty(), "stderr: {}", stderr(&o));
    assert_eq!(stdout(&o).lines().count(), 1);
    assert_eq!(json(&o)["ticks"], serde_json::json!(6000));

    let r = tonus(&["report", out_s, "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    assert_eq!(v["trips"], serde_json::json!([]));
    let segs = v["segments"].as_array().expect("segments");
    assert_eq!(segs.len(), 2);
    for s in segs {
        for k in SEGMENT_KEYS {
            assert!(s.get(k).is_some(), "segment lacks {k}: {s}");
        }
    }
    assert_eq!(segs[0]["stage"], "active-assistive");
    assert_eq!(segs[1]["stage"], "active");
    assert!((segs[0]["duration_secs"].as_f64().expect("d") - 3.0).abs() < 1e-6);
    assert!((segs[1]["start_secs"].as_f64().expect("s") - 3.0).abs() < 1e-6);
    let dist = segs[0]["mean_distance_m"].as_f64().expect("distance");
    assert!(dist > 0.0 && dist < 0.01, "a healthy patient tracks within millimetres, got {dist} m");

    // The readable table names the stages too.
    let t = tonus(&["report", out_s]);
    assert!(t.status.success());
    assert!(stdout(&t).contains("active-assistive") && stdout(&t).contains("no safety trips"));
}

#[test]
fn same_seed_same_file_bytes() {
    let dir = temp_dir("determinism");
    let run = |name: &str, seed: &str| {
        let p = dir.join(name);
        // One start time for all three (a run that crosses a second would record another).
        let o = tonus(&[
            "simulate",
            "--stage",
            "active",
            "--patient",
            "impaired",
            "--duration",
            "3",
            "--seed",
            seed,
            "--fast",
            "--started-unix-secs",
            "1765800000",
            "--out",
            p.to_str().expect("p"),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(p).expect("read")
    };
    let a = run("a", "9");
    let b = run("b", "9");
    let c = run("c", "10");
    assert!(a == b, "same seed gave different files");
    assert!(a != c, "different seeds gave the same file");
}

/// `simulate` of 1 s with one more option `opt VALUE` into `out`.
fn simulate_1s_with(opt: &str, value: &str, out: &std::path::Path) -> std::process::Output {
    let args =
        ["simulate", "--stage", "active", "--patient", "healthy", "--duration", "1", "--fast", opt, value, "--out"];
    let mut all: Vec<&str> = args.to_vec();
    all.push(out.to_str().expect("p"));
    tonus(&all)
}

#[test]
fn a_start_time_that_is_not_whole_seconds_is_refused_before_any_file() {
    let out = temp_dir("started-unix-secs").join("s.session");
    for bad in ["yesterday", "-5", "1.5"] {
        let o = simulate_1s_with("--started-unix-secs", bad, &out);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains("--started-unix-secs"), "{bad}: {}", stderr(&o));
        assert!(!out.exists(), "{bad}: a refused run wrote a file");
    }
}

#[test]
fn a_pseudonym_with_a_control_character_is_refused() {
    let out = temp_dir("pseudonym-control").join("s.session");
    for bad in ["P-1\nforged: line", "P-\u{1b}[31mred", "P\u{202e}1-P"] {
        let o = simulate_1s_with("--pseudonym", bad, &out);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("must not hold control characters"), "{}", stderr(&o));
        assert!(!out.exists());
    }
    let o = simulate_1s_with("--pseudonym", &"P".repeat(65), &out);
    assert!(stderr(&o).contains("must be at most 64 characters, got 65"), "{}", stderr(&o));
}

#[test]
fn without_fast_it_runs_in_real_time() {
    let dir = temp_dir("realtime");
    let p = dir.join("rt");
    let started = Instant::now();
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "none",
        "--duration",
        "0.5",
        "--out",
        p.to_str().expect("p"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Only a lower bound: a slow machine may take longer, never shorter than real time.
    assert!(started.elapsed().as_secs_f64() >= 0.45, "0.5 s of simulation finished in {:?}", started.elapsed());
}

#[test]
#[allow(clippy::too_many_lines)] // a table of cases
fn bad_input_exits_2_naming_the_problem() {
    let dir = temp_dir("bad");
    let out = dir.join("x");
    let out_s = out.to_str().expect("p");
    let cases: [(&[&str], &str); 13] = [
        (&["simulate", "--stage", "sideways", "--patient", "none", "--duration", "1", "--out", out_s], "sideways"),
        (
            &["simulate", "--stage", "passive", "--patient", "none", "--duration", "-5", "--out", out_s],
            "must be more than 0 and at most 86400 s, got -5 s",
        ),
        (&["simulate", "--stage", "passive", "--patient", "none", "--duration", "1e30", "--out", out_s], "duration"),
        (&["simulate", "--stage", "passive", "--patient", "none", "--duration", "0.0001", "--out", out_s], "duration"),
        (&["simulate", "--stage", "passive", "--patient", "zombie", "--duration", "1", "--out", out_s], "zombie"),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "1",
                "--target-x",
                "0.9",
                "--out",
                out_s,
            ],
            "workspace",
        ),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "1",
                "--amplitude",
                "0",
                "--target-x",
                "0.55",
                "--target-y",
                "0.38",
                "--out",
                out_s,
            ],
            "out of reach",
        ),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "1",
                "--mech-stiffness",
                "4000",
                "--out",
                out_s,
            ],
            "cannot be realised",
        ),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "1",
                "--switch",
                "active@0",
                "--out",
                out_s,
            ],
            "--switch",
        ),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "1",
                "--fault",
                "melt@1",
                "--out",
                out_s,
            ],
            "melt",
        ),
        (
            &[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "2",
                "--fault",
                "force-spike@9",
                "--out",
                out_s,
            ],
            "would never happen",
        ),
        (&["simulate", "--stage", "passive", "--patient", "none", "--duration", "1", "--out", "/"], "folder"),
        (&["report", "/nonexistent/session.file"], "/nonexistent/session.file"),
    ];
    for (args, needle) in cases {
        let o = tonus(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: stderr does not name '{needle}': {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?} panicked");
    }
    assert!(!out.exists(), "no file is written when the input is bad");
}

#[test]
fn an_existing_file_is_not_replaced_without_overwrite() {
    let dir = temp_dir("overwrite");
    let p = dir.join("s");
    let p_s = p.to_str().expect("p");
    let args = ["simulate", "--stage", "passive", "--patient", "none", "--duration", "0.5", "--fast", "--out", p_s];
    assert!(tonus(&args).status.success());
    let before = std::fs::read(&p).expect("read");
    let o = tonus(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&p).expect("read"), before, "the recorded session was touched");
    let mut again = args.to_vec();
    again.push("--overwrite");
    assert!(tonus(&again).status.success());
}

#[test]
fn garbage_and_empty_files_are_refused_by_name() {
    let dir = temp_dir("garbage");
    let garbage = dir.join("garbage.bin");
    std::fs::write(&garbage, b"\x00\x01 this is not a session at all").expect("write");
    let empty = dir.join("empty");
    std::fs::write(&empty, b"").expect("write");
    for (p, needle) in [(&garbage, "not a Tonus session"), (&empty, "empty")] {
        let o = tonus(&["report", p.to_str().expect("p"), "--json"]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(p.to_str().expect("p")) && stderr(&o).contains(needle), "{}", stderr(&o));
        assert!(stdout(&o).is_empty());
    }
}

#[test]
fn a_bad_robot_config_is_named() {
    let dir = temp_dir("robot");
    let robot = dir.join("robot.ron");
    let text = control_core::config::SIMULATOR_ROBOT_RON.replace("max_force_n: 400.0", "max_force_n: -1.0");
    std::fs::write(&robot, text).expect("write");
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "none",
        "--duration",
        "1",
        "--robot",
        robot.to_str().expect("p"),
        "--out",
        dir.join("o").to_str().expect("p"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("muscles.max_force_n") && stderr(&o).contains("robot.ron"), "{}", stderr(&o));
}

#[test]
fn sigterm_during_a_real_time_run_saves_what_ran() {
    let dir = temp_dir("sigterm");
    let p = dir.join("s");
    let mut child = std::process::Command::new(tonus_tests::tonus_bin())
        .args([
            "simulate",
            "--stage",
            "passive",
            "--patient",
            "healthy",
            "--duration",
            "60",
            "--out",
            p.to_str().expect("p"),
        ])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    // Wait until the session file exists (the run has started), then a little more; how long
    // does not matter, only that it is stopped mid-way.
    let started = std::time::Instant::now();
    while !p.exists() && started.elapsed() < std::time::Duration::from_secs(30) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let killed = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().expect("kill");
    assert!(killed.success());
    let status = child.wait().expect("wait");
    assert!(status.success(), "{status:?}");
    let r = tonus(&["report", p.to_str().expect("p"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let samples = json(&r)["samples"].as_u64().expect("samples");
    assert!(samples > 0 && samples < 60_000, "{samples} samples");
}

#[test]
fn options_before_the_subcommand_are_refused_and_a_full_stdout_is_an_error() {
    let o = tonus(&[
        "--seed",
        "7",
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "none",
        "--duration",
        "0.1",
        "--fast",
        "--out",
        "/tmp/x",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sessions/example-P-014.session");
    let full = std::fs::File::create("/dev/full").expect("/dev/full");
    let o = std::process::Command::new(tonus_tests::tonus_bin())
        .args(["report", example.to_str().expect("p")])
        .stdout(full)
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot write to standard output: No space left on device"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
}

#[test]
fn bench_record_says_the_file_size_and_the_report_s_peak_memory() {
    let o = tonus(&["bench", "record", "--minutes", "0.5", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["ticks"], 30_000);
    let per_tick = j["bytes_per_tick"].as_f64().expect("bytes_per_tick");
    assert!(per_tick > 0.0 && per_tick <= 90.0, "{per_tick} bytes per tick");
    // The report holds at least the samples it decoded (176 bytes a tick today) and a process
    // far less than a gigabyte for half a minute; the peak is the report's, not the run's.
    let peak = j["report_peak_rss_bytes"].as_u64().expect("a peak on Linux");
    assert!(peak > 30_000 * 100 && peak < 1_000_000_000, "{peak} bytes");
}
