//! Crafted session files against the data folder (issue 23): samples holding NaN or ∞, and a
//! pseudonym that `tonus patient add` refuses. The files are written with Tonus's own
//! recorder (a simulated session, altered), then handed to the real binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tonus(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tonus")).args(args).stdin(std::process::Stdio::null()).output().expect("run")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tonus-crafted-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("dir");
    d
}

/// A 2 s simulated session of `pseudonym` at `out`, its samples passed through `alter` and its
/// header's pseudonym set to `recorded_as`.
fn crafted(out: &Path, pseudonym: &str, recorded_as: &str, alter: impl Fn(usize, &mut control_core::session::Sample)) {
    let plain = out.with_extension("plain");
    let o = tonus(&[
        "simulate",
        "--stage",
        "active",
        "--patient",
        "healthy",
        "--duration",
        "2",
        "--fast",
        "--pseudonym",
        pseudonym,
        "--out",
        plain.to_str().expect("path"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let session = tonus_app::disk::files::load_session(&plain).expect("read");
    let mut header = session.header.clone();
    recorded_as.clone_into(&mut header.patient_pseudonym);
    let mut rec = tonus_app::disk::recording::create(out, &header).expect("create");
    for (i, s) in session.samples.iter().enumerate() {
        let mut s = *s;
        alter(i, &mut s);
        rec.push(&s).expect("push");
    }
    rec.finish(&session.events, 0).expect("finish");
    std::fs::remove_file(&plain).expect("rm");
}

#[test]
fn a_session_holding_nan_leaves_the_patients_other_sessions_readable() {
    let dir = temp("nan");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    let o = tonus(&["patient", "add", "P-NAN", "--data", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let from = dir.join("from");
    std::fs::create_dir_all(&from).expect("dir");
    crafted(&from.join("a-good.session"), "P-NAN", "P-NAN", |_, _| {});
    crafted(&from.join("b-nan.session"), "P-NAN", "P-NAN", |i, s| {
        if i % 100 == 7 {
            s.tip_m.x = f64::NAN;
            s.force_n.y = f64::INFINITY;
        }
    });
    let o = tonus(&["registry", "import", from.to_str().expect("path"), "--data", d, "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let o = tonus(&["progress", "P-NAN", "--data", d, "--json"]);
    assert!(o.status.success(), "the whole progress unreadable: {}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let sessions = v["sessions"].as_array().expect("sessions");
    assert_eq!(sessions.len(), 2, "{v}");
    let good = sessions.iter().find(|s| s["file"].as_str().is_some_and(|f| f.contains("a-good"))).expect("good");
    assert!(good["stages"]["active"]["mean_abs_error_movement_m"].as_f64().is_some(), "{good}");
    // The session with NaN is listed, its stage's metrics left out with a warning.
    let bad = sessions.iter().find(|s| s["file"].as_str().is_some_and(|f| f.contains("b-nan"))).expect("bad");
    assert!(bad["stages"].get("active").is_none(), "{bad}");
    // And a rebuild reads them the same way.
    let o = tonus(&["registry", "rebuild", "--data", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("not finite numbers"), "{}", text(&o.stderr));
    let o = tonus(&["progress", "P-NAN", "--data", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
}

#[test]
fn import_and_rebuild_refuse_the_pseudonyms_patient_add_refuses() {
    let dir = temp("pseudonym");
    let data = dir.join("data");
    let d = data.to_str().expect("path");
    let from = dir.join("from");
    std::fs::create_dir_all(&from).expect("dir");
    // U+2010 HYPHEN, a look-alike of '-'.
    crafted(&from.join("hyphen.session"), "P-X", "P\u{2010}014", |_, _| {});
    let o = tonus(&["patient", "add", "P\u{2010}014", "--data", d]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stdout));
    let o = tonus(&["registry", "import", from.to_str().expect("path"), "--data", d, "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["sessions"], 0, "{v}");
    assert!(v["skipped"][0]["reason"].as_str().is_some_and(|r| r.contains("U+2010")), "{v}");
    assert_eq!(std::fs::read_dir(data.join("sessions")).expect("dir").count(), 0);
    // Put into the sessions folder by hand: the rebuild leaves it out the same way.
    std::fs::copy(from.join("hyphen.session"), data.join("sessions/hyphen.session")).expect("copy");
    let o = tonus(&["registry", "rebuild", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!((v["sessions"].as_u64(), v["patients"].as_u64()), (Some(0), Some(0)), "{v}");
    assert!(v["skipped"].to_string().contains("U+2010"), "{v}");
    // Once the patient is added under the plain pseudonym, the look-alike's session is its.
    let o = tonus(&["patient", "add", "P-014", "--data", d]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&tonus(&["registry", "rebuild", "--data", d, "--json"]).stdout).expect("json");
    assert_eq!((v["sessions"].as_u64(), v["patients"].as_u64()), (Some(1), Some(1)), "{v}");
    let o = tonus(&["progress", "P-014", "--data", d, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["sessions"].as_array().map(Vec::len), Some(1), "{v}");
}
