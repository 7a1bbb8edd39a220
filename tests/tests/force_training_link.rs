//! Force training over the device link against `tonus emulate` in another process (issue 12).
//! A binary of its own: cargo runs the tests of one binary in parallel, and the CPU-heavy
//! simulations beside it starved this real-time test's loop and emulator on a 2-core machine
//! (a late convergence, once a speed-limit trip).

use tonus_tests::{Emulator, json, stderr, temp_dir, tonus};

const FORCE_TRAINING_KEYS: [&str; 5] =
    ["position_converged_secs", "alpha_min", "alpha_mean_after_convergence", "force_rmse_n", "position_rmse_m"];

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} is not a number: {v}"))
}

#[test]
fn force_training_over_the_link_with_the_emulated_patient_in_the_stage() {
    let emu = Emulator::start(&["--patient", "healthy", "--stage", "force-training", "--watchdog-ms", "250"]);
    // Let the emulator run a while first: its patient rests until a console drives the device
    // (pushing a vented arm with the session's 30 N tripped the speed limit at the start).
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let dir = temp_dir("ft-link");
    let out = dir.join("udp.session");
    let device = format!("udp://{}", emu.addr);
    let o = tonus(&[
        "run",
        "--device",
        &device,
        "--stage",
        "force-training",
        "--duration",
        // 6 s of force training after the approach to the circle (150 mm at 50 mm/s: 5.6 s).
        "12",
        "--out",
        out.to_str().expect("utf-8"),
        "--json",
    ]);
    assert!(o.status.success(), "exit {:?}: {} {}", o.status.code(), stderr(&o), String::from_utf8_lossy(&o.stdout));
    assert_eq!(json(&o)["trips"], serde_json::json!([]));
    let _stats = emu.stop();
    let r = tonus(&["report", out.to_str().expect("utf-8"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let v = json(&r);
    // Every segment's stage and length, for a failure's message.
    let segments: Vec<String> = v["segments"]
        .as_array()
        .map(|a| a.iter().map(|s| format!("{} {} s", s["stage"], s["duration_secs"])).collect())
        .unwrap_or_default();
    let ft = &v["segments"][0]["force_training"];
    assert!(ft.is_object(), "the first segment has no force-training metrics; segments: {segments:?}");
    for k in FORCE_TRAINING_KEYS {
        assert!(ft.get(k).is_some(), "force_training lacks {k}: {ft}");
    }
    // The emulated patient pushed with the arrow (one left passive misses F_d by its whole
    // 30 N): after convergence its force follows F_d about as in the simulator (~8 N). The
    // seed's ~3 s convergence is checked headless (force_training.rs); over a real-time link
    // on this stalling VM it came at 3.95 s once in some fifteen runs, so the bound here is
    // that it converges, with room: 4.5 s after the approach. (`position_converged_secs` is the
    // end of the *last* excursion over 30 mm. The late excursions this test used to meet were
    // the controller stepping 1 ms per fresh frame whatever device time the frame covered:
    // fixed in `TickCore`, issue 23 kind 8.)
    // The segment starts with the approach to the circle (issue 23): its time is taken off.
    let approach_secs = v["approaches"]
        .as_array()
        .and_then(|a| a.first())
        .map_or(0.0, |a| number(a, "end_secs") - number(a, "start_secs"));
    assert!(
        number(ft, "position_converged_secs") - approach_secs < 4.5,
        "{ft}; approach {approach_secs} s; segments: {segments:?}"
    );
    assert!(number(ft, "patient_force_rmse_n") < 15.0, "{ft}");
}
