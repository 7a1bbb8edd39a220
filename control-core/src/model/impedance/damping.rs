//! The robot's viscosity for a chosen damping ratio of patient and robot together (seed 002,
//! eq. 4): `ζ = (B_e + B_r) / (2 √((M_e + M_r)(K_e + K_r)))`, so
//! `B_r = 2ζ √((M_e + M_r)(K_e + K_r)) − B_e`. A negative `B_r` (the patient alone is more damped
//! than ζ asks) would need a robot that feeds energy in: refused, not clamped.

/// The patient's and the robot's impedance along the movement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DampingInputs {
    /// The patient's `M_e`, kg.
    pub me_kg: f64,
    /// The patient's `B_e`, N·s/m.
    pub be_ns_per_m: f64,
    /// The patient's `K_e`, N/m.
    pub ke_n_per_m: f64,
    /// The robot's `M_r`, kg (seed 002: 2.0).
    pub mr_kg: f64,
    /// The robot's `K_r`, N/m (seed 002: 500).
    pub kr_n_per_m: f64,
}

/// Seed 002's robot inertia, kg.
pub const SEED002_ROBOT_MASS_KG: f64 = 2.0;
/// Seed 002's robot stiffness, N/m.
pub const SEED002_ROBOT_STIFFNESS_N_PER_M: f64 = 500.0;

use crate::model::math::compact;

/// Why no robot damping is given.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DampingError {
    /// An input out of its domain.
    #[error("{0}")]
    Input(String),
    /// ζ needs a negative robot damping.
    #[error(
        "infeasible: ζ = {zeta_shown} needs a robot damping of {needed_shown} N·s/m, below zero: the patient's \
         own damping B_e = {be_shown} N·s/m already gives ζ = {zpo_shown}; choose ζ ≥ {least_shown}",
        zeta_shown = compact(*zeta),
        needed_shown = compact((needed_ns_per_m * 100.0).round() / 100.0),
        be_shown = compact(*be_ns_per_m),
        zpo_shown = compact((zeta_patient_only * 1e4).round() / 1e4),
        least_shown = least_feasible_shown(*zeta_patient_only)
    )]
    Infeasible {
        /// The ζ asked for.
        zeta: f64,
        /// What eq. 4 gives, N·s/m (negative).
        needed_ns_per_m: f64,
        /// The patient's damping.
        be_ns_per_m: f64,
        /// ζ with `B_r = 0`.
        zeta_patient_only: f64,
    },
}

/// The least feasible ζ as advised: rounded *up* at the third decimal, so the ζ advised is one
/// that is accepted (rounded to nearest, 0.1349 was advised as 0.135 and 0.1354 as 0.135,
/// which was then refused).
fn least_feasible_shown(zeta_patient_only: f64) -> String {
    let up = (zeta_patient_only * 1000.0).ceil() / 1000.0;
    // The division may land a hair below the exact value: step once more if it does.
    let up = if up < zeta_patient_only { up + 0.001 } else { up };
    compact(up)
}

/// `B_r` for `zeta` (eq. 4), N·s/m.
///
/// # Errors
/// ζ not positive, a mass or stiffness negative (or both sums zero), a damping negative, a
/// value not finite; or a negative result ([`DampingError::Infeasible`]).
pub fn robot_damping_ns_per_m(zeta: f64, i: &DampingInputs) -> Result<f64, DampingError> {
    let named = [
        ("--zeta", zeta),
        ("--me", i.me_kg),
        ("--be", i.be_ns_per_m),
        ("--ke", i.ke_n_per_m),
        ("--mr", i.mr_kg),
        ("--kr", i.kr_n_per_m),
    ];
    if let Some((name, v)) = named.iter().find(|(_, v)| !v.is_finite()) {
        return Err(DampingError::Input(format!("{name} {} is not a finite number", compact(*v))));
    }
    if zeta <= 0.0 {
        return Err(DampingError::Input(format!("--zeta {}: the damping ratio must be positive", compact(zeta))));
    }
    if let Some((name, v)) = named[1..].iter().find(|(_, v)| *v < 0.0) {
        return Err(DampingError::Input(format!("{name} {} is negative", compact(*v))));
    }
    let (m, k) = (i.me_kg + i.mr_kg, i.ke_n_per_m + i.kr_n_per_m);
    if m <= 0.0 || k <= 0.0 {
        return Err(DampingError::Input(format!(
            "M_e + M_r = {} kg and K_e + K_r = {} N/m must both be positive: no oscillator, no damping ratio",
            compact(m),
            compact(k)
        )));
    }
    let critical = 2.0 * (m * k).sqrt();
    let needed = zeta * critical - i.be_ns_per_m;
    if needed < 0.0 {
        return Err(DampingError::Infeasible {
            zeta,
            needed_ns_per_m: needed,
            be_ns_per_m: i.be_ns_per_m,
            zeta_patient_only: i.be_ns_per_m / critical,
        });
    }
    Ok(needed)
}

