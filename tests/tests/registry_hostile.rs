//! The data folder tried as an attacker would (issue 23): links planted at the temporary
//! names of its writers, a damaged or missing index, concurrent imports and rebuilds, a file
//! still being recorded, interrupted imports, symlinked folders in the walk, look-alike
//! pseudonyms, a read-only folder, and plans deleted behind the index's back.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use tonus_tests::{json, stderr, stdout, temp_dir, tonus, tonus_bin};

fn s(p: &Path) -> &str {
    p.to_str().expect("path")
}

/// A short session of `pseudonym` recorded to `out`.
/// Records a session for `pseudonym` at `out`. A file of a data folder is never an output
/// (issue 23, kind 1), so one meant to lie in a data folder is recorded beside it first and
/// moved in, as a file put there by hand.
fn record(out: &Path, pseudonym: &str, seed: u32) {
    let in_data = out.ancestors().skip(1).any(|d| d.join("patients").is_dir() || d.join("registry.sqlite").exists());
    let name = out.file_name().expect("name").to_string_lossy().into_owned();
    let outside = std::env::temp_dir().join(format!("tonus-test-{}-rec-{seed}-{name}", std::process::id()));
    let target = if in_data { outside.as_path() } else { out };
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
        &seed.to_string(),
        "--pseudonym",
        pseudonym,
        "--out",
        s(target),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    if in_data {
        if let Some(dir) = out.parent() {
            std::fs::create_dir_all(dir).expect("folder");
        }
        std::fs::rename(&outside, out).expect("move the session into the data folder");
    }
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "stdout: {}\nstderr: {}", stdout(&o), stderr(&o));
    o
}

fn shipped_plan() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/plans/assist_as_needed.ron")
}

/// CRC-32 (IEEE, reflected, as `crc32fast`): the old temporary names hashed the key with it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFF_u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

/// Plants, in `dir`, a link to `victim` at every temporary name the old writers would use
/// for `key` (`.new-PID-CRC.tmp`, for the next few thousand process ids) and at a few guesses
/// of the new ones (`.new-XXXXXX.tmp`).
fn plant(dir: &Path, key: &str, victim: &Path) {
    std::fs::create_dir_all(dir).expect("dir");
    let last: u32 = std::fs::read_to_string("/proc/sys/kernel/ns_last_pid")
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(1000);
    let crc = crc32(key.as_bytes());
    for pid in last..last + 4000 {
        let _ = std::os::unix::fs::symlink(victim, dir.join(format!(".new-{pid}-{crc}.tmp")));
    }
    for guess in ["aaaaaa", "AbCdEf", "000000", "zzzzzz", "Q1w2E3", "tmpXYZ"] {
        let _ = std::os::unix::fs::symlink(victim, dir.join(format!(".new-{guess}.tmp")));
    }
}

#[test]
fn planted_links_at_temporary_names_are_never_written_through() {
    let dir = temp_dir("hostile-links");
    let data = dir.join("data");
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "precious").expect("victim");
    ok(tonus(&["patient", "add", "P-0", "--data", s(&data)]));
    plant(&data.join("patients"), "P-LINK", &victim);
    plant(&data.join("plans"), "assist_as_needed.ron", &victim);
    plant(&data.join("patients"), "P-REB", &victim);
    ok(tonus(&["patient", "add", "P-LINK", "--data", s(&data)]));
    ok(tonus(&["plan", "add", s(&shipped_plan()), "--data", s(&data)]));
    // A session of a patient with no file yet: the rebuild writes its patient file.
    record(&data.join("sessions/reb.session"), "P-REB", 1);
    ok(tonus(&["registry", "rebuild", "--data", s(&data)]));
    // An import writes its copies the same way.
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    record(&elsewhere.join("imp.session"), "P-LINK", 2);
    plant(&data.join("sessions"), "imp.session", &victim);
    ok(tonus(&["registry", "import", s(&elsewhere), "--data", s(&data)]));
    assert_eq!(std::fs::read_to_string(&victim).expect("victim"), "precious", "written through a planted link");
    let v = json(&ok(tonus(&["patient", "list", "--data", s(&data), "--json"])));
    let names: Vec<&str> =
        v["patients"].as_array().expect("patients").iter().filter_map(|p| p["pseudonym"].as_str()).collect();
    assert_eq!(names, ["P-0", "P-LINK", "P-REB"], "{v}");

    // A link planted at the index's own name is refused, not written through.
    let fresh = dir.join("fresh");
    std::fs::create_dir_all(&fresh).expect("dir");
    std::os::unix::fs::symlink(&victim, fresh.join("registry.sqlite")).expect("link");
    let o = tonus(&["patient", "add", "P-1", "--data", s(&fresh)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("registry.sqlite"), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&victim).expect("victim"), "precious");
}

