//! Seed 001's hybrid-mode position/force impedance law (SPEC §3.7), per axis of the robot's
//! plane — the law of the force-training stage (`Stage::ForceTraining`, see `command`).
//!
//! Position mode (seed eq. 8): `M r̈ + D1 (ṙ − ṙ_d) + K (r − r_d) = F_h′`.
//! Force mode (eq. 9): `D2 (ṙ − ṙ_d) = F_d′`.
//! Hybrid (eq. 7): `Γ M r̈ + (Γ D1 + (I − Γ) D2)(ṙ − ṙ_d) + Γ K (r − r_d) = Γ F_h′ + (I − Γ) F_d′`,
//! `Γ = diag(α_x, α_y)`, `α_i = |r_i − r_d,i| / E_max,i` limited to `[α_min, α_max]` with
//! `0 < α_min < α_max < 1` (eq. 10–12): a large error gives position priority, a small one force
//! priority. `F_h′` is the patient's force of the previous tick.
//!
//! The modified force reference, eq. 3–6, is garbled in print — `F_dh′ = F_h′ − F_dh` (4),
//! `F_dn′ = F_d − F_dn` (5), `F_dn′ = (F_d·F_h′/|F_h′|²) F_d` (6) names two different things
//! `F_dn′` and projects onto the wrong vector. The reading used (SPEC §3.7): split `F_d` into its part
//! along the patient's last force, `F_d∥ = (F_d·F_h′/|F_h′|²) F_h′` (zero when `|F_h′|` is below a
//! threshold), and the rest `F_d⊥ = F_d − F_d∥`; then `F_d′ = (F_h′ − F_d∥) + F_d⊥`.
//!
//! How it drives the pneumatic arm: as an admittance. Eq. 7 is solved for `r̈` on each axis and
//! integrated into a commanded position `r` (with its velocity), which the arm's stiffness
//! controller tracks like any other command value: a pneumatic-muscle arm cannot be torque
//! controlled fast and cleanly enough to render eq. 7 as an impedance (the valves lag by tens of
//! ms), but it follows a position command with the stiffness it is given. Dividing eq. 7 by
//! `α_i M` is why `α_min > 0`.

use crate::config::HybridParams;
use crate::model::math::Vec2;

/// What the hybrid law computed in one tick, for the display and the recording.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridTerms {
    /// `Γ = diag(α_x, α_y)`.
    pub alpha: Vec2,
    /// The modified force reference `F_d′`, N.
    pub force_reference_n: Vec2,
    /// The desired force `F_d`, N.
    pub desired_force_n: Vec2,
}

/// `α_i = |error_i| / E_max,i` limited to `[alpha_min, alpha_max]` (eq. 10, 12); a non-finite
/// error is position priority (`alpha_max`).
#[must_use]
pub fn alpha(error_m: Vec2, p: &HybridParams) -> Vec2 {
    let one = |e: f64, e_max: f64| {
        let a = e.abs() / e_max;
        if a.is_nan() { p.alpha_max } else { a.clamp(p.alpha_min, p.alpha_max) }
    };
    Vec2::new(one(error_m.x, p.e_max_m.x), one(error_m.y, p.e_max_m.y))
}

/// The modified force reference `F_d′ = (F_h′ − F_d∥) + F_d⊥` (the reading in the module doc).
#[must_use]
pub fn modified_force_reference(desired_n: Vec2, patient_prev_n: Vec2, threshold_n: f64) -> Vec2 {
    let h2 = patient_prev_n.norm_squared();
    let parallel =
        if h2.sqrt() > threshold_n { patient_prev_n * (desired_n.dot(&patient_prev_n) / h2) } else { Vec2::zeros() };
    let across = desired_n - parallel;
    (patient_prev_n - parallel) + across
}

/// The longest step the hybrid law is integrated over at once, s (two periods at 1 kHz).
pub const MAX_SUBSTEP_SECS: f64 = 0.002;
/// The most substeps of one tick (5 s of them; the control loop's ticks cover at most the link
/// timeout).
pub const MAX_SUBSTEPS: f64 = 2500.0;

