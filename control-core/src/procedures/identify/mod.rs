//! Identification of the pressure map (SPEC §3.4, §5; `tonus identify`).
//!
//! For each muscle pair in turn, the pair's mean pressure is stepped over `levels` values from
//! `min_mean_pa` to `max_mean_pa` while the other pairs sit at `base_mean_pa`, with no pressure
//! difference anywhere, so the muscles hold the arm around the rest posture. Something displaces
//! the handle by a few millimetres in every direction and holds it still at each point — the
//! simulator's identification probe (`sim::probe`), or an engineer's hand on a real robot.
//! Only still samples count (tip speed below `still_speed_m_per_s`, after the pressures settle):
//! then the muscles' torque balances the handle force exactly, `Jᵀ(q) F = K_q (q − q₀) + τ₀`,
//! and a least-squares fit over the level gives the joint stiffness `K_q`. With the pair
//! coordinates `φ = (θ1, θ2, θ1 + θ2)`, `K_q = [[k1 + k3, k3], [k3, k2 + k3]]`, so each level
//! yields all three pair stiffnesses. Finally each pair's points `(k, P+)` are fitted with
//! eq. 9, `P+ = a k² + b k + c`, and the stiffness range follows from the mean-pressure range.
//!
//! The run is paced by the control loop's `Pacer` and watched by the same
//! [`SafetySupervisor`](crate::runtime::safety::SafetySupervisor) as a session; a trip ends it
//! with the device deactivated. The sweep itself is in `sweep`.

mod levels;
mod plan;
mod sweep;

pub use plan::{Identification, IdentifyError, IdentifyPlan, LevelResult};

use crate::config::{PressureMapCoeffs, RobotConfig};
use crate::control::pressure::mean_pressure;
use crate::device::Device;
use crate::model::math::solve3;
use crate::model::stiffness::StiffnessRange;
use crate::runtime::Clock;
use nalgebra::{Matrix3, Vector3};

/// Fits `P = a k² + b k + c` to `(k, P)` points; returns the coefficients and the RMS, Pa.
///
/// # Errors
/// [`IdentifyError::Fit`] when the points do not determine a rising map.
pub fn fit_pressure_map(
    pair: usize,
    points: &[(f64, f64)],
    k_span: (f64, f64),
) -> Result<(PressureMapCoeffs, f64), IdentifyError> {
    let fail = |reason: String| IdentifyError::Fit { pair: pair + 1, reason };
    // The normal equations Σ z zᵀ · (a, b, c) = Σ z P with z = (k², k, 1).
    let mut m = Matrix3::zeros();
    let mut r = Vector3::zeros();
    for &(k, p) in points {
        let z = Vector3::new(k * k, k, 1.0);
        m += z * z.transpose();
        r += z * p;
    }
    let [a, b, c]: [f64; 3] =
        solve3(m, r).ok_or_else(|| fail("fewer than three distinct stiffness values".into()))?.into();
    let coeffs = PressureMapCoeffs { a, b, c };
    let (lo, hi) = k_span;
    if 2.0 * a * lo + b <= 0.0 || 2.0 * a * hi + b <= 0.0 {
        return Err(fail(format!(
            "the fitted map P = {a:.4} k² + {b:.1} k + {c:.1} does not rise over the measured stiffness \
             {lo:.3}..{hi:.3} N·m/rad: pressure does not stiffen this pair"
        )));
    }
    let sq: f64 = points.iter().map(|&(k, p)| (mean_pressure(&coeffs, k) - p).powi(2)).sum();
    Ok((coeffs, (sq / points.len().max(1) as f64).sqrt()))
}

