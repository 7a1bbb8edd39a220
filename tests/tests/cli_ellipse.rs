//! `tonus ellipse` end to end, against values worked out by hand.

use tonus_tests::{json, stderr, tonus};

fn close(v: &serde_json::Value, want: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - want).abs() < 1e-9 * (1.0 + want.abs()))
}

#[test]
fn muscle_to_endpoint_worked_by_hand() {
    // l1 = 1, l2 = 2, θ1 = 0, θ2 = π/2, (k1, k2, k3) = (1, 2, 3): J = [[−2, −2], [1, 0]],
    // K = J⁻ᵀ Kj J⁻¹ = [[1.25, 1], [1, 3]]. Eigenvalues 2.125 ± √(0.875² + 1), major axis
    // at ½ atan2(2, −1.75).
    let o = tonus(&[
        "ellipse",
        "--l1",
        "1",
        "--l2",
        "2",
        "--theta1",
        "0",
        "--theta2",
        "1.5707963267948966",
        "--muscle",
        "1,2,3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let k = &v["endpoint_stiffness_n_per_m"];
    assert!(close(&k[0][0], 1.25) && close(&k[0][1], 1.0) && close(&k[1][0], 1.0) && close(&k[1][1], 3.0), "{v}");
    let r = (0.875_f64.powi(2) + 1.0).sqrt();
    assert!(close(&v["principal_stiffness_n_per_m"][0], 2.125 + r));
    assert!(close(&v["principal_stiffness_n_per_m"][1], 2.125 - r));
    assert!(close(&v["major_axis_angle_rad"], 0.5 * 2.0_f64.atan2(-1.75)));
}

#[test]
fn negative_angles_in_both_spellings() {
    let a = tonus(&[
        "ellipse",
        "--l1",
        "0.3",
        "--l2",
        "0.3",
        "--theta1=-0.2",
        "--theta2",
        "1.6",
        "--muscle",
        "6,2,5",
        "--json",
    ]);
    let b = tonus(&[
        "ellipse", "--l1", "0.3", "--l2", "0.3", "--theta1", "-0.2", "--theta2", "1.6", "--muscle", "6,2,5", "--json",
    ]);
    assert!(a.status.success() && b.status.success(), "{} {}", stderr(&a), stderr(&b));
    assert_eq!(json(&a), json(&b));
}

#[test]
fn endpoint_to_muscle_round_trip_and_feasibility() {
    // Muscle (6, 2, 5) gives some K; asking for that K back gives (6, 2, 5), feasible in the
    // simulator's ranges (shoulder and bi-articular 1.597..12.77, elbow 0.399..3.193).
    let fwd = json(&tonus(&[
        "ellipse", "--l1", "0.3", "--l2", "0.3", "--theta1", "0.1", "--theta2", "1.6", "--muscle", "6,2,5", "--json",
    ]));
    let k = &fwd["endpoint_stiffness_n_per_m"];
    let arg = format!("{},{},{}", k[0][0], k[0][1], k[1][1]);
    let o = tonus(&[
        "ellipse",
        "--l1",
        "0.3",
        "--l2",
        "0.3",
        "--theta1",
        "0.1",
        "--theta2",
        "1.6",
        "--endpoint",
        &arg,
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    let m = &v["muscle_stiffness_nm_per_rad"];
    assert!(close(&m[0], 6.0) && close(&m[1], 2.0) && close(&m[2], 5.0), "{v}");
    assert_eq!(v["feasible"], serde_json::json!(true));
    assert!(v.get("nearest_feasible").is_none());
}

#[test]
fn infeasible_endpoint_gets_the_nearest_feasible_ellipse() {
    // A long thin ellipse across the arm needs a negative bi-articular stiffness here.
    let o = tonus(&[
        "ellipse",
        "--l1",
        "0.3",
        "--l2",
        "0.3",
        "--theta1",
        "0.1",
        "--theta2",
        "1.6",
        "--endpoint",
        "400,-300,50",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["feasible"], serde_json::json!(false));
    let n = &v["nearest_feasible"];
    let ranges = &v["ranges_nm_per_rad"];
    for i in 0..3 {
        let k = n["muscle_stiffness_nm_per_rad"][i].as_f64().expect("k");
        let (lo, hi) = (ranges[i][0].as_f64().expect("lo"), ranges[i][1].as_f64().expect("hi"));
        assert!(k >= lo - 1e-9 && k <= hi + 1e-9, "pair {i}: {k} outside {lo}..{hi}");
    }
    assert!(n["distance_n_per_m"].as_f64().expect("distance") > 0.0);
}

#[test]
fn singular_posture_and_bad_lists_exit_2() {
    let o = tonus(&["ellipse", "--l1", "0.3", "--l2", "0.3", "--theta1", "0", "--theta2", "0", "--muscle", "1,1,1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("singular"), "{}", stderr(&o));
    let o = tonus(&["ellipse", "--l1", "0.3", "--l2", "0.3", "--theta1", "0", "--theta2", "1", "--muscle", "1,1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("3 comma-separated numbers"), "{}", stderr(&o));
    let o = tonus(&["ellipse", "--l1", "-0.3", "--l2", "0.3", "--theta1", "0", "--theta2", "1", "--muscle", "1,1,1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--l1"), "{}", stderr(&o));
    let o = tonus(&["ellipse", "--l1", "0.3", "--l2", "0.3", "--theta1", "0", "--theta2", "1"]);
    assert_eq!(o.status.code(), Some(2));
}