/// Overwrites the pages after the first (the header and the schema page kept) with a pattern.
fn damage_pages(index: &Path) {
    let mut bytes = std::fs::read(index).expect("index");
    assert!(bytes.len() > 8192, "a few pages: {}", bytes.len());
    for b in &mut bytes[4096..] {
        *b = 0xA5;
    }
    std::fs::write(index, bytes).expect("damage");
}

#[test]
fn a_damaged_or_missing_index_is_made_anew_from_the_files_and_check_compares_them() {
    let dir = temp_dir("hostile-index");
    let data = dir.join("data");
    let d = s(&data);
    for p in ["P-1", "P-2"] {
        ok(tonus(&["patient", "add", p, "--notes", &"n".repeat(900), "--data", d]));
    }
    for i in 0..3 {
        record(&data.join(format!("sessions/s{i}.session")), "P-1", i);
    }
    ok(tonus(&["registry", "rebuild", "--data", d]));
    // Sessions files written whole by hand are not in the index: `check` says so.
    let v = json(&tonus(&["registry", "check", "--data", d, "--json"]));
    assert_eq!(v["integrity"], "ok", "{v}");
    assert_eq!(v["drift"].as_array().map(Vec::len), Some(0), "{v}");
    record(&data.join("sessions/by-hand.session"), "P-2", 9);
    let o = tonus(&["registry", "check", "--data", d]);
    assert_eq!(o.status.code(), Some(1), "drift is a finding: {}", stdout(&o));
    assert!(
        stdout(&o).contains("sessions/by-hand.session: a readable session file that is not in the index"),
        "{}",
        stdout(&o)
    );
    ok(tonus(&["registry", "rebuild", "--data", d]));
    ok(tonus(&["registry", "check", "--data", d]));

    // Intact header, damaged pages: the rebuild moves it aside like any other damage.
    let index = data.join("registry.sqlite");
    let _ = std::fs::remove_file(data.join("registry.sqlite-wal"));
    let _ = std::fs::remove_file(data.join("registry.sqlite-shm"));
    damage_pages(&index);
    // A writer does not go ahead on a damaged index: it names the index and the way out.
    let o = tonus(&["patient", "add", "P-NEW", "--data", d]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("registry.sqlite is damaged") && stderr(&o).contains("registry rebuild"),
        "{}",
        stderr(&o)
    );
    let o = tonus(&["registry", "rebuild", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(data.join("registry.sqlite.damaged-1").is_file());
    assert_eq!(json(&o)["sessions"], 4);
    assert_eq!(json(&o)["patients"], 2);

    // Missing: never silently empty. The next command makes it from the files.
    for f in ["registry.sqlite", "registry.sqlite-wal", "registry.sqlite-shm"] {
        let _ = std::fs::remove_file(data.join(f));
    }
    let o = ok(tonus(&["patient", "list", "--data", d, "--json"]));
    assert_eq!(json(&o)["patients"].as_array().map(Vec::len), Some(2), "{}", stdout(&o));
    assert!(stderr(&o).contains("was missing; made anew"), "{}", stderr(&o));
    let v = json(&ok(tonus(&["progress", "P-1", "--data", d, "--json"])));
    assert_eq!(v["sessions"].as_array().map(Vec::len), Some(3), "{v}");
    let v = json(&ok(tonus(&["registry", "check", "--data", d, "--json"])));
    assert_eq!(
        (v["patients"].as_u64(), v["sessions"].as_u64(), v["ok"].as_bool()),
        (Some(2), Some(4), Some(true)),
        "{v}"
    );
}

fn spawn(args: &[&str]) -> std::process::Child {
    Command::new(tonus_bin()).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn tonus")
}

#[test]
fn concurrent_imports_and_rebuilds_lose_and_double_nothing() {
    let dir = temp_dir("hostile-concurrent");
    let data = dir.join("data");
    let d = s(&data);
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    for i in 0..3 {
        record(&elsewhere.join(format!("f{i}.session")), "P-C", 10 + i);
    }
    // Four imports of the same three files at once: each session registered once.
    let children: Vec<_> =
        (0..4).map(|_| spawn(&["registry", "import", s(&elsewhere), "--data", d, "--json"])).collect();
    let mut imported = 0;
    for c in children {
        let o = c.wait_with_output().expect("import");
        assert!(o.status.success(), "{}", stderr(&o));
        imported += json(&o)["sessions"].as_u64().expect("sessions");
    }
    assert_eq!(imported, 3);
    let v = json(&ok(tonus(&["progress", "P-C", "--data", d, "--json"])));
    assert_eq!(v["sessions"].as_array().map(Vec::len), Some(3), "{v}");
    assert_eq!(std::fs::read_dir(data.join("sessions")).expect("dir").count(), 3, "no copy left behind");

    // Rebuilds while patients are added: every patient added is in the index afterwards.
    for i in 0..12 {
        record(&data.join(format!("sessions/r{i}.session")), "P-C", 100 + i);
    }
    ok(tonus(&["registry", "rebuild", "--data", d]));
    let rebuilds: Vec<_> = (0..3).map(|_| spawn(&["registry", "rebuild", "--data", d])).collect();
    let adds: Vec<_> = (0..8).map(|i| spawn(&["patient", "add", &format!("P-N{i}"), "--data", d])).collect();
    for c in adds.into_iter().chain(rebuilds) {
        let o = c.wait_with_output().expect("child");
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let v = json(&ok(tonus(&["patient", "list", "--data", d, "--json"])));
    assert_eq!(v["patients"].as_array().map(Vec::len), Some(9), "{v}");
    ok(tonus(&["registry", "check", "--data", d]));
}

#[test]
fn an_import_never_leaves_a_partial_or_unregistered_copy() {
    let dir = temp_dir("hostile-import");
    let data = dir.join("data");
    let d = s(&data);
    let elsewhere = dir.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).expect("dir");
    // A file still being recorded: its writer's lock held (here by this test).
    let live = elsewhere.join("live.session");
    record(&live, "P-I", 1);
    let held = std::fs::File::open(&live).expect("open");
    held.lock().expect("lock");
    // A file that looks like a session and is not one.
    let mut bad = std::fs::read(&live).expect("read");
    bad.truncate(64);
    bad.extend(std::iter::repeat_n(0x5a_u8, 4096));
    std::fs::write(elsewhere.join("bad.session"), bad).expect("bad");
    let o = ok(tonus(&["registry", "import", s(&elsewhere), "--data", d, "--json"]));
    let v = json(&o);
    assert_eq!(v["sessions"], 0, "{v}");
    let reasons = v["skipped"].to_string();
    assert!(reasons.contains("is being recorded by another process"), "{reasons}");
    assert_eq!(std::fs::read_dir(data.join("sessions")).expect("dir").count(), 0, "{v}");
    drop(held);
    let v = json(&ok(tonus(&["registry", "import", s(&elsewhere), "--data", d, "--json"])));
    assert_eq!(v["sessions"], 1, "{v}");

    // Interrupted part way: whatever was copied is registered, nothing else is left.
    let many = dir.join("many");
    std::fs::create_dir_all(&many).expect("dir");
    for i in 0..24 {
        record(&many.join(format!("m{i:02}.session")), "P-I", 200 + i);
    }
    for (sig, wait_ms) in [("-INT", 150), ("-TERM", 400), ("-INT", 0)] {
        let child = spawn(&["registry", "import", s(&many), "--data", d]);
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        let _ = Command::new("kill").args([sig, &child.id().to_string()]).status();
        let o = child.wait_with_output().expect("import");
        // Ended as the signal ends a command, however far it was (it exited 2 when it noticed
        // the signal itself, 130 when not).
        // (Killed by the signal itself when it came before the handler was installed.)
        let want = if sig == "-INT" { 2 } else { 15 };
        let by_signal = std::os::unix::process::ExitStatusExt::signal(&o.status) == Some(want);
        assert!(
            o.status.success() || o.status.code() == Some(128 + want) || by_signal,
            "{sig}: {:?} {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        let v = json(&tonus(&["registry", "check", "--data", d, "--json"]));
        assert_eq!(v["drift"].as_array().map(Vec::len), Some(0), "{v}");
        let hidden: Vec<_> = std::fs::read_dir(data.join("sessions"))
            .expect("dir")
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
            .collect();
        assert!(hidden.is_empty(), "temporary files left: {hidden:?}");
    }
}

#[test]
fn the_walk_follows_no_symlinked_folder() {
    let dir = temp_dir("hostile-walk");
    let data = dir.join("data");
    let d = s(&data);
    for i in 0..3 {
        record(&data.join(format!("sessions/w{i}.session")), "P-W", i);
    }
    std::os::unix::fs::symlink(".", data.join("sessions/loop")).expect("loop");
    std::os::unix::fs::symlink("/proc/self", data.join("sessions/proc")).expect("proc");
    let o = ok(tonus(&["registry", "rebuild", "--data", d, "--json"]));
    let v = json(&o);
    assert_eq!(v["sessions"], 3, "{v}");
    let skipped = v["skipped"].to_string();
    assert!(skipped.contains("sessions/loop") && skipped.contains("symbolic link"), "{skipped}");
    assert!(skipped.contains("sessions/proc"), "{skipped}");
    // An import does not follow a linked folder either.
    let from = dir.join("from");
    std::fs::create_dir_all(&from).expect("dir");
    std::os::unix::fs::symlink(data.join("sessions"), from.join("linked")).expect("link");
    let v = json(&ok(tonus(&["registry", "import", s(&from), "--data", d, "--json"])));
    assert_eq!(v["sessions"], 0, "{v}");
    assert!(v["skipped"].to_string().contains("a symbolic link to a folder"), "{v}");
}

#[test]
fn look_alike_pseudonyms_are_one_patient() {
    let dir = temp_dir("hostile-alike");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["patient", "add", "P-014", "--data", d]));
    ok(tonus(&["patient", "add", "Rene\u{301}", "--data", d]));
    for (alike, says) in [
        ("p-014", "a patient \"P-014\" is in the data folder already"),
        ("Ren\u{e9}", "is in the data folder already"),
        ("P\u{2010}014", "U+2010"),
        ("\u{FF30}-014", "U+FF30"),
        ("P\u{420}-014", "Latin and Cyrillic"),
    ] {
        let o = tonus(&["patient", "add", alike, "--data", d]);
        assert_eq!(o.status.code(), Some(2), "{alike}: {}", stdout(&o));
        assert!(stderr(&o).contains(says), "{alike}: {}", stderr(&o));
    }
    let v = json(&ok(tonus(&["patient", "list", "--data", d, "--json"])));
    assert_eq!(v["patients"].as_array().map(Vec::len), Some(2), "{v}");
    // A case variant finds the patient.
    ok(tonus(&["progress", "p-014", "--data", d]));
    // Two look-alikes an older Tonus let in: both still open, and `check` reports them.
    std::fs::write(
        data.join("patients/old.ron"),
        "(pseudonym: \"p-014\", affected_side: None, notes: \"\", created_unix_secs: 0)\n",
    )
    .expect("old file");
    ok(tonus(&["registry", "rebuild", "--data", d]));
    ok(tonus(&["progress", "p-014", "--data", d]));
    ok(tonus(&["progress", "P-014", "--data", d]));
    let o = tonus(&["registry", "check", "--data", d, "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert_eq!(json(&o)["look_alikes"], serde_json::json!([["P-014", "p-014"]]));
}

#[test]
fn plan_list_trusts_the_files() {
    let dir = temp_dir("hostile-plans");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["plan", "add", s(&shipped_plan()), "--data", d]));
    std::fs::remove_file(data.join("plans/assist_as_needed.ron")).expect("rm");
    std::fs::write(
        data.join("plans/by_hand.ron"),
        r#"(name: "by hand", blocks: [(stage: Active, duration_secs: 60)])"#,
    )
    .expect("write");
    let v = json(&ok(tonus(&["plan", "list", "--data", d, "--json"])));
    let files: Vec<&str> = v["plans"].as_array().expect("plans").iter().filter_map(|p| p["file"].as_str()).collect();
    assert_eq!(files, ["plans/by_hand.ron"], "{v}");
    let o = tonus(&["registry", "check", "--data", d]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("plans/assist_as_needed.ron: is in the index but its plan file is gone"),
        "{}",
        stdout(&o)
    );
}

/// Runs `tonus args` as a user who cannot write the folder: as root, through `setpriv` as
/// `nobody`; otherwise the folder is made read only.
fn as_reader(data: &Path, args: &[&str]) -> Output {
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if root {
        Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
            .arg(tonus_bin())
            .args(args)
            .stdin(Stdio::null())
            .output()
            .expect("setpriv")
    } else {
        let _ = Command::new("chmod").args(["-R", "a-w", s(data)]).status();
        let o = tonus(args);
        let _ = Command::new("chmod").args(["-R", "u+w", s(data)]).status();
        o
    }
}

#[test]
fn a_read_only_data_folder_can_still_be_read() {
    let dir = temp_dir("hostile-readonly");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["patient", "add", "P-R", "--data", d]));
    for i in 0..2 {
        record(&data.join(format!("sessions/ro{i}.session")), "P-R", i);
    }
    ok(tonus(&["registry", "rebuild", "--data", d]));
    // The folder and its parents readable by everyone, writable by the owner only.
    let _ = Command::new("chmod").args(["-R", "a+rX", s(&dir)]).status();
    let _ = Command::new("chmod").args(["a+x", s(dir.parent().expect("parent"))]).status();
    let o = as_reader(&data, &["patient", "list", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["patients"][0]["pseudonym"], "P-R");
    let o = as_reader(&data, &["progress", "P-R", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["sessions"].as_array().map(Vec::len), Some(2));
    let o = as_reader(&data, &["registry", "check", "--data", d]);
    assert!(o.status.success(), "{}{}", stdout(&o), stderr(&o));
    // Without its index: read from the files.
    std::fs::rename(data.join("registry.sqlite"), dir.join("aside.sqlite")).expect("aside");
    let o = as_reader(&data, &["progress", "P-R", "--data", d, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&o)["sessions"].as_array().map(Vec::len), Some(2));
    // Writes are refused by name.
    let o = as_reader(&data, &["patient", "add", "P-S", "--data", d]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is read only: cannot add the patient \"P-S\""), "{}", stderr(&o));
}

