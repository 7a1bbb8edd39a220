//! `tonus bench loop` runs the bare loop, the control loop and the control loop recording
//! every tick, in both phases, and reports the contract keys. Timing is
//! not asserted here (a shared machine stalls); the figures are quoted in the user guide
//! (`docs/guide/src/engineer/loop-jitter.md`).

use tonus_tests::{json, stderr, tonus};

#[test]
fn bench_loop_reports_both_loops_in_both_phases() {
    let o = tonus(&["bench", "loop", "--rounds", "2", "--round-secs", "0.1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    for phase in ["alone", "loaded"] {
        for kind in ["bare", "control", "recording"] {
            let s = &v[phase][kind];
            assert_eq!(s["ticks"], 200, "{v}");
            for key in ["period_error_p50_us", "period_error_p99_us", "period_error_p9999_us", "period_error_max_us"] {
                assert!(s[key].as_f64().is_some_and(|x| x >= 0.0), "{phase}/{kind}/{key}: {v}");
            }
            assert!(s["missed_periods"].as_u64().is_some());
        }
        assert!(v[phase]["ratio_p50"].as_f64().is_some_and(|r| r > 0.0));
        assert!(v[phase]["ratio_p99"].as_f64().is_some_and(|r| r > 0.0));
        assert!(v[phase]["recording_dropped_samples"].as_u64().is_some(), "{v}");
    }
    let o = tonus(&["bench", "loop", "--rounds", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--rounds"), "{}", stderr(&o));
    let o = tonus(&["bench", "gui", "--frames", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--frames"), "{}", stderr(&o));
}
