//! The data folder end to end (issue 14): patients, sessions recorded into it and registered,
//! `tonus progress`, the index rebuilt from the files (deleted or damaged), files imported, and
//! two processes registering into one folder at once.

use std::path::Path;
use std::process::{Command, Stdio};
use tonus_tests::{json, stderr, stdout, temp_dir, tonus, tonus_bin};

/// 2026-12-01 08:00 UTC (2026-12-13 is day 20 800 since 1970: 2026-12-01 is day 20 788).
const DAY0: u64 = 20_788 * 86_400 + 8 * 3600;

fn simulate_into(data: &Path, pseudonym: &str, seed: u32, day: u64, secs: &str) {
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        secs,
        "--seed",
        &seed.to_string(),
        "--fast",
        "--switch",
        "passive@30",
        "--data",
        data.to_str().expect("path"),
        "--pseudonym",
        pseudonym,
        "--started-unix-secs",
        &(DAY0 + day * 86_400).to_string(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let registered = v["registered"].as_str().expect("registered");
    assert!(registered.starts_with("sessions/"), "{v}");
    assert!(data.join(registered).is_file(), "{v}");
}

fn progress_json(data: &Path, pseudonym: &str) -> serde_json::Value {
    let o = tonus(&["progress", pseudonym, "--data", data.to_str().expect("path"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    json(&o)
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn a_course_is_registered_and_the_index_is_made_anew_from_the_files() {
    let dir = temp_dir("registry-course");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    let o = tonus(&["patient", "add", "P-101", "--affected-side", "left", "--notes", "stroke 2026-10", "--data", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("not checked for looking like real names"), "{}", stdout(&o));
    // Recorded out of day order: progress is in time order whatever the order of recording.
    for (seed, day) in [(1, 0), (3, 2), (2, 1)] {
        simulate_into(&data, "P-101", seed, day, "130");
    }
    let before = progress_json(&data, "P-101");
    assert_eq!(before["pseudonym"], "P-101");
    assert_eq!(before["affected_side"], "left");
    let sessions = before["sessions"].as_array().expect("sessions");
    assert_eq!(sessions.len(), 3);
    let starts: Vec<u64> = sessions.iter().map(|s| s["started_unix_secs"].as_u64().expect("start")).collect();
    assert_eq!(starts, vec![DAY0, DAY0 + 86_400, DAY0 + 2 * 86_400]);
    for s in sessions {
        assert!(s["file"].as_str().expect("file").starts_with("sessions/"), "{s}");
        assert!((s["duration_secs"].as_f64().expect("duration") - 130.0).abs() < 1e-6, "{s}");
        let active = &s["stages"]["active"];
        let passive = &s["stages"]["passive"];
        assert!((active["duration_secs"].as_f64().expect("d") - 30.0).abs() < 0.01, "{s}");
        assert!((passive["duration_secs"].as_f64().expect("d") - 100.0).abs() < 0.01, "{s}");
        // The target (ω = 0.1 rad/s, sin phase) turns at 15.7, 47.1, 78.5 and 109.9 s: the
        // passive stage from 30 s holds two whole half-cycles; the active one none (its only
        // movement, from 15.7 s, is cut by the stage change at 30 s).
        assert_eq!(passive["movement"]["movements"], 2, "{s}");
        assert_eq!(active["movement"]["movements"], 0, "{s}");
        assert!(passive["movement"]["error_movement_m_sd"].as_f64().is_some(), "{s}");
        // The clinical metrics of a movement, as `report` gives them.
        let sparc = passive["movement"]["sparc_mean"].as_f64().expect("sparc");
        assert!(sparc < 0.0, "{s}");
        assert!(passive["movement"]["path_length_ratio_mean"].as_f64().expect("ratio") >= 1.0, "{s}");
        let e = active["mean_abs_error_movement_m"].as_f64().expect("error");
        assert!(e > 0.0 && e < 0.02, "{s}");
        assert_eq!(s["content_hash"].as_str().expect("hash").len(), 64);
    }
    let trend = &before["trend"]["active"];
    assert_eq!(trend["sessions"], 3);
    assert_eq!(trend["compared_sessions"], 1);
    assert_eq!(trend["exceeds_noise"], serde_json::Value::Null, "no movement spread in 30 s: {trend}");
    let passive = &before["trend"]["passive"];
    assert!(passive["noise_sd_m"].as_f64().is_some_and(|s| s > 0.0), "{passive}");
    assert!(passive["exceeds_noise"].is_boolean(), "{passive}");

    // The index deleted: rebuilt from the files, the same progress.
    std::fs::remove_file(data.join("registry.sqlite")).expect("rm");
    let _ = std::fs::remove_file(data.join("registry.sqlite-wal"));
    let _ = std::fs::remove_file(data.join("registry.sqlite-shm"));
    let o = tonus(&["registry", "rebuild", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["sessions"], 3);
    assert_eq!(progress_json(&data, "P-101"), before);

    // The index damaged: refused with the way out, then rebuilt (the damaged one kept aside).
    std::fs::write(data.join("registry.sqlite"), vec![0x42_u8; 16_384]).expect("damage");
    let o = tonus(&["progress", "P-101", "--data", d]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("tonus registry rebuild"), "{}", stderr(&o));
    let o = tonus(&["registry", "rebuild", "--data", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(data.join("registry.sqlite.damaged-1").is_file());
    assert_eq!(progress_json(&data, "P-101"), before);

    // Patients listed; the text view of progress names the trend.
    let o = tonus(&["patient", "list", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let list = json(&o);
    assert_eq!(list["patients"][0]["pseudonym"], "P-101");
    assert_eq!(list["patients"][0]["notes"], "stroke 2026-10");
    let o = tonus(&["progress", "P-101", "--data", d]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("trend passive"), "{}", stdout(&o));
    let o = tonus(&["registry", "check", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["integrity"], "ok");

    // The printable report: one self-contained file naming the patient, a plot per stage.
    let html = dir.join("P-101.html");
    let h = html.to_str().expect("path");
    let o = tonus(&["progress", "P-101", "--data", d, "--html", h]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&html).expect("html");
    assert!(text.starts_with("<!DOCTYPE html>") && text.contains("Progress of P-101"), "{text}");
    assert!(text.contains("2026-12-01 08:00 to 2026-12-03 08:00"), "the date range");
    // The error of both stages; SPARC of the passive one only (the active stage has no whole
    // movement).
    assert_eq!(text.matches("<svg").count(), 3, "plots");
    for external in ["<script", " src=", " href=", "url("] {
        assert!(!text.contains(external), "{external}");
    }
    let o = tonus(&["progress", "P-101", "--data", d, "--html", h]);
    assert_eq!(o.status.code(), Some(2), "an existing file is kept without --overwrite");
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
}

#[test]
fn bad_input_is_refused_by_name() {
    let dir = temp_dir("registry-bad");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    assert!(tonus(&["patient", "add", "P-1", "--data", d]).status.success());
    let cases: [(&[&str], &str); 8] = [
        // The console, before its window opens.
        (&["--data", d, "--pseudonym", "P-9"], "unknown patient \"P-9\""),
        (&["--data", d, "--pseudonym", "P-1", "--sessions", "elsewhere"], "--sessions and --data"),
        (&["patient", "add", "P-1", "--data", d], "a patient \"P-1\" is in the data folder already"),
        (&["patient", "add", "P-2", "--affected-side", "both", "--data", d], "expected left or right"),
        (&["patient", "add", "P\u{1b}[31m", "--data", d], "control characters"),
        (&["progress", "P-9", "--data", d], "unknown patient \"P-9\""),
        (
            &[
                "simulate",
                "--stage",
                "active",
                "--patient",
                "healthy",
                "--duration",
                "1",
                "--fast",
                "--data",
                d,
                "--pseudonym",
                "P-9",
            ],
            "unknown patient \"P-9\"",
        ),
        (
            &[
                "simulate",
                "--stage",
                "active",
                "--patient",
                "healthy",
                "--duration",
                "1",
                "--fast",
                "--data",
                d,
                "--out",
                "x.session",
            ],
            "--out and --data",
        ),
    ];
    for (args, says) in cases {
        let o = tonus(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    // Nothing was recorded by the refused sessions.
    assert_eq!(std::fs::read_dir(data.join("sessions")).expect("sessions").count(), 0);
}

#[test]
fn imported_files_are_copied_in_once_and_their_patients_added() {
    let dir = temp_dir("registry-import");
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    for seed in 1..=2 {
        let out = elsewhere.join(format!("s{seed}.session"));
        let o = tonus(&[
            "simulate",
            "--stage",
            "passive",
            "--patient",
            "healthy",
            "--duration",
            "2",
            "--fast",
            "--seed",
            &seed.to_string(),
            "--pseudonym",
            "P-77",
            "--out",
            out.to_str().expect("path"),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    std::fs::write(elsewhere.join("notes.txt"), "not a session").expect("notes");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    let e = elsewhere.to_str().expect("path");
    let o = tonus(&["registry", "import", e, "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["sessions"], 2, "{v}");
    assert_eq!(v["patients"], 1, "{v}");
    assert_eq!(v["skipped"][0]["reason"], "not a session file", "{v}");
    // Again: the same contents are registered already.
    let v = json(&tonus(&["registry", "import", e, "--data", d, "--json"]));
    assert_eq!(v["sessions"], 0, "{v}");
    assert!(v["skipped"][1]["reason"].as_str().expect("reason").starts_with("already registered as sessions/"), "{v}");
    // The copies are under DIR/sessions: a rebuild keeps them.
    std::fs::remove_file(data.join("registry.sqlite")).expect("rm");
    assert!(tonus(&["registry", "rebuild", "--data", d]).status.success());
    assert_eq!(progress_json(&data, "P-77")["sessions"].as_array().expect("sessions").len(), 2);
}

/// A child `tonus` with stdout and stderr piped.
fn spawn(args: &[String]) -> std::process::Child {
    Command::new(tonus_bin()).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn tonus")
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn two_processes_register_into_one_folder_at_once() {
    let dir = temp_dir("registry-two");
    let data = dir.join("data");
    let d = data.to_str().expect("path").to_owned();
    for p in ["P-A", "P-B"] {
        assert!(tonus(&["patient", "add", p, "--data", &d]).status.success());
    }
    // Each process records eight short sessions one after the other, both at once, into one
    // folder (the same second's file names included), and each also imports a folder of
    // twelve files while the other writes.
    let mut folders = Vec::new();
    for (k, p) in ["P-A", "P-B"].iter().enumerate() {
        let f = dir.join(format!("in{k}"));
        std::fs::create_dir_all(&f).expect("dir");
        for i in 0..12 {
            let out = f.join(format!("f{i}.session"));
            let o = tonus(&[
                "simulate",
                "--stage",
                "passive",
                "--patient",
                "none",
                "--duration",
                "0.5",
                "--fast",
                "--seed",
                &(1000 + 100 * k + i).to_string(),
                "--pseudonym",
                p,
                "--out",
                out.to_str().expect("path"),
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
        }
        folders.push(f);
    }
    let mut children = Vec::new();
    for (k, p) in ["P-A", "P-B"].iter().enumerate() {
        let (data, pseudonym) = (d.clone(), (*p).to_owned());
        let folder = folders[k].to_str().expect("path").to_owned();
        let worker = move || {
            let import =
                spawn(&["registry".into(), "import".into(), folder, "--data".into(), data.clone(), "--json".into()]);
            let mut outs = Vec::new();
            for i in 0..8 {
                let args: Vec<String> = [
                    "simulate",
                    "--stage",
                    "passive",
                    "--patient",
                    "none",
                    "--duration",
                    "0.5",
                    "--fast",
                    "--seed",
                    &(i + 1).to_string(),
                    "--pseudonym",
                    &pseudonym,
                    "--data",
                    &data,
                    "--json",
                ]
                .iter()
                .map(|s| (*s).to_owned())
                .collect();
                outs.push(spawn(&args).wait_with_output().expect("simulate"));
            }
            (import.wait_with_output().expect("import"), outs)
        };
        children.push(std::thread::Builder::new().name(format!("console-{k}")).spawn(worker).expect("thread"));
    }
    for c in children {
        let (import, outs) = c.join().expect("thread");
        assert!(import.status.success(), "{}", stderr(&import));
        assert_eq!(json(&import)["sessions"], 12, "{}", stdout(&import));
        for o in outs {
            assert!(o.status.success(), "{}", stderr(&o));
        }
    }
    for p in ["P-A", "P-B"] {
        let v = progress_json(&data, p);
        let files: Vec<&str> =
            v["sessions"].as_array().expect("sessions").iter().map(|s| s["file"].as_str().expect("f")).collect();
        assert_eq!(files.len(), 20, "{p}: {files:?}");
        let mut unique = files.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), 20, "{p}: a file registered twice: {files:?}");
    }
    assert_eq!(std::fs::read_dir(data.join("sessions")).expect("dir").count(), 40);
    let o = tonus(&["registry", "check", "--data", &d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["integrity"], "ok");
}

/// The shipped assist-as-needed plan.
fn shipped_plan() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../assets/plans/assist_as_needed.ron")
        .to_str()
        .expect("path")
        .to_owned()
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn a_plan_gives_an_able_patient_less_help_session_after_session() {
    let dir = temp_dir("registry-plan");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    let plan = shipped_plan();
    assert!(tonus(&["patient", "add", "P-201", "--affected-side", "right", "--data", d]).status.success());
    let mut ends: Vec<f64> = Vec::new();
    let mut last_file: Option<String> = None;
    for (i, seed) in [1u64, 2, 3].iter().enumerate() {
        let o = tonus(&[
            "simulate",
            "--plan",
            &plan,
            "--patient",
            "healthy",
            "--omega",
            "0.3",
            "--fast",
            "--seed",
            &seed.to_string(),
            "--data",
            d,
            "--pseudonym",
            "P-201",
            "--started-unix-secs",
            &(DAY0 + i as u64 * 86_400).to_string(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v = json(&o);
        let blocks = v["plan"]["blocks"].as_array().expect("blocks");
        assert_eq!(blocks.len(), 3, "{v}");
        assert_eq!(v["stage"], "passive", "the first block's stage");
        assert!((v["duration_secs"].as_f64().expect("d") - 210.0).abs() < 1e-6, "{v}");
        let aa = &blocks[1];
        assert_eq!(aa["stage"], "active-assistive");
        let (start, end) =
            (aa["dead_band_start_n"].as_f64().expect("start"), aa["dead_band_end_n"].as_f64().expect("end"));
        // Each session starts where the last one of the plan ended, and the able patient gets
        // less help (a higher dead band) within it, up to the rule's bound.
        match &last_file {
            None => assert!((start - 3.0).abs() < 1e-9 && v["plan"]["resumed_from"].is_null(), "{v}"),
            Some(f) => {
                assert_eq!(v["plan"]["resumed_from"].as_str(), Some(f.as_str()), "{v}");
                assert!((start - ends[ends.len() - 1]).abs() < 1e-9, "{v}");
            }
        }
        assert!(end > start || (end - 10.0).abs() < 1e-9, "{v}");
        assert!(end >= start, "{v}");
        ends.push(end);
        last_file = v["registered"].as_str().map(str::to_owned);
    }
    assert!(ends[0] > 3.0, "the first session already gave less help: {ends:?}");
    // `progress` shows the assistance stepping down (the dead band up), session after session.
    let p = progress_json(&data, "P-201");
    let levels: Vec<f64> = p["sessions"]
        .as_array()
        .expect("sessions")
        .iter()
        .map(|s| s["stages"]["active-assistive"]["dead_band_end_n"].as_f64().expect("level"))
        .collect();
    assert_eq!(levels, ends, "{p}");
    assert!(levels.windows(2).all(|w| w[1] >= w[0]), "{levels:?}");
    let t = &p["trend"]["active-assistive"];
    assert!(t["dead_band_last_n"].as_f64().expect("last") > t["dead_band_first_n"].as_f64().expect("first"), "{t}");
    // A rebuilt index knows the same levels (they are read from the session files).
    std::fs::remove_file(data.join("registry.sqlite")).expect("rm");
    assert!(tonus(&["registry", "rebuild", "--data", d]).status.success());
    assert_eq!(progress_json(&data, "P-201"), p);
}

#[test]
fn a_bad_plan_is_refused_before_anything_is_recorded() {
    let dir = temp_dir("registry-bad-plan");
    let bad = dir.join("bad.ron");
    let shipped = std::fs::read_to_string(shipped_plan()).expect("plan");
    let text = shipped.replace("step_factor: 0.9", "step_factor: 1.2");
    assert_ne!(text, shipped, "the shipped plan's step factor");
    std::fs::write(&bad, text).expect("write");
    let out = dir.join("x.session");
    let (b, o) = (bad.to_str().expect("path"), out.to_str().expect("path"));
    let refused = tonus(&["simulate", "--plan", b, "--patient", "healthy", "--fast", "--out", o]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(
        stderr(&refused).contains("progression.step_factor") && stderr(&refused).contains("(block 2 of 3)"),
        "{}",
        stderr(&refused)
    );
    let both = tonus(&[
        "simulate",
        "--plan",
        &shipped_plan(),
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--fast",
        "--out",
        o,
    ]);
    assert_eq!(both.status.code(), Some(2), "{}", stderr(&both));
    let neither = tonus(&["simulate", "--patient", "healthy", "--fast", "--out", o]);
    assert_eq!(neither.status.code(), Some(2), "{}", stderr(&neither));
    // A device, or a file far larger than a plan, is refused before it is read.
    let endless = tonus(&["simulate", "--plan", "/dev/zero", "--patient", "healthy", "--fast", "--out", o]);
    assert_eq!(endless.status.code(), Some(2), "{}", stderr(&endless));
    assert!(stderr(&endless).contains("not a regular file"), "{}", stderr(&endless));
    let huge = dir.join("huge.ron");
    std::fs::write(&huge, " ".repeat(2 << 20)).expect("write");
    let big =
        tonus(&["simulate", "--plan", huge.to_str().expect("path"), "--patient", "healthy", "--fast", "--out", o]);
    assert_eq!(big.status.code(), Some(2), "{}", stderr(&big));
    assert!(stderr(&big).contains("more than a plan's 1 MiB"), "{}", stderr(&big));
    assert!(!out.exists());
}

#[test]
fn plans_are_kept_for_every_patient_or_one_and_survive_a_rebuild() {
    let dir = temp_dir("registry-plans");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    for p in ["P-301", "P-302"] {
        assert!(tonus(&["patient", "add", p, "--data", d]).status.success());
    }
    let shipped = shipped_plan();
    let o = tonus(&["plan", "add", &shipped, "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["file"], "plans/assist_as_needed.ron", "{v}");
    assert!(v["pseudonym"].is_null() && v["blocks"] == 3, "{v}");
    // Never over a plan file of the same name.
    let again = tonus(&["plan", "add", &shipped, "--data", d]);
    assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
    assert!(stderr(&again).contains("in the data folder already"), "{}", stderr(&again));
    // One patient's own.
    let own = dir.join("own plan.ron");
    std::fs::write(&own, r#"(name: "own", blocks: [(stage: Active, duration_secs: 60)])"#).expect("write");
    let own = own.to_str().expect("path");
    let o = tonus(&["plan", "add", own, "--patient", "P-301", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["pseudonym"], "P-301", "{v}");
    let file = v["file"].as_str().expect("file").to_owned();
    assert!(file.starts_with("plans/P-301.") && file.ends_with("/own_plan.ron"), "{file}");
    assert!(data.join(&file).is_file());
    // Refused by name: an unknown patient, a bad plan.
    let unknown = tonus(&["plan", "add", own, "--patient", "P-999", "--data", d]);
    assert_eq!(unknown.status.code(), Some(2));
    assert!(stderr(&unknown).contains("unknown patient \"P-999\""), "{}", stderr(&unknown));
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, r#"(name: "bad", blocks: [(stage: Active, duration_secs: -5)])"#).expect("write");
    let refused = tonus(&["plan", "add", bad.to_str().expect("path"), "--data", d]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(stderr(&refused).contains("blocks.duration_secs"), "{}", stderr(&refused));
    assert!(!data.join("plans/bad.ron").exists());
    let list = |patient: Option<&str>| {
        let mut args = vec!["plan", "list", "--data", d, "--json"];
        if let Some(p) = patient {
            args.extend(["--patient", p]);
        }
        let o = tonus(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        json(&o)["plans"].clone()
    };
    let of_301 = list(Some("P-301"));
    assert_eq!(of_301.as_array().map(Vec::len), Some(2), "{of_301}");
    assert_eq!(list(Some("P-302")).as_array().map(Vec::len), Some(1));
    assert_eq!(list(None).as_array().map(Vec::len), Some(1));
    // The files are the truth: a rebuilt index lists the same plans.
    std::fs::remove_file(data.join("registry.sqlite")).expect("rm");
    std::fs::create_dir_all(data.join("plans/stray")).expect("mkdir");
    let o = tonus(&["registry", "rebuild", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let skipped = json(&o)["skipped"].to_string();
    assert!(skipped.contains("plans/stray") && skipped.contains("no patient"), "{skipped}");
    assert_eq!(list(Some("P-301")), of_301);
}

#[test]
fn run_on_a_data_folder_says_where_it_registered_the_session() {
    let dir = temp_dir("registry-run");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    assert!(tonus(&["patient", "add", "P-401", "--data", d]).status.success());
    let o = tonus(&[
        "run",
        "--device",
        "sim",
        "--stage",
        "passive",
        "--duration",
        "0.5",
        "--data",
        d,
        "--pseudonym",
        "P-401",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let file = v["registered"].as_str().unwrap_or_else(|| panic!("registered: {v}")).to_owned();
    assert!(file.starts_with("sessions/") && data.join(&file).is_file(), "{file}");
    let out = dir.join("x.session");
    let o = tonus(&[
        "run",
        "--device",
        "sim",
        "--stage",
        "passive",
        "--duration",
        "0.5",
        "--out",
        out.to_str().expect("path"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(json(&o)["registered"].is_null());
}