/// How a tick of `dt_secs` is integrated: `(n, h)`, `n` substeps of `h` each (one step of
/// `dt_secs` when it is no longer than [`MAX_SUBSTEP_SECS`], or not a finite time).
#[must_use]
pub fn substeps(dt_secs: f64) -> (f64, f64) {
    let n = (dt_secs / MAX_SUBSTEP_SECS).ceil().min(MAX_SUBSTEPS);
    if dt_secs > MAX_SUBSTEP_SECS && n.is_finite() { (n, dt_secs / n) } else { (1.0, dt_secs) }
}

/// The commanded position and velocity the hybrid law integrates (an admittance).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridAdmittance {
    /// Commanded position r, m.
    pub position_m: Vec2,
    /// Its velocity ṙ, m/s.
    pub velocity_m_per_s: Vec2,
}

impl HybridAdmittance {
    /// Starting at `position_m`, at rest.
    #[must_use]
    pub fn at(position_m: Vec2) -> Self {
        Self { position_m, velocity_m_per_s: Vec2::zeros() }
    }

    /// The acceleration eq. 7 gives on each axis for the tick's inputs `i`.
    #[must_use]
    pub fn acceleration(&self, p: &HybridParams, i: &HybridInput) -> Vec2 {
        let axis = |a: f64, r: f64, v: f64, rd: f64, vd: f64, fh: f64, fd: f64| {
            let damping = a * p.d1_ns_per_m + (1.0 - a) * p.d2_ns_per_m;
            (a * fh + (1.0 - a) * fd - damping * (v - vd) - a * p.k_n_per_m * (r - rd)) / (a * p.mass_kg)
        };
        let (r, v, rd, vd) = (self.position_m, self.velocity_m_per_s, i.desired_m, i.desired_m_per_s);
        let (a, fh, fd) = (i.alpha, i.patient_prev_n, i.reference_n);
        Vec2::new(axis(a.x, r.x, v.x, rd.x, vd.x, fh.x, fd.x), axis(a.y, r.y, v.y, rd.y, vd.y, fh.y, fd.y))
    }

    /// One tick of `dt_secs` (semi-implicit Euler: the velocity first, then the position with
    /// the new velocity), the velocity relative to the path limited to `speed_limit_m_per_s`;
    /// returns the new commanded position.
    ///
    /// A tick longer than [`MAX_SUBSTEP_SECS`] (the first after a stall) is integrated in
    /// equal substeps no longer than that, the path's point moving with its velocity to reach
    /// `i.desired_m` at the end (at most [`MAX_SUBSTEPS`] of them). At `α_min` the law's
    /// velocity relaxes at `D2 / (α M)` = 20 /s with the seed's numbers: one Euler step longer
    /// than 50 ms overshoots, one longer than 100 ms diverges.
    pub fn step(&mut self, p: &HybridParams, i: &HybridInput, dt_secs: f64) -> Vec2 {
        let (n, h) = substeps(dt_secs);
        if n > 1.0 {
            let mut k = n - 1.0;
            while k >= 0.0 {
                let sub = HybridInput { desired_m: i.desired_m - i.desired_m_per_s * (k * h), ..*i };
                self.euler_step(p, &sub, h);
                k -= 1.0;
            }
            return self.position_m;
        }
        self.euler_step(p, i, dt_secs)
    }

    /// One semi-implicit Euler step of `dt_secs`.
    fn euler_step(&mut self, p: &HybridParams, i: &HybridInput, dt_secs: f64) -> Vec2 {
        let v = self.velocity_m_per_s + self.acceleration(p, i) * dt_secs;
        let relative = v - i.desired_m_per_s;
        let n = relative.norm();
        self.velocity_m_per_s = if n > p.speed_limit_m_per_s {
            i.desired_m_per_s + relative * (p.speed_limit_m_per_s / n)
        } else if n.is_finite() {
            v
        } else {
            i.desired_m_per_s
        };
        self.position_m += self.velocity_m_per_s * dt_secs;
        self.position_m
    }
}

