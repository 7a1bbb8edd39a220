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

mod sweep;

use crate::config::{PressureMapCoeffs, RobotConfig};
use crate::control::pressure::mean_pressure;
use crate::device::{Device, DeviceError};
use crate::model::math::{Mat2, Mat2Ext, Vec2, solve3};
use crate::model::stiffness::StiffnessRange;
use crate::runtime::Clock;
use crate::runtime::safety::Trip;
use nalgebra::{Matrix3, Matrix3x2, Vector3};

/// What an identification run does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdentifyPlan {
    /// Mean-pressure levels per pair (at least 3).
    pub levels: usize,
    /// Lowest mean pressure, Pa: keeps the muscles in tension.
    pub min_mean_pa: f64,
    /// Highest mean pressure, Pa: leaves room for the feedback pressure difference.
    pub max_mean_pa: f64,
    /// Mean pressure of the pairs not being swept, Pa.
    pub base_mean_pa: f64,
    /// Time at each level, s.
    pub level_secs: f64,
    /// Extra time a level may run when, after `level_secs`, the handle has not yet been held
    /// still at enough points (a slow hand, or a loaded machine missing ticks), s.
    pub max_extra_secs: f64,
    /// Time after a pressure change before samples count, s.
    pub settle_secs: f64,
    /// A sample counts when the tip moves slower than this, m/s.
    pub still_speed_m_per_s: f64,
    /// Smallest spread of the still tip positions in any direction (standard deviation), m.
    pub min_excitation_m: f64,
}

impl IdentifyPlan {
    /// The default plan for `robot`: 6 levels from 30 kPa to `P_max − 60 kPa`, others at
    /// 100 kPa, 2.5 s a level (the simulator's probe visits its 8 points in 2 s).
    #[must_use]
    pub fn for_robot(robot: &RobotConfig) -> Self {
        Self {
            levels: 6,
            min_mean_pa: 30_000.0,
            max_mean_pa: robot.muscles.max_pressure_pa - 60_000.0,
            base_mean_pa: 100_000.0,
            level_secs: 2.5,
            max_extra_secs: 10.0,
            settle_secs: 0.3,
            still_speed_m_per_s: 0.0005,
            min_excitation_m: 0.002,
        }
    }

    /// Total run time when every level is excited in time, s.
    #[must_use]
    pub fn duration_secs(&self) -> f64 {
        3.0 * self.levels as f64 * self.level_secs
    }

    /// The mean pressure of level `l`, Pa.
    #[must_use]
    pub fn level_pa(&self, l: usize) -> f64 {
        let span = self.levels.saturating_sub(1).max(1) as f64;
        self.min_mean_pa + (self.max_mean_pa - self.min_mean_pa) * l as f64 / span
    }

    /// Checks the plan against the robot.
    ///
    /// # Errors
    /// [`IdentifyError::Plan`] naming the bad value.
    pub fn validate(&self, robot: &RobotConfig) -> Result<(), IdentifyError> {
        let bad = |what: &str| Err(IdentifyError::Plan(what.to_string()));
        let p_max = robot.muscles.max_pressure_pa;
        if self.levels < 3 {
            return bad("at least 3 pressure levels are needed to fit a, b and c");
        }
        if !(self.min_mean_pa > 0.0 && self.min_mean_pa < self.max_mean_pa && self.max_mean_pa <= p_max) {
            return bad("the mean-pressure range must satisfy 0 < min < max ≤ the muscles' maximum pressure");
        }
        if !(self.base_mean_pa > 0.0 && self.base_mean_pa <= p_max) {
            return bad("the base mean pressure must lie in (0, maximum pressure]");
        }
        if !(self.settle_secs >= 0.0 && self.level_secs > self.settle_secs && self.level_secs.is_finite()) {
            return bad("the time per level must be finite and longer than the settling time");
        }
        if !(self.max_extra_secs >= 0.0 && self.max_extra_secs.is_finite()) {
            return bad("the extra time per level must be finite and not negative");
        }
        if !(self.still_speed_m_per_s > 0.0 && self.min_excitation_m > 0.0) {
            return bad("the stillness and excitation thresholds must be positive");
        }
        Ok(())
    }
}

/// The measurement at one level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelResult {
    /// The pair being swept (0, 1, 2 for pairs 1, 2, 3).
    pub pair: usize,
    /// Measured mean pressure of each pair over the still samples, Pa.
    pub mean_pa: [f64; 3],
    /// Fitted joint stiffness (symmetrised), N·m/rad.
    pub joint_stiffness: Mat2,
    /// Pair stiffnesses `k1, k2, k3` from it, N·m/rad.
    pub pair_stiffness: [f64; 3],
    /// Still samples used.
    pub samples: usize,
    /// Spread of the still tip positions along their weakest direction, m.
    pub excitation_m: f64,
    /// Relative asymmetry of the raw fit, `|K12 − K21| / ‖K‖`: a large one means the handle
    /// force was not balanced by the muscles alone (friction, motion).
    pub asymmetry: f64,
}

