//! `tonus experiment`: its exit code says whether every finding held.

use tonus_tests::{json, stderr, tonus};

#[test]
fn a_finding_that_fails_makes_the_experiment_exit_1_and_still_reports() {
    // 0.3 s is too short for finding 2 (error rising with stiffness in active); the run is
    // deterministic, so it fails the same way every time.
    let o = tonus(&["experiment", "seed000", "--seeds", "1", "--duration", "0.3", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v = json(&o);
    let findings = v["findings"].as_array().expect("findings");
    assert_eq!(findings.len(), 4);
    assert!(findings.iter().any(|f| f["holds"] == serde_json::json!(false)), "{v}");
    // Stages by their command-line names, in the runs and in their metrics.
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 18, "{v}");
    for r in runs {
        for stage in [&r["stage"], &r["metrics"]["stage"]] {
            assert!(["passive", "active-assistive", "active"].contains(&stage.as_str().expect("stage")), "{r}");
        }
    }
    // Long enough, every finding holds: exit 0.
    let o = tonus(&["experiment", "seed000", "--seeds", "1", "--duration", "3"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