#[test]
fn look_alikes_of_other_scripts_invisible_letters_and_stray_spaces_are_one_patient_or_refused() {
    let dir = temp_dir("hostile-lookalike-2");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["patient", "add", "P-014", "--data", d]));
    // Cyrillic Р, Greek Ρ, Cherokee Ꮲ, Coptic Ⲣ, Lisu ꓑ; a Hangul filler; spaces at the ends.
    for alike in [
        "\u{420}-014",
        "\u{3a1}-014",
        "\u{13e2}-014",
        "\u{2ca2}-014",
        "\u{a4d1}-014",
        "P-014\u{115f}",
        "P-014 ",
        " P-014",
    ] {
        let o = tonus(&["patient", "add", alike, "--data", d]);
        assert_eq!(o.status.code(), Some(2), "{alike:?} was added: {}", stderr(&o));
    }
    let v = json(&ok(tonus(&["patient", "list", "--data", d, "--json"])));
    assert_eq!(v["patients"].as_array().expect("patients").len(), 1, "{v}");
    let o = ok(tonus(&["registry", "check", "--data", d]));
    assert!(stdout(&o).contains("agree") || o.status.success(), "{}", stdout(&o));
}

#[test]
fn a_data_folder_behind_a_linked_path_works_and_its_index_is_never_moved_aside_for_it() {
    let dir = temp_dir("hostile-linked-folder");
    let real = dir.join("real");
    ok(tonus(&["patient", "add", "P-1", "--data", s(&real)]));
    let link = dir.join("link");
    std::os::unix::fs::symlink(&real, &link).expect("link");
    ok(tonus(&["patient", "add", "P-2", "--data", s(&link)]));
    let v = json(&ok(tonus(&["patient", "list", "--data", s(&link), "--json"])));
    assert_eq!(v["patients"].as_array().expect("patients").len(), 2, "{v}");
    ok(tonus(&["registry", "rebuild", "--data", s(&link)]));
    let aside: Vec<String> = std::fs::read_dir(&real)
        .expect("ls")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.contains("damaged"))
        .collect();
    assert!(aside.is_empty(), "{aside:?}");
}

