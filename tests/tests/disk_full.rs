//! A full disk, for `simulate`, `run` and `export`: the writes fail the way a full disk fails
//! (`TONUS_FAULT_DISK_FULL_AFTER_BYTES`, the OS's own ENOSPC). The OS's reason is named, a
//! partial session is named as kept and reads back, a failed recorder ends `tonus run` at once
//! with its `--json` summary still printed, and a whole-file output leaves nothing behind.

use std::process::{Command, Output};
use tonus_tests::{json, stderr, temp_dir, tonus, tonus_bin};

const FULL_AFTER: &str = "TONUS_FAULT_DISK_FULL_AFTER_BYTES";

fn tonus_on_a_full_disk(budget_bytes: u64, args: &[&str]) -> Output {
    Command::new(tonus_bin())
        .args(args)
        .env(FULL_AFTER, budget_bytes.to_string())
        .stdin(std::process::Stdio::null())
        .output()
        .expect("run tonus")
}

/// The session at `path` reads back (recovered), with some samples in it.
fn reads_back_partly(path: &str) -> serde_json::Value {
    let r = tonus(&["report", path, "--json"]);
    assert!(r.status.success(), "the kept part reads: {}", stderr(&r));
    let v = json(&r);
    assert!(v["samples"].as_u64().expect("samples") > 500, "{v}");
    v
}

#[test]
fn simulate_names_the_full_disk_and_keeps_what_it_recorded() {
    let dir = temp_dir("full-simulate");
    let out = dir.join("s.session");
    let p = out.to_str().expect("p");
    let args = ["simulate", "--stage", "passive", "--patient", "healthy", "--duration", "60", "--fast", "--out", p];
    let o = tonus_on_a_full_disk(200_000, &args);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("No space left on device"), "the OS's reason: {e}");
    assert!(!e.contains("I/O error from writing"), "{e}");
    assert!(e.contains(&format!("is kept in {p}, readable")), "the partial file named as kept: {e}");
    let v = reads_back_partly(p);
    assert!(v["samples"].as_u64().expect("samples") < 60_000, "{v}");
    // With --json the summary still comes, with the reason.
    let mut args = args.to_vec();
    args.extend(["--overwrite", "--json"]);
    let o = tonus_on_a_full_disk(200_000, &args);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let v = json(&o);
    assert!(v["recording_error"].as_str().expect("recording_error").contains("No space left on device"), "{v}");
    assert!(v["ticks"].as_u64().expect("ticks") < 60_000, "{v}");
}

#[test]
fn run_stops_at_once_when_its_recorder_fails_and_still_prints_its_summary() {
    let dir = temp_dir("full-run");
    let out = dir.join("r.session");
    let p = out.to_str().expect("p");
    let args = ["run", "--device", "sim", "--stage", "passive", "--duration", "30", "--out", p, "--json"];
    let o = tonus_on_a_full_disk(200_000, &args);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let v = json(&o);
    let why = v["recording_error"].as_str().expect("recording_error");
    assert!(why.contains("No space left on device") && why.contains("is kept in"), "{why}");
    // Stopped at once: far from the 30 s asked (the budget holds a few seconds of samples).
    let ticks = v["loop"]["ticks"].as_u64().expect("ticks");
    assert!(ticks < 20_000, "the loop went on for {ticks} ticks after the recorder failed");
    assert!(stderr(&o).contains("the session was stopped at once"), "{}", stderr(&o));
    reads_back_partly(p);
}

#[test]
fn rerun_keeps_its_summary_and_bench_record_its_scratch_file_gone() {
    let dir = temp_dir("full-rerun");
    let session = dir.join("src.session");
    let s = session.to_str().expect("p");
    let o =
        tonus(&["simulate", "--stage", "passive", "--patient", "healthy", "--duration", "20", "--fast", "--out", s]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("again.session");
    let o = tonus_on_a_full_disk(100_000, &["rerun", s, "--out", out.to_str().expect("p"), "--json"]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let v = json(&o);
    assert!(v["recording_error"].as_str().expect("recording_error").contains("No space left on device"), "{v}");
    // The ticks said are kept, at least: the file may keep one chunk more, whole on disk but
    // counted lost by the writer because the full disk cut what followed it (its index).
    let kept = reads_back_partly(out.to_str().expect("p"));
    let (said, read) = (v["ticks"].as_u64().expect("ticks"), kept["samples"].as_u64().expect("samples"));
    assert!(read >= said && read <= said + 100, "{v} {kept}");
    let o = tonus_on_a_full_disk(100_000, &["bench", "record", "--minutes", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("No space left on device") && !e.contains("kept"), "{e}");
    let scratch: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .expect("tmp")
        .filter_map(Result::ok)
        .filter(|f| f.file_name().to_string_lossy().starts_with("tonus-bench-record-"))
        .filter(|f| f.metadata().is_ok_and(|m| m.modified().is_ok_and(|t| t.elapsed().is_ok_and(|d| d.as_secs() < 60))))
        .collect();
    assert!(scratch.is_empty(), "the scratch file was removed: {scratch:?}");
}

#[test]
fn export_names_the_full_disk_and_leaves_nothing_behind() {
    let dir = temp_dir("full-export");
    let session = dir.join("e.session");
    let s = session.to_str().expect("p");
    let o =
        tonus(&["simulate", "--stage", "passive", "--patient", "healthy", "--duration", "20", "--fast", "--out", s]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (option, name) in [("--csv", "e.csv"), ("--c3d", "e.c3d")] {
        let target = dir.join(name);
        let o = tonus_on_a_full_disk(100_000, &["export", s, option, target.to_str().expect("p")]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("No space left on device"), "{option}: {}", stderr(&o));
        assert!(!target.exists(), "{option}: no half file");
    }
    // The disk fills at the very end (the last flush and sync): nothing left either.
    let whole = dir.join("whole.csv");
    let o = tonus(&["export", s, "--csv", whole.to_str().expect("p")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let size = std::fs::metadata(&whole).expect("csv").len();
    std::fs::remove_file(&whole).expect("rm");
    let near = dir.join("near.csv");
    let o = tonus_on_a_full_disk(size - 10, &["export", s, "--csv", near.to_str().expect("p")]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("No space left on device"), "{}", stderr(&o));
    // And identify's robot config, at a few sizes of disk.
    for budget in [0, 100, 3000] {
        let out = dir.join("id.ron");
        let o = tonus_on_a_full_disk(budget, &["identify", "--device", "sim", "--out", out.to_str().expect("p")]);
        assert_eq!(o.status.code(), Some(2), "{budget}: {}", stderr(&o));
        assert!(stderr(&o).contains("No space left on device"), "{budget}: {}", stderr(&o));
    }
    let left: Vec<_> = std::fs::read_dir(&dir).expect("dir").map(|e| e.expect("e").file_name()).collect();
    assert_eq!(left, vec![std::ffi::OsString::from("e.session")], "no partial file left: {left:?}");
}