/// What one tick of the hybrid law takes besides its state and parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridInput {
    /// The weights `Γ = diag(α_x, α_y)` ([`alpha`]).
    pub alpha: Vec2,
    /// The desired position `r_d`, m.
    pub desired_m: Vec2,
    /// The desired velocity `ṙ_d`, m/s.
    pub desired_m_per_s: Vec2,
    /// The patient's force of the previous tick `F_h′`, N.
    pub patient_prev_n: Vec2,
    /// The modified force reference `F_d′` ([`modified_force_reference`]), N.
    pub reference_n: Vec2,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seed 001's numbers read as SI (M = D1 = D2 = 10, K = 100): the worked values below.
    const P: HybridParams = HybridParams {
        mass_kg: 10.0,
        d1_ns_per_m: 10.0,
        d2_ns_per_m: 10.0,
        k_n_per_m: 100.0,
        ..HybridParams::seed001()
    };

    fn near(a: Vec2, b: Vec2, tol: f64) -> bool {
        (a - b).norm() <= tol
    }

    #[test]
    fn alpha_is_the_error_over_its_allowance_limited_at_both_ends() {
        // 50 mm of 100 mm: 0.5; none: α_min; 300 mm: α_max; per axis, sign ignored.
        assert!(near(alpha(Vec2::new(0.05, -0.02), &P), Vec2::new(0.5, 0.2), 1e-12));
        assert!(near(alpha(Vec2::zeros(), &P), Vec2::new(0.05, 0.05), 1e-12));
        assert!(near(alpha(Vec2::new(-0.3, 0.3), &P), Vec2::new(0.95, 0.95), 1e-12));
        assert!(near(alpha(Vec2::new(f64::NAN, 0.001), &P), Vec2::new(0.95, 0.05), 1e-12));
    }

    #[test]
    fn the_force_reference_along_across_and_without_a_patient_force() {
        // F_d parallel to F_h′ = (10, 0): F_d∥ = F_d = (30, 0), F_d⊥ = 0 → F_d′ = (10 − 30, 0).
        let f = modified_force_reference(Vec2::new(30.0, 0.0), Vec2::new(10.0, 0.0), 0.5);
        assert!(near(f, Vec2::new(-20.0, 0.0), 1e-12), "{f}");
        // Perpendicular: F_d∥ = 0 → F_d′ = F_h′ + F_d = (10, 30).
        let f = modified_force_reference(Vec2::new(0.0, 30.0), Vec2::new(10.0, 0.0), 0.5);
        assert!(near(f, Vec2::new(10.0, 30.0), 1e-12), "{f}");
        // At 45°: F_d = (30, 30) on F_h′ = (0, 20): F_d∥ = (0, 30), F_d⊥ = (30, 0) →
        // F_d′ = (0, 20 − 30) + (30, 0) = (30, −10).
        let f = modified_force_reference(Vec2::new(30.0, 30.0), Vec2::new(0.0, 20.0), 0.5);
        assert!(near(f, Vec2::new(30.0, -10.0), 1e-12), "{f}");
        // A patient force below the threshold has no direction: F_d′ = F_h′ + F_d.
        let f = modified_force_reference(Vec2::new(30.0, 0.0), Vec2::new(0.1, 0.2), 0.5);
        assert!(near(f, Vec2::new(30.1, 0.2), 1e-12), "{f}");
        assert!(near(modified_force_reference(Vec2::new(3.0, 4.0), Vec2::zeros(), 0.5), Vec2::new(3.0, 4.0), 1e-12));
    }

    #[test]
    fn gamma_one_is_position_mode() {
        // α = 1: M r̈ = F_h′ − D1 (ṙ − ṙ_d) − K (r − r_d), worked: r − r_d = (0.1, −0.05),
        // ṙ − ṙ_d = (0.2, 0), F_h′ = (3, 1): r̈ = ((3 − 2 − 10)/10, (1 + 5)/10) = (−0.9, 0.6).
        let s = HybridAdmittance { position_m: Vec2::new(0.1, -0.05), velocity_m_per_s: Vec2::new(0.3, 0.0) };
        let i = HybridInput {
            alpha: Vec2::new(1.0, 1.0),
            desired_m: Vec2::zeros(),
            desired_m_per_s: Vec2::new(0.1, 0.0),
            patient_prev_n: Vec2::new(3.0, 1.0),
            reference_n: Vec2::new(99.0, -99.0),
        };
        let a = s.acceleration(&P, &i);
        assert!(near(a, Vec2::new(-0.9, 0.6), 1e-12), "{a}");
    }

    #[test]
    fn gamma_near_zero_is_force_mode() {
        // α → 0: D2 (ṙ − ṙ_d) → F_d′. With α = 1e-4 the velocity settles within a few ms to
        // ṙ_d + F_d′ / D2 = (0.1, 0) + (2, −1)/10 = (0.3, −0.1), whatever the position error.
        let tiny = HybridParams { alpha_min: 1e-4, speed_limit_m_per_s: 10.0, ..P };
        let mut s = HybridAdmittance::at(Vec2::new(0.2, -0.1));
        let i = HybridInput {
            alpha: Vec2::new(1e-4, 1e-4),
            desired_m: Vec2::zeros(),
            desired_m_per_s: Vec2::new(0.1, 0.0),
            patient_prev_n: Vec2::new(5.0, 5.0),
            reference_n: Vec2::new(2.0, -1.0),
        };
        for _ in 0..200 {
            s.step(&tiny, &i, 1e-5);
        }
        assert!(near(s.velocity_m_per_s, Vec2::new(0.3, -0.1), 2e-3), "{}", s.velocity_m_per_s);
    }

    #[test]
    fn position_mode_pulls_the_command_onto_the_path() {
        // α = α_max, no patient force, a still target 100 mm away: the command closes on it.
        let mut s = HybridAdmittance::at(Vec2::new(0.1, 0.0));
        let i = HybridInput { alpha: Vec2::new(0.95, 0.95), ..HybridInput::default() };
        for _ in 0..5000 {
            s.step(&P, &i, 1e-3);
        }
        assert!(s.position_m.norm() < 0.02, "{}", s.position_m);
    }

    #[test]
    fn a_long_tick_is_integrated_in_substeps_along_the_moving_path() {
        // The seed's SI numbers at α_min: the velocity relaxes at D2/(α M) = 20 /s. A 150 ms
        // tick (a stall) as one Euler step: the relative velocity is multiplied by
        // 1 − 20·0.15 = −2 (it diverges; the speed limit alone holds it). In substeps it is
        // within 0.1 mm of the ticks of 1 ms that the loop would have run meanwhile, the path
        // moving at 0.157 m/s.
        let p = HybridParams::seed001();
        let (dt, vd) = (0.15, Vec2::new(0.0, 0.157));
        let start = HybridAdmittance { position_m: Vec2::new(0.01, 0.0), velocity_m_per_s: Vec2::new(0.05, 0.1) };
        let input_at = |t: f64| HybridInput {
            alpha: Vec2::new(0.05, 0.05),
            desired_m: vd * t,
            desired_m_per_s: vd,
            patient_prev_n: Vec2::new(2.0, -1.0),
            reference_n: Vec2::new(4.0, 3.0),
        };
        let mut fine = start;
        let n = 150_u32;
        for k in 1..=n {
            fine.step(&p, &input_at(dt * f64::from(k) / f64::from(n)), dt / f64::from(n));
        }
        let mut long = start;
        long.step(&p, &input_at(dt), dt);
        assert!(near(long.position_m, fine.position_m, 1e-4), "{} vs {}", long.position_m, fine.position_m);
        assert!(near(long.velocity_m_per_s, fine.velocity_m_per_s, 2e-3), "{}", long.velocity_m_per_s);
        // One Euler step over the whole tick is far off (what a stall's tick did before).
        let mut one = start;
        one.euler_step(&p, &input_at(dt), dt);
        assert!(!near(one.velocity_m_per_s, fine.velocity_m_per_s, 0.05), "{}", one.velocity_m_per_s);
        assert_eq!(substeps(0.001), (1.0, 0.001), "a steady tick is one step");
        assert!(substeps(f64::NAN).0.total_cmp(&1.0).is_eq(), "a time that is not a number: one step");
    }
}
