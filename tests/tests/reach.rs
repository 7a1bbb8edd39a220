//! The reach stage and seed 002's experiment (issue 13): the plain command end to end, the
//! report's `reach` segment, the experiment's JSON and the check of its finding.

use tonus_tests::{json, stderr, temp_dir, tonus};

#[test]
fn a_reach_session_reports_its_trials() {
    let dir = temp_dir("reach");
    let out = dir.join("reach.session");
    let o = out.to_str().expect("utf-8");
    let r = tonus(&["simulate", "--stage", "reach", "--patient", "healthy", "--duration", "30", "--fast", "--out", o]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&tonus(&["report", o, "--json"]));
    let seg = &v["segments"][0];
    assert_eq!(seg["stage"].as_str(), Some("reach"), "{v}");
    let reach = &seg["reach"];
    // Five targets in 30 s (3 s each way). The session starts with the approach to the
    // reach's start (issue 23), so the first target is reached from the start too: a trial.
    assert_eq!(reach["trials"].as_u64(), Some(5), "{v}");
    let tv = reach["t_v_secs_mean"].as_f64().expect("t_v");
    let e = reach["error_m_mean"].as_f64().expect("E");
    // A healthy reach of 50 mm: some half a second, within a few millimetres.
    assert!((0.3..1.0).contains(&tv) && e < 0.01, "{reach}");
    // Other stages carry no reach.
    let p = dir.join("passive.session");
    let r = tonus(&[
        "simulate",
        "--stage",
        "passive",
        "--patient",
        "healthy",
        "--duration",
        "2",
        "--fast",
        "--out",
        p.to_str().expect("utf-8"),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&tonus(&["report", p.to_str().expect("utf-8"), "--json"]));
    assert!(v["segments"][0].get("reach").is_none(), "{v}");
    // Exports and re-run know the stage.
    let csv = dir.join("reach.csv");
    let r = tonus(&["export", o, "--csv", csv.to_str().expect("utf-8")]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(std::fs::read_to_string(&csv).expect("csv").contains(",reach,"));
    let again = dir.join("again.session");
    let r = tonus(&["rerun", o, "--out", again.to_str().expect("utf-8")]);
    assert!(r.status.success(), "{}", stderr(&r));
    let w = json(&tonus(&["report", again.to_str().expect("utf-8"), "--json"]));
    assert_eq!(w["segments"][0]["reach"], v_reach(&json(&tonus(&["report", o, "--json"]))));
}

fn v_reach(v: &serde_json::Value) -> serde_json::Value {
    v["segments"][0]["reach"].clone()
}

#[test]
fn experiment_seed002_prints_each_case_and_checks_the_finding() {
    let r = tonus(&["experiment", "seed002", "--seeds", "2", "--json"]);
    let v = json(&r);
    assert_eq!(v["experiment"].as_str(), Some("seed002"), "{v}");
    let cases: Vec<&str> = v["cases"].as_array().expect("cases").iter().filter_map(|c| c["case"].as_str()).collect();
    assert_eq!(cases, ["zeta_0.65", "zeta_1", "graded"]);
    for c in v["cases"].as_array().expect("cases") {
        assert!(c["t_v_secs_mean"].as_f64().is_some_and(|t| t > 0.0) && c["error_m_mean"].as_f64().is_some(), "{c}");
    }
    let f = &v["findings"];
    // ζ = 0.65 is the fastest, as in the seed; the exit code says whether the whole finding held.
    assert_eq!(f["fastest"].as_str(), Some("zeta_0.65"), "{f}");
    let holds = f["holds"].as_bool().expect("holds");
    assert_eq!(
        holds,
        f["fastest_is_zeta_0_65"].as_bool() == Some(true) && f["most_accurate_is_graded"].as_bool() == Some(true)
    );
    assert_eq!(r.status.code(), Some(i32::from(!holds)), "{}", stderr(&r));
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(6));
    // A bad seed count is refused.
    let r = tonus(&["experiment", "seed002", "--seeds", "0"]);
    assert_eq!(r.status.code(), Some(2));
}

#[test]
fn a_protocol_with_an_infeasible_damping_law_is_refused_by_name() {
    let dir = temp_dir("reach-protocols");
    let shipped =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/protocols/seed000_tracking.ron"))
            .expect("the shipped protocol");
    let body = shipped.trim_end().strip_suffix(')').expect("a RON struct");
    let human = "human: (mass_kg: 1.5, damping_ns_per_m: 25.0, stiffness_n_per_m: 300.0)";
    for (name, extra, needle) in [
        (
            "reach-zeta",
            format!("reach: (distance_m: 0.05, trial_secs: 3.0, robot_mass_kg: 2.0, robot_stiffness_n_per_m: 100.0, damping: Fixed(zeta: 0.1), {human}),"),
            Some("`reach.damping` infeasible"),
        ),
        (
            "reach-distance",
            format!("reach: (distance_m: -0.05, trial_secs: 3.0, robot_mass_kg: 2.0, robot_stiffness_n_per_m: 100.0, damping: Graded, {human}),"),
            Some("`reach.distance_m` must be more than 0"),
        ),
        (
            // ζ = 0.2 with K_r = 0 (the active stage): 0.2 · 2√(3.5 · 300) = 13 N·s/m < 25.
            "adaptive-zeta",
            format!("adaptive_damping: (law: Some(Fixed(zeta: 0.2)), robot_mass_kg: 2.0, {human}),"),
            Some("`adaptive_damping.law` adaptive damping: infeasible"),
        ),
        (
            "adaptive-nan",
            "adaptive_damping: (law: Some(Graded), robot_mass_kg: NaN, human: (mass_kg: 1.5, damping_ns_per_m: 25.0, stiffness_n_per_m: 300.0)),".to_owned(),
            Some("`adaptive_damping.robot_mass_kg`"),
        ),
        ("adaptive-graded", format!("adaptive_damping: (law: Some(Graded), robot_mass_kg: 2.0, {human}),"), None),
    ] {
        let protocol = dir.join(format!("{name}.ron"));
        std::fs::write(&protocol, format!("{body}    {extra}\n)\n")).expect("write");
        let out = dir.join(format!("{name}.session"));
        let r = tonus(&[
            "simulate",
            "--stage",
            "resistive",
            "--patient",
            "healthy",
            "--duration",
            "1",
            "--fast",
            "--protocol",
            protocol.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        match needle {
            Some(n) => {
                assert_eq!(r.status.code(), Some(2), "{name}: {}", stderr(&r));
                assert!(stderr(&r).contains(n), "{name}: {}", stderr(&r));
                assert!(!out.exists(), "{name} wrote a file");
            }
            None => assert!(r.status.success(), "{name}: {}", stderr(&r)),
        }
    }
}