/// The stiffness at which the map gives mean pressure `p_pa` (the rising root).
#[must_use]
pub fn stiffness_at(c: &PressureMapCoeffs, p_pa: f64) -> f64 {
    if c.a.abs() < 1e-12 * c.b.abs().max(1.0) {
        return (p_pa - c.c) / c.b;
    }
    let disc = (c.b * c.b - 4.0 * c.a * (c.c - p_pa)).max(0.0);
    // The root where 2ak + b > 0, written to avoid cancellation.
    let q = -0.5 * (c.b + c.b.signum() * disc.sqrt());
    let (r1, r2) = (q / c.a, (c.c - p_pa) / q);
    if 2.0 * c.a * r1 + c.b > 0.0 { r1 } else { r2 }
}

/// Runs an identification on `device` (configured and activated here, deactivated at the end)
/// paced at the robot's rate by the control loop's [`Pacer`](crate::runtime::Pacer) on
/// `clock`. `progress` gets the fraction done after each level and returns `false` to stop.
///
/// # Errors
/// A device failure, a safety trip, a level without excitation, a failed fit, or a stop.
pub fn identify<D: Device, C: Clock>(
    device: &mut D,
    clock: &mut C,
    robot: &RobotConfig,
    plan: &IdentifyPlan,
    mut progress: impl FnMut(f64) -> bool,
) -> Result<Identification, IdentifyError> {
    plan.validate(robot)?;
    let rest_q = robot
        .arm
        .inverse(robot.rest_tip_m, robot.elbow, robot.singularity_margin)
        .map_err(|e| IdentifyError::Plan(format!("rest posture: {e}")))?;
    device.configure(robot)?;
    device.activate()?;
    let result = sweep::sweep(device, clock, robot, plan, rest_q, &mut progress);
    // Leave the robot in its safe state whatever happened.
    let deactivated = device.deactivate();
    let levels = result?;
    deactivated?;
    fit_all(levels, plan)
}

