//! Every number the user gives has a documented range, refused outside it with the same words
//! in every command: the user guide's table (`docs/guide/src/reference/input-ranges.md`) is
//! the code's table, every bounded option of the
//! command line is in it, and sample refusals read the same across commands.

use std::path::Path;
use tonus_tests::{stderr, tonus};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace")
}

#[test]
fn the_guide_shows_the_table_of_input_ranges_the_code_enforces() {
    let chapter = "docs/guide/src/reference/input-ranges.md";
    let guide = std::fs::read_to_string(root().join(chapter)).expect(chapter);
    let table = control_core::config::ranges::markdown_table();
    assert!(guide.contains(&table), "{chapter} must hold this table verbatim:\n{table}");
}

#[test]
fn every_bounded_option_of_the_command_line_has_a_documented_range() {
    let dir = root().join("app/src/cli");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).expect("cli") {
        let path = entry.expect("entry").path();
        let text = std::fs::read_to_string(&path).expect("source");
        for part in text.split("bounded").skip(1) {
            // `bounded("--x")`, `bounded_count::<u32>("--x")`, `bounded_list::<3>("--x")`.
            let Some(start) = part.find("(\"--") else { continue };
            if start > 20 {
                continue;
            }
            let rest = &part[start + 2..];
            let option = &rest[..rest.find('"').expect("closing quote")];
            seen += 1;
            assert!(
                control_core::config::ranges::range(control_core::config::ranges::Source::CommandLine, option)
                    .is_some(),
                "{}: {option} has no documented range",
                path.display()
            );
        }
    }
    assert!(seen >= 20, "found only {seen} bounded options");
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn the_same_bad_value_gets_the_same_words_in_every_command() {
    let session = root().join("sessions/example-P-014.session");
    let s = session.to_str().expect("p");
    let cases: [&[&str]; 3] = [
        &[
            "simulate",
            "--stage",
            "passive",
            "--patient",
            "none",
            "--duration",
            "1",
            "--out",
            "/tmp/x",
            "--mech-stiffness",
        ],
        &["run", "--device", "sim", "--stage", "passive", "--duration", "1", "--out", "/tmp/x", "--mech-stiffness"],
        &["rerun", s, "--out", "/tmp/x", "--mech-stiffness"],
    ];
    for args in cases {
        let mut args = args.to_vec();
        args.push("-1");
        let o = tonus(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let e = stderr(&o);
        assert!(
            e.contains(
                "invalid value '-1' for '--mech-stiffness <MECH_STIFFNESS>': must be from 0 to 5000 N/m, got -1 N/m"
            ),
            "{args:?}: {e}"
        );
    }
    // A huge value in compact numbers, and the durations' bound in each long command.
    let huge: [&[&str]; 2] = [
        &["identify", "--device", "sim", "--out", "/tmp/x.ron", "--level-secs", "1e308"],
        &["run", "--device", "sim", "--stage", "passive", "--out", "/tmp/x", "--duration", "1e308"],
    ];
    for args in huge {
        let e = stderr(&tonus(args));
        assert!(e.contains("got 1e308 s"), "{args:?}: {e}");
        assert!(!e.contains("000000000000"), "{e}");
    }
    let e = stderr(&tonus(&[
        "run",
        "--device",
        "sim",
        "--stage",
        "passive",
        "--duration",
        "1",
        "--out",
        "/tmp/x",
        "--watchdog-ms",
        "1e8",
    ]));
    assert!(e.contains("must be from 1 to 10000 ms, got 1e8 ms"), "{e}");
    let e = stderr(&tonus(&["bench", "loop", "--rounds", "0"]));
    assert!(e.contains("must be from 1 to 100000, a whole number, got 0"), "{e}");
    for (args, needle) in [
        (vec!["--seed", "-1"], "must be from 0 to 9007199254740991, a whole number, got -1"),
        (vec!["--seed", "18446744073709551616"], "got 1.8446744073709552e19"),
        (vec!["--fault", "sensor-nan@1e400"], "fault time must be from 0 to 86400 s, got inf s"),
    ] {
        let mut all = vec!["simulate", "--stage", "passive", "--patient", "none", "--duration", "1", "--out", "/tmp/x"];
        all.extend(args);
        let e = stderr(&tonus(&all));
        assert!(e.contains(needle), "{all:?}: {e}");
    }
    let e = stderr(&tonus(&["identify", "--device", "sim", "--out", "/tmp/x.ron", "--level-secs", "0.3"]));
    assert!(e.contains("'--level-secs <LEVEL_SECS>': must be from 1 to 60 s, got 0.3 s"), "{e}");
}

#[test]
#[expect(clippy::too_many_lines, reason = "a scenario reads top to bottom, step by step")]
fn configs_are_checked_for_range_and_consistency() {
    let dir = tonus_tests::temp_dir("ranges-config");
    let base = std::fs::read_to_string(root().join("assets/robot/simulator.ron")).expect("robot");
    let out = dir.join("s.session");
    let o = out.to_str().expect("p");
    for (from, to, needle) in [
        (
            "tip_resolution_m: 0.000005",
            "tip_resolution_m: 5.0",
            "`sensors.tip_resolution_m` must be from 0 to 0.001 m, got 5 m",
        ),
        (
            "link_timeout_secs: 0.25",
            "link_timeout_secs: 100000.0",
            "`timing.link_timeout_secs` must be from 0.001 to 10 s, got 100000 s",
        ),
        (
            "velocity_limit_m_per_s: 0.5",
            "velocity_limit_m_per_s: 1e9",
            "`safety.velocity_limit_m_per_s` must be more than 0 and at most 10 m/s",
        ),
        // The pressure map cannot give the shoulder's top stiffness within the supply.
        ("max_nm_per_rad: 14.2597", "max_nm_per_rad: 40.0", "cannot give the shoulder pair's stiffness range"),
        ("lc1_m: 0.15", "lc1_m: 1.9", "`links.lc1_m` must lie on its link (at most its length, 0.3 m), got 1.9 m"),
        ("overrun_threshold_secs: 0.002", "overrun_threshold_secs: 0.5", "must be at most timing.overrun_bound_secs"),
    ] {
        assert!(base.contains(from), "{from}");
        let robot = dir.join("robot.ron");
        std::fs::write(&robot, base.replace(from, to)).expect("write");
        let r = robot.to_str().expect("p");
        let e = stderr(&tonus(&[
            "simulate",
            "--stage",
            "passive",
            "--patient",
            "none",
            "--duration",
            "1",
            "--out",
            o,
            "--robot",
            r,
        ]));
        assert!(e.contains(needle), "{to}: {e}");
    }
    // A path faster than the robot may move its tip.
    let e = stderr(&tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "none",
        "--duration",
        "1",
        "--out",
        o,
        "--amplitude",
        "0.1",
        "--omega",
        "40",
    ]));
    assert!(e.contains("faster than the robot's velocity limit of 0.500 m/s"), "{e}");
    // A missing patient file is "cannot read", not "not a virtual patient".
    let e = stderr(&tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "/nowhere/p.ron",
        "--duration",
        "1",
        "--out",
        o,
    ]));
    assert!(e.contains("cannot read /nowhere/p.ron"), "{e}");
    assert!(!out.exists());
}