#[test]
fn reading_commands_make_no_data_folder_where_none_is_and_writers_refuse_linked_subfolders() {
    let dir = temp_dir("hostile-no-folder");
    let missing = dir.join("typo");
    for args in [vec!["patient", "list"], vec!["plan", "list"], vec!["progress", "P-1"]] {
        let mut a = args.clone();
        a.extend(["--data", s(&missing)]);
        let o = tonus(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stdout(&o));
        assert!(stderr(&o).contains("no data folder at"), "{}", stderr(&o));
    }
    assert!(!missing.exists(), "a folder was made");
    let stuff = dir.join("stuff");
    std::fs::create_dir_all(&stuff).expect("dir");
    let o = tonus(&["patient", "list", "--data", s(&stuff)]);
    assert!(stderr(&o).contains("is not a data folder"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&stuff).expect("ls").count(), 0);
    // A data folder whose sessions/ is a link elsewhere is not written through.
    let data = dir.join("data");
    ok(tonus(&["patient", "add", "P-1", "--data", s(&data)]));
    let outside = dir.join("outside");
    std::fs::create_dir_all(&outside).expect("dir");
    std::fs::remove_dir(data.join("sessions")).expect("rmdir");
    std::os::unix::fs::symlink(&outside, data.join("sessions")).expect("link");
    let o = tonus(&["patient", "add", "P-2", "--data", s(&data)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a folder of the data folder"), "{}", stderr(&o));
}

#[test]
fn what_a_killed_writer_left_is_reported_then_removed_and_unreadable_files_are_not_gone() {
    let dir = temp_dir("hostile-strays");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["patient", "add", "P-1", "--data", d]));
    record(&data.join("sessions/a.session"), "P-1", 1);
    ok(tonus(&["registry", "rebuild", "--data", d]));
    // A SIGKILLed import's temporary copy.
    std::fs::write(data.join("sessions/.new-AbC123.tmp"), b"half a copy").expect("stray");
    let o = tonus(&["registry", "check", "--data", d, "--json"]);
    let v = json(&o);
    let notes = v["notes"].to_string();
    assert!(notes.contains(".new-AbC123.tmp") && notes.contains("killed writer"), "{v}");
    ok(tonus(&["registry", "rebuild", "--data", d]));
    assert!(!data.join("sessions/.new-AbC123.tmp").exists(), "the stray is removed");
    // A planted second patient file for P-1 does not replace the patient's own.
    std::fs::write(
        data.join("patients/dup.ron"),
        "(\n    pseudonym: \"P-1\",\n    affected_side: None,\n    notes: \"planted\",\n)",
    )
    .expect("dup");
    let o = tonus(&["registry", "check", "--data", d, "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = json(&o);
    assert!(v["drift"].to_string().contains("patients/dup.ron") && v["drift"].to_string().contains("repeats"), "{v}");
    let list = json(&ok(tonus(&["patient", "list", "--data", d, "--json"])));
    assert!(!list.to_string().contains("planted"), "{list}");
}

#[test]
fn a_rebuild_by_a_user_who_cannot_read_every_file_changes_nothing() {
    // A second user is had through `runuser`, which needs root (as CI runs): as anyone else
    // the test has no other user to be, and says so.
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let nobody =
        root && Command::new("runuser").args(["-u", "nobody", "--", "true"]).status().is_ok_and(|s| s.success());
    if !nobody {
        eprintln!("not run: needs root and the user nobody");
        return;
    }
    let dir = temp_dir("hostile-unreadable");
    let data = dir.join("data");
    let d = s(&data);
    ok(tonus(&["patient", "add", "P-1", "--data", d]));
    record(&data.join("sessions/a.session"), "P-1", 1);
    ok(tonus(&["registry", "rebuild", "--data", d]));
    // As nobody, with the folder open to them but one session not readable.
    let _ = Command::new("chmod").args(["-R", "a+rwX", s(&dir)]).status();
    std::fs::set_permissions(data.join("sessions/a.session"), std::os::unix::fs::PermissionsExt::from_mode(0o600))
        .expect("chmod");
    let o = Command::new("runuser")
        .args(["-u", "nobody", "--", tonus_bin().to_str().expect("utf-8"), "registry", "rebuild", "--data", d])
        .output()
        .expect("runuser");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("cannot be read") && stderr(&o).contains("a rebuild would leave them"),
        "{}",
        stderr(&o)
    );
    let v = json(&ok(tonus(&["progress", "P-1", "--data", d, "--json"])));
    assert_eq!(v["sessions"].as_array().map(Vec::len), Some(1), "the session is still registered: {v}");
}