fn fit_all(levels: Vec<LevelResult>, plan: &IdentifyPlan) -> Result<Identification, IdentifyError> {
    let mut pressure_map = [PressureMapCoeffs { a: 0.0, b: 0.0, c: 0.0 }; 3];
    let mut stiffness_range = [StiffnessRange { min_nm_per_rad: 0.0, max_nm_per_rad: 0.0 }; 3];
    let mut fit_rms_pa = [0.0; 3];
    for j in 0..3 {
        let points: Vec<(f64, f64)> = levels.iter().map(|l| (l.pair_stiffness[j], l.mean_pa[j])).collect();
        let lo = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let hi = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        if lo.is_nan() || lo <= 0.0 {
            return Err(IdentifyError::Fit {
                pair: j + 1,
                reason: format!("a measured stiffness is not positive ({lo:.4} N·m/rad)"),
            });
        }
        let (coeffs, rms) = fit_pressure_map(j, &points, (lo, hi))?;
        pressure_map[j] = coeffs;
        fit_rms_pa[j] = rms;
        stiffness_range[j] = StiffnessRange {
            min_nm_per_rad: stiffness_at(&coeffs, plan.min_mean_pa),
            max_nm_per_rad: stiffness_at(&coeffs, plan.max_mean_pa),
        };
        if !(stiffness_range[j].min_nm_per_rad > 0.0 && stiffness_range[j].max_nm_per_rad.is_finite()) {
            return Err(IdentifyError::Fit {
                pair: j + 1,
                reason: format!(
                    "the fitted map gives no positive stiffness at {:.0} kPa (c = {:.0} Pa)",
                    plan.min_mean_pa / 1000.0,
                    coeffs.c
                ),
            });
        }
    }
    Ok(Identification { levels, pressure_map, stiffness_range, fit_rms_pa })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Protocol, RobotConfig};
    use crate::device::SimDevice;
    use crate::runtime::SimClock;
    use crate::sim::Simulator;
    use crate::sim::probe::ProbeConfig;

    #[test]
    fn quadratic_fit_recovers_known_coefficients() {
        let c = PressureMapCoeffs { a: 120.0, b: 30_000.0, c: 2_000.0 };
        let pts: Vec<(f64, f64)> = (1..8).map(|i| f64::from(i) * 2.0).map(|k| (k, mean_pressure(&c, k))).collect();
        let (f, rms) = fit_pressure_map(0, &pts, (2.0, 14.0)).expect("fit");
        assert!((f.a - 120.0).abs() < 1e-6 && (f.b - 30_000.0).abs() < 1e-4 && (f.c - 2_000.0).abs() < 1e-3);
        assert!(rms < 1e-6);
        // And the inverse: at k = 10, P = 12000 + 300000 + 2000 = 314 000 Pa.
        assert!((stiffness_at(&f, 314_000.0) - 10.0).abs() < 1e-9);
        let linear = PressureMapCoeffs { a: 0.0, b: 37_580.0, c: 0.0 };
        assert!((stiffness_at(&linear, 37_580.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_falling_map_is_refused() {
        let pts = [(1.0, 300_000.0), (2.0, 200_000.0), (3.0, 100_000.0)];
        let e = fit_pressure_map(1, &pts, (1.0, 3.0)).expect_err("falling");
        assert!(e.to_string().contains("pair 2") && e.to_string().contains("does not rise"), "{e}");
    }

    fn sim_device(robot: &RobotConfig, probe: bool) -> SimDevice {
        let patient = crate::config::PatientConfig::builtin("none").expect("none");
        let mut sim = Simulator::new(robot, patient, Protocol::seed000().trajectory, 1).expect("sim");
        if probe {
            sim.attach_probe(ProbeConfig::around(robot.rest_tip_m));
        }
        SimDevice::new(sim, robot, Vec::new())
    }

    #[test]
    fn identifies_the_simulated_muscles() {
        let robot = RobotConfig::simulator_default();
        let plan = IdentifyPlan::for_robot(&robot);
        let mut dev = sim_device(&robot, true);
        let id = identify(&mut dev, &mut SimClock::default(), &robot, &plan, |_| true).expect("identify");
        assert_eq!(id.levels.len(), 18);
        // Over the pressure range, the identified stiffness agrees with the analytic one
        // within 2 % of the pair's largest stiffness (the probe's force is small at low
        // pressure: 0.1 N·m/rad over 10 mm is a torque of about 3 mN·m).
        assert_close_to_analytic(&id, &plan, 0.02);
        assert!(id.levels.iter().all(|l| l.asymmetry < 0.05), "{:?}", id.levels);
        // The arm went back to its safe state.
        assert_eq!(dev.state(), crate::device::LifecycleState::Inactive);
    }

    #[test]
    fn without_a_probe_the_handle_never_moves_and_identify_says_so() {
        let robot = RobotConfig::simulator_default();
        let plan = IdentifyPlan { levels: 3, level_secs: 0.6, ..IdentifyPlan::for_robot(&robot) };
        let mut dev = sim_device(&robot, false);
        let e = identify(&mut dev, &mut SimClock::default(), &robot, &plan, |_| true).expect_err("no probe");
        assert!(matches!(e, IdentifyError::NotExcited { pair: 1, .. }), "{e}");
        assert!(e.to_string().contains("--patient probe"), "{e}");
    }

    /// The simulator's Tondu–Lopez muscles at rest: k = β P+ with β worked out in the shipped
    /// config's comment, i.e. b = 1/β = 37 580 Pa per N·m/rad for the 40 mm pulleys and 150 320
    /// for the 20 mm one; a = c = 0. The identified map's stiffness over the pressure range is
    /// within `tolerance` of each pair's largest stiffness.
    fn assert_close_to_analytic(id: &Identification, plan: &IdentifyPlan, tolerance: f64) {
        for (j, b) in [37_580.0, 150_320.0, 37_580.0].into_iter().enumerate() {
            let m = id.pressure_map[j];
            let k_max = plan.max_mean_pa / b;
            for i in 0..=10 {
                let p = plan.min_mean_pa + (plan.max_mean_pa - plan.min_mean_pa) * f64::from(i) / 10.0;
                let err = (stiffness_at(&m, p) - p / b).abs() / k_max;
                assert!(err < tolerance, "pair {} at {p} Pa: {m:?} vs b = {b}: {err}", j + 1);
            }
        }
    }

    #[test]
    fn a_level_too_short_for_the_probe_runs_on_until_the_handle_was_held_at_enough_points() {
        let robot = RobotConfig::simulator_default();
        // 0.6 s a level, 0.3 s of it settling: the probe (0.25 s a point) holds the handle at one
        // or two points of its circle, a spread along one direction only.
        let short = IdentifyPlan { levels: 3, level_secs: 0.6, max_extra_secs: 0.0, ..IdentifyPlan::for_robot(&robot) };
        let e = identify(&mut sim_device(&robot, true), &mut SimClock::default(), &robot, &short, |_| true);
        assert!(matches!(e, Err(IdentifyError::NotExcited { pair: 1, .. })), "{e:?}");
        // Allowed to run on, each level takes the extra time it needs (at most one probe
        // cycle of 2 s more) and the fit is close (three levels: eq. 9 goes through each
        // level's point, so no averaging over levels).
        let patient = IdentifyPlan { max_extra_secs: 10.0, ..short };
        let mut clock = SimClock::default();
        let id = identify(&mut sim_device(&robot, true), &mut clock, &robot, &patient, |_| true).expect("identify");
        assert!(clock.now_secs() > 9.0 * 0.6 + 1.0 && clock.now_secs() < 9.0 * 2.6, "{}", clock.now_secs());
        assert!(id.levels.iter().all(|l| l.excitation_m >= patient.min_excitation_m), "{:?}", id.levels);
        assert_close_to_analytic(&id, &patient, 0.05);
    }

    /// A machine as loaded as CI's: the loop gets the processor only 2 ms out of every 10 (the
    /// rest is other processes' time slices) and has a 60 ms stall every half second.
    struct LoadedClock {
        now_secs: f64,
    }

    impl Clock for LoadedClock {
        fn now_secs(&self) -> f64 {
            self.now_secs
        }
        fn sleep_until(&mut self, deadline_secs: f64, _spin_secs: f64) {
            let mut t = self.now_secs.max(deadline_secs);
            let stall = t % 0.5;
            if stall < 0.06 {
                t += 0.06 - stall;
            }
            let slice = t % 0.010;
            if slice > 0.002 {
                t += 0.010 - slice;
            }
            self.now_secs = t;
        }
    }

    #[test]
    fn a_loaded_machine_misses_ticks_but_not_the_identification() {
        // Four ticks in five are skipped while the simulated arm moves on. The tip and speed
        // filters and the still window run on the frames' own time stamps: counted in ticks
        // (as they first were), a 30 Hz filter became a 6 Hz one and the arm looked in motion
        // through most of each of the probe's holds — the CI failure.
        let robot = RobotConfig::simulator_default();
        let plan = IdentifyPlan::for_robot(&robot);
        let mut dev = sim_device(&robot, true);
        let mut clock = LoadedClock { now_secs: 0.0 };
        let id = identify(&mut dev, &mut clock, &robot, &plan, |_| true).expect("identify");
        assert_close_to_analytic(&id, &plan, 0.02);
        // It needed no extra time: the probe's cycle fits in each level.
        assert!(clock.now_secs() < plan.duration_secs() + 0.1, "{}", clock.now_secs());
    }

    #[test]
    fn a_bad_plan_is_named() {
        let robot = RobotConfig::simulator_default();
        let plan = IdentifyPlan { levels: 2, ..IdentifyPlan::for_robot(&robot) };
        let e = identify(&mut sim_device(&robot, true), &mut SimClock::default(), &robot, &plan, |_| true);
        assert!(matches!(e, Err(IdentifyError::Plan(ref s)) if s.contains("3 pressure levels")), "{e:?}");
    }
}
