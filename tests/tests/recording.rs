//! The session file end to end: a process killed with SIGKILL mid-recording leaves a file that
//! opens with all but the last instants; a cut file is recovered with a warning (exit 0); a
//! garbage or empty file is refused naming it (exit 2); CSV export has a row per tick; a folder
//! report lists every session in time order.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tonus_tests::{json, stderr, stdout, temp_dir, tonus, tonus_bin};

fn simulate(out: &std::path::Path, secs: &str, seed: &str) {
    let o = tonus(&[
        "simulate",
        "--stage",
        "active-assistive",
        "--patient",
        "healthy",
        "--duration",
        secs,
        "--fast",
        "--seed",
        seed,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_killed_recording_opens_with_all_but_the_last_instants() {
    let dir = temp_dir("sigkill");
    let out = dir.join("killed.session");
    // Real time: the file grows as the session runs.
    let mut child = Command::new(tonus_bin())
        .args(["simulate", "--stage", "passive", "--patient", "healthy", "--duration", "60", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let until = Instant::now() + Duration::from_secs(20);
    while std::fs::metadata(&out).map_or(0, |m| m.len()) == 0 {
        assert!(Instant::now() < until, "the recording never started");
        std::thread::sleep(Duration::from_millis(5));
    }
    let started = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    child.kill().expect("SIGKILL");
    let ran_secs = started.elapsed().as_secs_f64();
    let _ = child.wait();
    let o = tonus(&["report", out.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("not closed") || stderr(&o).contains("cut off"), "{}", stderr(&o));
    let v = json(&o);
    let samples = v["samples"].as_u64().expect("samples") as f64;
    // All but the last 0.2 s (1 kHz); the allowance covers a stall of this shared machine.
    assert!(samples / 1000.0 >= ran_secs - 0.2 - 0.3, "{samples} samples after {ran_secs:.2} s");
}

#[test]
fn a_cut_file_is_recovered_with_a_warning() {
    let dir = temp_dir("cut");
    let full = dir.join("full.session");
    simulate(&full, "3", "2");
    let bytes = std::fs::read(&full).expect("read");
    let cut = dir.join("cut.session");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let o = tonus(&["report", cut.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning") && stderr(&o).contains("cut.session"), "{}", stderr(&o));
    let n = json(&o)["samples"].as_u64().expect("samples");
    assert!(n > 1000 && n < 3000, "{n}");
    // The whole file has no warning.
    let o = tonus(&["report", full.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success() && stderr(&o).is_empty(), "{}", stderr(&o));
    assert_eq!(json(&o)["samples"], 3000);
}

/// Where the chunks of a session file start: an MCAP chunk record (opcode 6) whose header
/// names our compression, `zstd`.
fn chunk_starts(bytes: &[u8]) -> Vec<usize> {
    (8..bytes.len().saturating_sub(45))
        .filter(|&p| bytes[p] == 6 && bytes[p + 37..p + 41] == 4_u32.to_le_bytes() && &bytes[p + 41..p + 45] == b"zstd")
        .collect()
}

#[test]
fn a_bit_flip_in_the_middle_chunk_keeps_the_chunks_after_it_and_reports_the_gap() {
    let dir = temp_dir("flip-middle");
    let full = dir.join("full.session");
    simulate(&full, "3", "3");
    let mut bytes = std::fs::read(&full).expect("read");
    let chunks = chunk_starts(&bytes);
    assert!(chunks.len() > 20, "{} chunks", chunks.len());
    let (start, end) = (chunks[chunks.len() / 2], chunks[chunks.len() / 2 + 1]);
    bytes[start + 45 + (end - start - 45) / 2] ^= 0x10;
    let flipped = dir.join("flipped.session");
    std::fs::write(&flipped, &bytes).expect("write");
    let o = tonus(&["report", flipped.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("a damaged part skipped, the chunks after kept"), "{}", stderr(&o));
    let v = json(&o);
    // One chunk is lost, a block of 100 samples, no more; the gap is the time it held.
    assert_eq!(v["samples"], 2900, "{v}");
    let gaps = v["gaps"].as_array().expect("gaps");
    assert_eq!(gaps.len(), 1, "{v}");
    let (from, to) = (gaps[0]["from_secs"].as_f64().expect("from"), gaps[0]["to_secs"].as_f64().expect("to"));
    assert!(from > 0.5 && to < 2.5 && (to - from - 0.101).abs() < 0.002, "{v}");
    // The samples after the damage are there: the last one is the session's last.
    let o = tonus(&["export", flipped.to_str().expect("utf-8"), "--csv", dir.join("f.csv").to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("f.csv")).expect("csv");
    let last_t: f64 = csv.lines().last().and_then(|l| l.split(',').next()).and_then(|t| t.parse().ok()).expect("t");
    assert!((last_t - 2.999).abs() < 1e-6, "{last_t}");
    // A whole file reports no gaps.
    let o = tonus(&["report", full.to_str().expect("utf-8"), "--json"]);
    assert_eq!(json(&o)["gaps"], serde_json::json!([]));
}

#[test]
fn garbage_and_empty_files_are_refused_by_name() {
    let dir = temp_dir("garbage");
    let garbage = dir.join("garbage.session");
    std::fs::write(&garbage, b"this is not a session at all, just text\n".repeat(20)).expect("write");
    let empty = dir.join("empty.session");
    std::fs::write(&empty, b"").expect("write");
    for (f, what) in [(&garbage, "not a Tonus session"), (&empty, "empty")] {
        let o = tonus(&["report", f.to_str().expect("utf-8")]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(f.to_str().expect("utf-8")) && e.contains(what), "{e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}

#[test]
fn csv_export_has_a_row_per_tick_with_units_in_the_header() {
    let dir = temp_dir("csv");
    let s = dir.join("s.session");
    simulate(&s, "2", "3");
    let csv = dir.join("s.csv");
    let o = tonus(&["export", s.to_str().expect("utf-8"), "--csv", csv.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).expect("csv");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2001);
    assert!(lines[0].starts_with("t_s,stage,safety,target_x_m") && lines[0].contains("force_x_n"));
    let cols = lines[0].split(',').count();
    assert!(lines[1..].iter().all(|l| l.split(',').count() == cols));
    assert!(lines[1].starts_with("0,active-assistive,ok,"), "{}", lines[1]);
    // An existing output is not replaced without --overwrite.
    let o = tonus(&["export", s.to_str().expect("utf-8"), "--csv", csv.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_folder_report_lists_every_session_in_time_order() {
    let dir = temp_dir("folder");
    // Sessions are told by content: "b" has no extension, "c.mcap" another one.
    for (name, seed) in [("c.mcap", "4"), ("b", "5")] {
        simulate(&dir.join(name), "1", seed);
        std::thread::sleep(Duration::from_millis(1100));
    }
    // The order is the sessions' recorded start, not the files' times: c's file is touched
    // a day later (a copy, a backup) and still comes first.
    let later = std::time::SystemTime::now() + Duration::from_hours(24);
    std::fs::File::options().write(true).open(dir.join("c.mcap")).and_then(|f| f.set_modified(later)).expect("touch");
    std::fs::write(dir.join("junk.session"), b"junk").expect("write");
    std::fs::write(dir.join("notes.txt"), b"therapist notes").expect("write");
    let o = tonus(&["report", dir.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("junk.session") && stderr(&o).contains("notes.txt"), "{}", stderr(&o));
    let v = json(&o);
    let rows = v["sessions"].as_array().expect("sessions");
    assert_eq!(rows.len(), 2);
    assert!(rows[0]["file"].as_str().is_some_and(|f| f.ends_with("c.mcap")), "{rows:?}");
    assert!(rows[1]["file"].as_str().is_some_and(|f| f.ends_with('b')), "{rows:?}");
    for r in rows {
        assert_eq!(r["stages"][0], "active-assistive");
        assert!(r["mean_distance_m"].as_f64().is_some_and(|d| d > 0.0 && d < 0.01));
        assert!(r["date"].as_str().is_some_and(|d| d.len() == 16));
    }
}

#[test]
fn rerun_reproduces_the_samples_bit_for_bit_and_changes_on_request() {
    let dir = temp_dir("rerun");
    let original = dir.join("orig.session");
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "healthy",
        "--duration",
        "4",
        "--fast",
        "--seed",
        "9",
        "--switch",
        "active-assistive@1.5",
        "--switch",
        "active@3",
        "--out",
        original.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let same = dir.join("same.session");
    let o = tonus(&["rerun", original.to_str().expect("utf-8"), "--out", same.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = |f: &std::path::Path, name: &str| std::fs::read_to_string(export_csv(f, name)).expect("csv");
    // The same samples, bit for bit (the CSV prints every value exactly), and the same file.
    assert_eq!(csv(&original, "a.csv"), csv(&same, "b.csv"));
    assert_eq!(std::fs::read(&original).expect("a"), std::fs::read(&same).expect("b"));
    // With another mechanical stiffness: a different session that report compares.
    let stiff = dir.join("stiff.session");
    let o = tonus(&[
        "rerun",
        original.to_str().expect("utf-8"),
        "--out",
        stiff.to_str().expect("utf-8"),
        "--mech-stiffness",
        "150",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = json(&tonus(&["report", stiff.to_str().expect("utf-8"), "--json"]));
    assert_eq!(r["mech_stiffness_n_per_m"], 150.0);
    assert_eq!(r["segments"].as_array().map(Vec::len), Some(3));
    assert_ne!(csv(&original, "c.csv"), csv(&stiff, "d.csv"));
}

#[test]
fn rerun_of_a_tripped_session_is_the_same_file() {
    // The manifest keeps the planned 3 s (not the 1 s that ran before the trip), so the re-run
    // plans the same session, trips at the same tick and writes the same bytes.
    let dir = temp_dir("rerun-trip");
    let original = dir.join("orig");
    let o = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "healthy",
        "--duration",
        "3",
        "--fast",
        "--fault",
        "valve-stuck@1",
        "--out",
        original.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let same = dir.join("same");
    let o = tonus(&["rerun", original.to_str().expect("utf-8"), "--out", same.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(3), "the same trip: {}", stderr(&o));
    assert_eq!(std::fs::read(&original).expect("a"), std::fs::read(&same).expect("b"));
}

#[test]
fn the_c3d_export_opens_with_an_independent_reader() {
    let dir = temp_dir("c3d");
    let s = dir.join("s.session");
    simulate(&s, "2", "6");
    let out = dir.join("s.c3d");
    let o = tonus(&["export", s.to_str().expect("utf-8"), "--c3d", out.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The Python `c3d` package (in the tests' own environment) reads it back.
    let script = r#"
import sys, c3d
r = c3d.Reader(open(sys.argv[1], 'rb'))
labels = [l.strip() for l in r.point_labels]
alabels = [l.strip() for l in r.analog_labels]
n = 0
first = None
for i, points, analog in r.read_frames():
    if first is None:
        first = (points[0][0], points[0][1], analog[0][0], analog[2][0])
    n += 1
print(n, r.point_rate, ",".join(labels), ",".join(alabels), "%.3f %.3f %.4f %.1f" % first)
"#;
    let text = tonus_tests::run_python(script, &[&out]);
    let f: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(f[0], "2000", "{text}");
    assert!(f[1].starts_with("1000"), "{text}");
    assert_eq!(f[2], "hand,target,command");
    assert!(f[3].starts_with("force_x,force_y,p1_flexor"), "{text}");
    // The hand starts at the centre of the path (350, 160) mm within a few mm.
    let (x, y): (f64, f64) = (f[4].parse().expect("x"), f[5].parse().expect("y"));
    assert!((x - 350.0).abs() < 5.0 && (y - 160.0).abs() < 5.0, "{text}");
}

#[test]
fn the_official_mcap_reader_opens_a_session() {
    let dir = temp_dir("mcap-py");
    let s = dir.join("s.session");
    simulate(&s, "1.5", "7");
    // The `mcap` Python package reads it as MCAP: the topics with their schemas and encodings,
    // a message per tick, the scene at 50 Hz, the metadata.
    let script = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], 'rb') as f:
    r = make_reader(f)
    s = r.get_summary()
    topics = sorted("%s:%s:%s:%s" % (c.topic, s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding, c.message_encoding) for c in s.channels.values())
    counts = {}
    for _, ch, _ in r.iter_messages():
        counts[ch.topic] = counts.get(ch.topic, 0) + 1
    names = sorted(m.name for m in r.iter_metadata())
    print(r.get_header().profile, " ".join(topics), counts['/tonus/sample'], counts['/tonus/scene'], ",".join(names))
"#;
    let out = tonus_tests::run_python(script, &[&s]);
    assert_eq!(
        out.trim(),
        "tonus /tonus/events:tonus.Event:jsonschema:json /tonus/log:foxglove.Log:protobuf:protobuf \
         /tonus/sample:tonus.Sample:protobuf:protobuf /tonus/scene:foxglove.SceneUpdate:protobuf:protobuf \
         1500 75 tonus.manifest,tonus.manifest.copy,tonus.summary",
        "{out}"
    );
}

/// The CSV export of `session` (written next to it as `name`).
fn export_csv(session: &std::path::Path, name: &str) -> std::path::PathBuf {
    let out = session.with_file_name(name);
    let o = tonus(&["export", session.to_str().expect("utf-8"), "--csv", out.to_str().expect("utf-8"), "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

#[test]
fn every_sample_decodes_by_field_name_with_the_protobuf_reader_and_equals_the_csv_export() {
    let dir = temp_dir("mcap-protobuf");
    let s = dir.join("s.session");
    simulate(&s, "10", "8");
    let csv = export_csv(&s, "s.csv");
    // No Tonus code: the official reader with `mcap-protobuf-support` decodes each message with
    // the schema in the file, and every field is found by the CSV column of the same name.
    let script = r"
import sys, csv
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
rows = list(csv.DictReader(open(sys.argv[2])))
n, bad, fields = 0, [], set()
with open(sys.argv[1], 'rb') as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    for schema, channel, message, m in r.iter_decoded_messages(topics=['/tonus/sample']):
        row = rows[n]
        if abs(message.log_time / 1e9 - float(row['t_s'])) > 1e-9:
            bad.append(('t_s', n))
        stage = m.DESCRIPTOR.fields_by_name['stage'].enum_type.values_by_number[m.stage].name
        if stage != 'STAGE_' + row['stage'].upper().replace('-', '_'):
            bad.append(('stage', n, stage))
        safety = m.DESCRIPTOR.fields_by_name['safety'].enum_type.values_by_number[m.safety].name
        if safety != 'SAFETY_STATE_' + row['safety'].upper():
            bad.append(('safety', n, safety))
        for name, text in row.items():
            if name in ('t_s', 'stage', 'safety'):
                continue
            fields.add(name)
            if getattr(m, name) != float(text):
                bad.append((name, n, getattr(m, name), text))
        n += 1
print(n, len(rows), len(fields), bad[:5])
";
    let out = tonus_tests::run_python(script, &[&s, &csv]);
    // Every value field: 24 (target … α, F_d′, F_d) besides time, stage and safety.
    assert_eq!(out.trim(), "10000 10000 24 []", "{out}");
}

/// The user guide's Python example (the first `python` block after "Open a session in Python"
/// in `docs/guide/src/researcher/sessions.md`).
fn readme_python_example() -> String {
    let chapter = "../docs/guide/src/researcher/sessions.md";
    let guide = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(chapter))
        .expect("the guide's sessions chapter");
    let from = guide.find("Open a session in Python").expect("the guide's Python section");
    let block = &guide[from..];
    let start = block.find("```python\n").expect("a python block") + "```python\n".len();
    let end = start + block[start..].find("```").expect("its end");
    block[start..end].to_owned()
}

#[test]
fn the_readme_python_example_loads_the_force_of_every_tick() {
    let dir = temp_dir("readme-python");
    let s = dir.join("s.session");
    simulate(&s, "2", "9");
    let example = readme_python_example();
    assert!(example.lines().count() <= 8, "a short example:\n{example}");
    // The example reads `session.mcap`; run it on this session, then count what it loaded.
    let script = format!(
        "{}\nprint(len(force_x_n), min(force_x_n) < max(force_x_n))\n",
        example.replace("\"session.mcap\"", "sys.argv[1]")
    );
    let script = format!("import sys\n{script}");
    let out = tonus_tests::run_python(&script, &[&s]);
    assert_eq!(out.trim(), "2000 True", "{out}");
}

/// The format-2 file kept as a fixture: the example session as Tonus wrote it before format 3.
fn format2_fixture() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/format2-P-014.session")
}

/// The CSV rows of `path`, as numbers where they are numbers.
fn csv_rows(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .expect("csv")
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn a_format_2_file_reads_with_every_command_and_holds_what_format_3_holds() {
    let dir = temp_dir("format2");
    let old = dir.join("old.session");
    std::fs::copy(format2_fixture(), &old).expect("copy the fixture");
    let old_s = old.to_str().expect("utf-8");
    // report, as text and JSON.
    let o = tonus(&["report", old_s]);
    assert!(o.status.success() && stderr(&o).is_empty(), "{}", stderr(&o));
    assert!(stdout(&o).contains("P-014") && stdout(&o).contains("6000 samples"), "{}", stdout(&o));
    let v = json(&tonus(&["report", old_s, "--json"]));
    assert_eq!((v["format_version"].as_u64(), v["samples"].as_u64()), (Some(2), Some(6000)), "{v}");
    assert_eq!(v["segments"].as_array().map(Vec::len), Some(3), "{v}");
    // export, CSV and C3D.
    let old_csv = export_csv(&old, "old.csv");
    let c3d = dir.join("old.c3d");
    let o = tonus(&["export", old_s, "--c3d", c3d.to_str().expect("utf-8")]);
    assert!(o.status.success() && stdout(&o).contains("6000 frames"), "{}{}", stdout(&o), stderr(&o));
    // The same session in format 3, as written the day format 3 came by the simulator of the
    // day: the same samples as the old file.
    let first3 = dir.join("first3.session");
    std::fs::copy(format2_fixture().with_file_name("format3-P-014.session"), &first3).expect("copy the fixture");
    let (a, b) = (csv_rows(&old_csv), csv_rows(&export_csv(&first3, "first3.csv")));
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        let t: Vec<f64> = [&ra[0], &rb[0]].iter().map(|t| t.parse().expect("t")).collect();
        // Format 3 keeps time to the ns (the message's log_time), and not the sign of a zero
        // (proto3 leaves a zero out); everything else is the same.
        assert!((t[0] - t[1]).abs() < 1e-9, "{ra:?} {rb:?}");
        assert_eq!(ra[1..3], rb[1..3], "at {}", t[0]);
        let numbers = |r: &[String]| r[3..].iter().map(|v| v.parse::<f64>().expect("a number")).collect::<Vec<_>>();
        assert_eq!(numbers(ra), numbers(rb), "at {}", t[0]);
    }
    // rerun: the session again from the old file's manifest, now in format 3. The simulator
    // has changed since (its force sensor reads the force of the present step, not the last
    // one's), so the samples are no longer bit for bit the old ones: the same stages at the
    // same ticks, and the hand within a millimetre of where it went.
    let new = dir.join("new.session");
    let o = tonus(&["rerun", old_s, "--out", new.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&tonus(&["report", new.to_str().expect("utf-8"), "--json"]));
    assert_eq!(v["format_version"].as_u64(), Some(3), "{v}");
    let b = csv_rows(&export_csv(&new, "new.csv"));
    assert_eq!(a.len(), b.len());
    let header = std::fs::read_to_string(&old_csv).expect("csv");
    let names: Vec<&str> = header.lines().next().expect("a header").split(',').collect();
    let col = |name: &str| names.iter().position(|n| *n == name).unwrap_or_else(|| panic!("no {name} in {names:?}"));
    let (tx, ty) = (col("tip_x_m"), col("tip_y_m"));
    let mut worst = 0.0_f64;
    for (ra, rb) in a.iter().zip(&b) {
        assert_eq!(ra[1..3], rb[1..3], "at {}", ra[0]);
        let at = |r: &[String], i: usize| r[i].parse::<f64>().expect("a number");
        worst = worst.max(((at(ra, tx) - at(rb, tx)).powi(2) + (at(ra, ty) - at(rb, ty)).powi(2)).sqrt());
    }
    assert!(worst < 1e-3, "the rerun's hand strayed {worst} m from the old one's");
    // The folder report lists all three.
    let v = json(&tonus(&["report", dir.to_str().expect("utf-8"), "--json"]));
    assert_eq!(v["sessions"].as_array().map(Vec::len), Some(3), "{v}");
    // Cut short, format 2 is recovered as before.
    let bytes = std::fs::read(&old).expect("read");
    let cut = dir.join("cut");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let o = tonus(&["report", cut.to_str().expect("utf-8"), "--json"]);
    assert!(o.status.success() && stderr(&o).contains("warning"), "{}", stderr(&o));
    let n = json(&o)["samples"].as_u64().expect("samples");
    assert!(n > 2000 && n < 6000, "{n}");
}