/// Seed 002's case 3, the damping ratio graded along the reach: `0.65 + 0.35 X_e/X_d`, with
/// `X_e/X_d` limited to `[0, 1]` (a hand before the start or past the target keeps the end's ζ).
#[must_use]
pub fn graded_zeta(xe_m: f64, xd_m: f64) -> f64 {
    let progress = if xd_m.abs() > 0.0 { (xe_m / xd_m).clamp(0.0, 1.0) } else { 1.0 };
    0.35f64.mul_add(progress, 0.65)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Eq. 4 read back: the ζ of the robot damping given is the ζ asked for.
        #[test]
        fn the_damping_ratio_comes_back(
            zeta in 0.05f64..3.0, me in 0.0f64..20.0, be in 0.0f64..200.0, ke in 0.0f64..20_000.0,
            mr in 0.1f64..10.0, kr in 10.0f64..2_000.0,
        ) {
            let i = DampingInputs { me_kg: me, be_ns_per_m: be, ke_n_per_m: ke, mr_kg: mr, kr_n_per_m: kr };
            match robot_damping_ns_per_m(zeta, &i) {
                Ok(br) => {
                    let back = (be + br) / (2.0 * ((me + mr) * (ke + kr)).sqrt());
                    prop_assert!(br >= 0.0 && (back - zeta).abs() < 1e-9 * zeta.max(1.0));
                }
                Err(DampingError::Infeasible { zeta_patient_only, .. }) => prop_assert!(zeta_patient_only > zeta),
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }

    fn subject_a_85cm_20n() -> DampingInputs {
        // Seed 002 Table I, subject A, condition I, l = 85 cm, F_d = 20 N; the seed's robot.
        DampingInputs { me_kg: 4.47, be_ns_per_m: 87.07, ke_n_per_m: 1799.9, mr_kg: 2.0, kr_n_per_m: 500.0 }
    }

    #[test]
    fn worked_values() {
        // (4.47 + 2)(1799.9 + 500) = 6.47 · 2299.9 = 14880.353; √ = 121.98505;
        // ζ = 0.65: 2 · 0.65 · 121.98505 − 87.07 = 158.58057 − 87.07 = 71.51057.
        let b = robot_damping_ns_per_m(0.65, &subject_a_85cm_20n()).expect("feasible");
        assert!((b - 71.510_57).abs() < 1e-4, "{b}");
        // ζ = 1.0: 243.97010 − 87.07 = 156.90010.
        let b = robot_damping_ns_per_m(1.0, &subject_a_85cm_20n()).expect("feasible");
        assert!((b - 156.900_10).abs() < 1e-4, "{b}");
        // A unit oscillator: M = 1, K = 1 (robot only), ζ = 0.5 → B_r = 1.
        let unit = DampingInputs { me_kg: 0.0, be_ns_per_m: 0.0, ke_n_per_m: 0.0, mr_kg: 1.0, kr_n_per_m: 1.0 };
        assert!((robot_damping_ns_per_m(0.5, &unit).expect("unit") - 1.0).abs() < 1e-15);
    }

    #[test]
    fn a_negative_result_is_refused_with_the_least_feasible_zeta() {
        // ζ = 0.3: 2 · 0.3 · 121.98505 = 73.19103 < 87.07; with B_r = 0 ζ = 87.07/243.97010 = 0.35689.
        let e = robot_damping_ns_per_m(0.3, &subject_a_85cm_20n()).expect_err("infeasible");
        match &e {
            DampingError::Infeasible { needed_ns_per_m, zeta_patient_only, .. } => {
                assert!((needed_ns_per_m + 13.878_97).abs() < 1e-4, "{needed_ns_per_m}");
                assert!((zeta_patient_only - 0.356_89).abs() < 1e-5, "{zeta_patient_only}");
            }
            other @ DampingError::Input(_) => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("infeasible") && e.to_string().contains("0.357"), "{e}");
    }

    /// The ζ the refusal advises, read back from its words.
    fn advised(e: &DampingError) -> f64 {
        let text = e.to_string();
        let (_, after) = text.rsplit_once("choose ζ ≥ ").expect("advice");
        after.parse().expect("a number")
    }

    #[test]
    fn the_advised_zeta_is_accepted() {
        // Unit oscillator (M = 1, K = 1, critical damping 2): B_e = 0.27008 gives ζ = 0.13504
        // with B_r = 0; rounded to nearest that was advised as 0.135, which needs B_r < 0.
        let mut i = DampingInputs { me_kg: 0.0, be_ns_per_m: 0.270_08, ke_n_per_m: 0.0, mr_kg: 1.0, kr_n_per_m: 1.0 };
        let e = robot_damping_ns_per_m(0.1, &i).expect_err("infeasible");
        assert!((advised(&e) - 0.136).abs() < 1e-12, "{e}");
        robot_damping_ns_per_m(advised(&e), &i).expect("the advised ζ is feasible");
        // Exactly on a thousandth it is advised as it is.
        i.be_ns_per_m = 0.27;
        let e = robot_damping_ns_per_m(0.1, &i).expect_err("infeasible");
        assert!((advised(&e) - 0.135).abs() < 1e-12, "{e}");
        robot_damping_ns_per_m(advised(&e), &i).expect("the advised ζ is feasible");
        // Over a sweep of patients' damping, every advice is accepted.
        for n in 1..2000 {
            i.be_ns_per_m = f64::from(n) * 0.000_997;
            if let Err(e) = robot_damping_ns_per_m(0.000_1, &i) {
                robot_damping_ns_per_m(advised(&e), &i).unwrap_or_else(|e2| panic!("{e} → {e2}"));
            }
        }
    }

    #[test]
    fn huge_numbers_are_written_compactly() {
        let i = DampingInputs { me_kg: 1e300, be_ns_per_m: 1e300, ke_n_per_m: 1.0, mr_kg: 1.0, kr_n_per_m: 1.0 };
        let e = robot_damping_ns_per_m(0.5, &i).expect_err("infeasible");
        assert!(e.to_string().len() < 400 && !e.to_string().contains("000000"), "{e}");
        let mut i = subject_a_85cm_20n();
        i.me_kg = -1e300;
        let e = robot_damping_ns_per_m(0.65, &i).expect_err("negative");
        assert!(e.to_string().contains("-1e300 is negative"), "{e}");
    }

    #[test]
    fn inputs_out_of_their_domain_are_named() {
        let mut i = subject_a_85cm_20n();
        assert!(matches!(robot_damping_ns_per_m(0.0, &i), Err(DampingError::Input(m)) if m.contains("--zeta")));
        i.me_kg = -1.0;
        assert!(matches!(robot_damping_ns_per_m(0.65, &i), Err(DampingError::Input(m)) if m.contains("--me")));
        i.me_kg = f64::NAN;
        assert!(matches!(robot_damping_ns_per_m(0.65, &i), Err(DampingError::Input(m)) if m.contains("--me")));
        let none = DampingInputs { me_kg: 0.0, be_ns_per_m: 0.0, ke_n_per_m: 0.0, mr_kg: 0.0, kr_n_per_m: 0.0 };
        assert!(matches!(robot_damping_ns_per_m(0.65, &none), Err(DampingError::Input(_))));
    }

    #[test]
    fn the_graded_zeta_runs_from_065_to_1() {
        assert!((graded_zeta(0.0, 0.04) - 0.65).abs() < 1e-15);
        assert!((graded_zeta(0.02, 0.04) - 0.825).abs() < 1e-15);
        assert!((graded_zeta(0.04, 0.04) - 1.0).abs() < 1e-15);
        assert!((graded_zeta(0.06, 0.04) - 1.0).abs() < 1e-15, "past the target");
        assert!((graded_zeta(-0.01, 0.04) - 0.65).abs() < 1e-15, "behind the start");
    }
}