/// The result of an identification.
#[derive(Clone, Debug, PartialEq)]
pub struct Identification {
    /// Every level's measurement, in run order.
    pub levels: Vec<LevelResult>,
    /// Eq. 9 per pair.
    pub pressure_map: [PressureMapCoeffs; 3],
    /// The pair stiffness range over the mean-pressure range.
    pub stiffness_range: [StiffnessRange; 3],
    /// RMS of each pair's eq. 9 fit, Pa.
    pub fit_rms_pa: [f64; 3],
}

/// What ended an identification early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// The plan is not usable.
    #[error("identification plan: {0}")]
    Plan(String),
    /// The device failed.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The safety supervisor tripped.
    #[error("safety trip during identification: {}", .0.detail())]
    Trip(Trip),
    /// The handle was not displaced enough at a level.
    #[error(
        "pair {pair} at {mean_kpa:.0} kPa: the handle was held still at too few or too close points \
         ({samples} still samples, spread {spread_mm:.2} mm; need {need_mm:.1} mm in every direction). \
         Displace the handle by about 10 mm around the rest point and hold each point still \
         (the emulator does it with --patient probe)"
    )]
    NotExcited {
        /// Pair (1-based).
        pair: usize,
        /// Level mean pressure, kPa.
        mean_kpa: f64,
        /// Still samples seen.
        samples: usize,
        /// Their spread, mm.
        spread_mm: f64,
        /// Spread needed, mm.
        need_mm: f64,
    },
    /// A fit failed.
    #[error("pair {pair}: {reason}")]
    Fit {
        /// Pair (1-based).
        pair: usize,
        /// Why.
        reason: String,
    },
    /// The caller asked to stop.
    #[error("identification interrupted")]
    Interrupted,
}

/// Running sums of one level.
#[derive(Clone, Copy, Debug, Default)]
struct LevelSums {
    n: usize,
    /// Σ z zᵀ with z = (Δq1, Δq2, 1).
    zz: Matrix3<f64>,
    /// Σ z τᵀ: column 0 is Σ z τ1, column 1 is Σ z τ2.
    zt: Matrix3x2<f64>,
    /// Σ x, Σ x xᵀ of the tip (relative to rest), for the excitation.
    x: Vec2,
    xx: Mat2,
    mean_pa: [f64; 3],
}

impl LevelSums {
    fn add(&mut self, dq: Vec2, tau: Vec2, dx: Vec2, pressures_pa: &[f64; 6]) {
        let z = Vector3::new(dq.x, dq.y, 1.0);
        self.zz += z * z.transpose();
        self.zt += z * tau.transpose();
        self.x += dx;
        self.xx += dx * dx.transpose();
        for p in 0..3 {
            self.mean_pa[p] += 0.5 * (pressures_pa[2 * p] + pressures_pa[2 * p + 1]);
        }
        self.n += 1;
    }

    /// Smallest standard deviation of the tip positions over all directions, m.
    fn excitation_m(&self) -> f64 {
        if self.n < 2 {
            return 0.0;
        }
        let n = self.n as f64;
        let m = self.x * (1.0 / n);
        let cov = self.xx / n - m * m.transpose();
        cov.symmetric_eigenvalues().min().max(0.0).sqrt()
    }

    /// Whether the still samples so far determine the stiffness.
    fn excited(&self, plan: &IdentifyPlan) -> bool {
        self.n >= MIN_STILL_SAMPLES && self.excitation_m() >= plan.min_excitation_m
    }

    fn finish(&self, pair: usize, level_pa: f64, plan: &IdentifyPlan) -> Result<LevelResult, IdentifyError> {
        let excitation_m = self.excitation_m();
        if !self.excited(plan) {
            return Err(IdentifyError::NotExcited {
                pair: pair + 1,
                mean_kpa: level_pa / 1000.0,
                samples: self.n,
                spread_mm: excitation_m * 1000.0,
                need_mm: plan.min_excitation_m * 1000.0,
            });
        }
        let fit_err = || IdentifyError::Fit { pair: pair + 1, reason: "the stiffness fit is singular".into() };
        // Column j of the solution is (Kj1, Kj2, offset) of τj: the first two rows, transposed.
        let raw = solve3(self.zz, self.zt).ok_or_else(fit_err)?.fixed_rows::<2>(0).transpose();
        let off = 0.5 * (raw.m12 + raw.m21);
        let k = Mat2::symmetric(raw.m11, off, raw.m22);
        let norm = raw.norm();
        let n = self.n as f64;
        Ok(LevelResult {
            pair,
            mean_pa: self.mean_pa.map(|p| p / n),
            joint_stiffness: k,
            pair_stiffness: [k.m11 - off, k.m22 - off, off],
            samples: self.n,
            excitation_m,
            asymmetry: if norm > 0.0 { (raw.m12 - raw.m21).abs() / norm } else { 0.0 },
        })
    }
}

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

/// Fewest still samples a level needs.
const MIN_STILL_SAMPLES: usize = 50;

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
