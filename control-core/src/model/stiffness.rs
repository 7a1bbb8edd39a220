//! Muscle → joint → endpoint stiffness and back (seed 000, eq. 1, 2, 7, 8).
//!
//! Three antagonistic pairs act on the arm: shoulder mono-articular (k1), elbow mono-articular
//! (k2) and bi-articular across both joints (k3), each an angular stiffness in N·m/rad.
//! Joint stiffness `Kj = [[k1 + k3, k3], [k3, k2 + k3]]` (eq. 1), endpoint stiffness
//! `K = J⁻ᵀ Kj J⁻¹` (eq. 2). The closed form printed as eq. 4 has a misprint (its k2 term uses
//! sines where cosines belong); everything here uses the matrix form, and the tests check the
//! corrected closed form against it.

use crate::model::kinematics::{ArmGeometry, JointAngles};
use crate::model::math::{Mat2, Mat2Ext, Vec2, Vec2Ext, solve3};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// Angular stiffness of the three antagonistic muscle pairs, N·m/rad.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleStiffness {
    /// Shoulder mono-articular pair k1.
    pub k1_nm_per_rad: f64,
    /// Elbow mono-articular pair k2.
    pub k2_nm_per_rad: f64,
    /// Bi-articular pair k3.
    pub k3_nm_per_rad: f64,
}

impl MuscleStiffness {
    /// Builds the triple `(k1, k2, k3)`.
    #[must_use]
    pub const fn new(k1: f64, k2: f64, k3: f64) -> Self {
        Self { k1_nm_per_rad: k1, k2_nm_per_rad: k2, k3_nm_per_rad: k3 }
    }

    /// As an array `[k1, k2, k3]`.
    #[must_use]
    pub const fn to_array(self) -> [f64; 3] {
        [self.k1_nm_per_rad, self.k2_nm_per_rad, self.k3_nm_per_rad]
    }

    /// From an array `[k1, k2, k3]`.
    #[must_use]
    pub const fn from_array(k: [f64; 3]) -> Self {
        Self::new(k[0], k[1], k[2])
    }

    /// Joint stiffness of eq. 1, `[[k1 + k3, k3], [k3, k2 + k3]]`, N·m/rad.
    #[must_use]
    pub fn joint_stiffness(self) -> Mat2 {
        let [k1, k2, k3] = self.to_array();
        Mat2::symmetric(k1 + k3, k3, k2 + k3)
    }

    /// Endpoint stiffness `K = J⁻ᵀ Kj J⁻¹` (eq. 2), N/m, or `None` at a singular posture.
    #[must_use]
    pub fn endpoint_stiffness(self, arm: &ArmGeometry, q: JointAngles) -> Option<Mat2> {
        let j_inv = arm.jacobian(q).regular_inverse()?;
        Some(j_inv.transpose() * self.joint_stiffness() * j_inv)
    }

    /// The inverse map of eq. 8: `A = Jᵀ K_cmd J` must have the shape of `Kj`, so
    /// `k3 = A12`, `k1 = A11 − k3`, `k2 = A22 − k3`. Uses the symmetric part of `K_cmd`.
    #[must_use]
    pub fn from_endpoint(k_cmd: Mat2, arm: &ArmGeometry, q: JointAngles) -> Self {
        Self::from_endpoint_with_jacobian(k_cmd, arm.jacobian(q))
    }

    /// [`MuscleStiffness::from_endpoint`] with the Jacobian already at hand.
    #[must_use]
    pub fn from_endpoint_with_jacobian(k_cmd: Mat2, j: Mat2) -> Self {
        let k_sym = Mat2::symmetric(k_cmd.m11, 0.5 * (k_cmd.m12 + k_cmd.m21), k_cmd.m22);
        let a = j.congruence(k_sym);
        let k3 = 0.5 * (a.m12 + a.m21);
        Self::new(a.m11 - k3, a.m22 - k3, k3)
    }
}

/// Range a muscle pair can realise, N·m/rad. Muscles only add stiffness: `min ≥ 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessRange {
    /// Lowest stiffness the pair holds (its minimum co-contraction), N·m/rad.
    pub min_nm_per_rad: f64,
    /// Highest stiffness the pair reaches (its pressure limit), N·m/rad.
    pub max_nm_per_rad: f64,
}

impl StiffnessRange {
    /// True when `k` lies in the range.
    #[must_use]
    pub fn contains(&self, k: f64) -> bool {
        k >= self.min_nm_per_rad && k <= self.max_nm_per_rad
    }
}

/// Principal stiffnesses and direction of an endpoint stiffness matrix: the stiffness ellipse.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffnessEllipse {
    /// Larger principal stiffness, N/m (semi-major axis of the ellipse, drawn proportional).
    pub major_n_per_m: f64,
    /// Smaller principal stiffness, N/m.
    pub minor_n_per_m: f64,
    /// Direction of the major axis from the x axis, rad, in (−π/2, π/2].
    pub major_axis_angle_rad: f64,
}

impl StiffnessEllipse {
    /// Eigen-decomposition (nalgebra's `SymmetricEigen`) of the symmetric part of `k`; all
    /// three numbers are NaN when it does not converge (a `k` that is not finite).
    #[must_use]
    pub fn of(k: Mat2) -> Self {
        let not_a_number = Self { major_n_per_m: f64::NAN, minor_n_per_m: f64::NAN, major_axis_angle_rad: f64::NAN };
        let Some(eig) = ((k + k.transpose()) * 0.5).try_symmetric_eigen(f64::EPSILON, EIGEN_MAX_ITERATIONS) else {
            return not_a_number;
        };
        let (major, minor) = if eig.eigenvalues[1] > eig.eigenvalues[0] { (1, 0) } else { (0, 1) };
        let v = eig.eigenvectors.column(major);
        // An eigenvector's sign is arbitrary: fold its angle into (−π/2, π/2].
        let angle = v[1].atan2(v[0]);
        let major_axis_angle_rad = if angle <= -FRAC_PI_2 {
            angle + PI
        } else if angle > FRAC_PI_2 {
            angle - PI
        } else {
            angle
        };
        Self { major_n_per_m: eig.eigenvalues[major], minor_n_per_m: eig.eigenvalues[minor], major_axis_angle_rad }
    }

    /// `n + 1` points around the ellipse (the last repeats the first), centred on the origin,
    /// its semi-axes `m_per_n_per_m` metres per N/m of principal stiffness; none when the
    /// stiffness is not drawable (not finite, negative, or zero in every direction — vented). A
    /// stiffness of zero in one direction (resistive: none along the path) is a line.
    #[must_use]
    pub fn outline(&self, m_per_n_per_m: f64, n: usize) -> Vec<Vec2> {
        if !(self.minor_n_per_m >= 0.0 && self.major_n_per_m > 0.0 && self.major_n_per_m.is_finite()) || n == 0 {
            return Vec::new();
        }
        let major = Vec2::from_angle(self.major_axis_angle_rad);
        let minor = major.perp_ccw();
        let (a, b) = (self.major_n_per_m * m_per_n_per_m, self.minor_n_per_m * m_per_n_per_m);
        (0..=n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                major * (a * t.cos()) + minor * (b * t.sin())
            })
            .collect()
    }
}

/// Iterations allowed to the symmetric eigen-solver (a 2×2 converges in one or two).
const EIGEN_MAX_ITERATIONS: usize = 64;

/// Feasibility of a commanded endpoint stiffness for the robot's muscle ranges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feasibility {
    /// The exact muscle stiffness the command needs (eq. 8).
    pub required: MuscleStiffness,
    /// Per pair: does the required value lie in the pair's range?
    pub pair_feasible: [bool; 3],
    /// When infeasible: the feasible muscle stiffness whose endpoint stiffness is nearest.
    pub nearest: Option<NearestFeasible>,
}

impl Feasibility {
    /// True when all three pairs can realise the command.
    #[must_use]
    pub fn feasible(&self) -> bool {
        self.pair_feasible.iter().all(|&f| f)
    }
}

/// The nearest feasible ellipse: the muscle stiffness within the pair ranges whose endpoint
/// stiffness is closest to the command in the Frobenius norm `‖K − K_cmd‖_F` (N/m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NearestFeasible {
    /// Muscle stiffness realising it.
    pub muscle: MuscleStiffness,
    /// Its endpoint stiffness, N/m.
    pub endpoint_n_per_m: Mat2,
    /// `‖K − K_cmd‖_F`, N/m.
    pub distance_n_per_m: f64,
}

/// Checks whether `k_cmd` can be realised with pair ranges `ranges` at posture `q`, and if not,
/// finds the nearest feasible endpoint stiffness. Returns `None` at a singular posture.
#[must_use]
pub fn feasibility(
    k_cmd: Mat2,
    arm: &ArmGeometry,
    q: JointAngles,
    ranges: &[StiffnessRange; 3],
) -> Option<Feasibility> {
    let j_inv = arm.jacobian(q).regular_inverse()?;
    let required = MuscleStiffness::from_endpoint(k_cmd, arm, q);
    let req = required.to_array();
    let pair_feasible = [ranges[0].contains(req[0]), ranges[1].contains(req[1]), ranges[2].contains(req[2])];
    let nearest = if pair_feasible.iter().all(|&f| f) { None } else { Some(nearest_feasible(k_cmd, j_inv, ranges)) };
    Some(Feasibility { required, pair_feasible, nearest })
}

/// Symmetric matrix as a vector whose Euclidean norm is the Frobenius norm.
fn sym_vec(m: Mat2) -> Vector3<f64> {
    Vector3::new(m.m11, std::f64::consts::SQRT_2 * 0.5 * (m.m12 + m.m21), m.m22)
}

/// Box-constrained least squares over (k1, k2, k3): the endpoint stiffness is linear in k,
/// `K(k) = Σ kᵢ Mᵢ`, so the problem is a convex QP in three variables. Its optimum satisfies the
/// KKT conditions for one of the 27 patterns of (lower, upper, free) per variable; each pattern
/// is solved exactly and the best admissible candidate is the global optimum.
fn nearest_feasible(k_cmd: Mat2, j_inv: Mat2, ranges: &[StiffnessRange; 3]) -> NearestFeasible {
    // Column i is Mᵢ as a vector, so `basis * k` is K(k).
    let basis = Matrix3::from_columns(
        &[Mat2::diag(1.0, 0.0), Mat2::diag(0.0, 1.0), Mat2::symmetric(1.0, 1.0, 1.0)]
            .map(|kj| sym_vec(j_inv.transpose() * kj * j_inv)),
    );
    let target = sym_vec(k_cmd);
    let residual = |k: &Vector3<f64>| -> f64 { (target - basis * k).norm() };
    let mut best: Option<(Vector3<f64>, f64)> = None;
    for pattern in 0..27_u32 {
        let modes = [pattern % 3, (pattern / 3) % 3, pattern / 9];
        let mut k = Vector3::zeros();
        let mut free = [false; 3];
        for i in 0..3 {
            match modes[i] {
                0 => k[i] = ranges[i].min_nm_per_rad,
                1 => k[i] = ranges[i].max_nm_per_rad,
                _ => free[i] = true,
            }
        }
        if !solve_free(&basis, &target, &mut k, free) {
            continue;
        }
        if !(0..3).all(|i| k[i] >= ranges[i].min_nm_per_rad - 1e-9 && k[i] <= ranges[i].max_nm_per_rad + 1e-9) {
            continue;
        }
        let r = residual(&k);
        if best.is_none_or(|(_, b)| r < b) {
            best = Some((k, r));
        }
    }
    // Pattern "all at lower bound" always solves, so `best` is set; fall back to it regardless.
    let (k, distance) = best.unwrap_or_else(|| {
        let k = Vector3::from(ranges.map(|r| r.min_nm_per_rad));
        (k, residual(&k))
    });
    let muscle = MuscleStiffness::from_array(k.into());
    let endpoint = j_inv.transpose() * muscle.joint_stiffness() * j_inv;
    NearestFeasible { muscle, endpoint_n_per_m: endpoint, distance_n_per_m: distance }
}

/// Solves the normal equations for the free variables with the others fixed. Returns false
/// when the reduced system is singular.
fn solve_free(basis: &Matrix3<f64>, target: &Vector3<f64>, k: &mut Vector3<f64>, free: [bool; 3]) -> bool {
    if !free.contains(&true) {
        return true;
    }
    // Right-hand side: target minus the fixed variables' contribution.
    let fixed = Vector3::from_fn(|i, _| if free[i] { 0.0 } else { k[i] });
    let atb = basis.tr_mul(&(target - basis * fixed));
    let ata = basis.tr_mul(basis);
    // A fixed variable gets the identity's row and column and a zero right-hand side, so the
    // 3×3 solve is the reduced system of the free ones.
    let m = Matrix3::from_fn(|i, j| {
        if free[i] && free[j] {
            ata[(i, j)]
        } else if i == j {
            1.0
        } else {
            0.0
        }
    });
    let rhs = Vector3::from_fn(|i, _| if free[i] { atb[i] } else { 0.0 });
    let Some(sol) = solve3(m, rhs) else {
        return false;
    };
    for i in (0..3).filter(|&i| free[i]) {
        k[i] = sol[i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The corrected closed form of eq. 4–6, written out independently of the matrix code.
    fn closed_form(k: MuscleStiffness, arm: &ArmGeometry, q: JointAngles) -> [f64; 3] {
        let (l1, l2) = (arm.l1_m, arm.l2_m);
        let (s1, c1) = q.theta1_rad.sin_cos();
        let (s3, c3) = (q.theta1_rad + q.theta2_rad).sin_cos();
        let [k1, k2, k3] = k.to_array();
        let det = l1 * l2 * q.theta2_rad.sin();
        let k11 = k1 * (l2 * c3).powi(2) + k2 * (l1 * c1 + l2 * c3).powi(2) + k3 * (l1 * c1).powi(2);
        let k12 = k1 * l2 * l2 * s3 * c3 + k2 * (l1 * c1 + l2 * c3) * (l1 * s1 + l2 * s3) + k3 * l1 * l1 * s1 * c1;
        let k22 = k1 * (l2 * s3).powi(2) + k2 * (l1 * s1 + l2 * s3).powi(2) + k3 * (l1 * s1).powi(2);
        [k11 / det.powi(2), k12 / det.powi(2), k22 / det.powi(2)]
    }

    #[test]
    fn endpoint_stiffness_worked_by_hand() {
        // l1 = 1, l2 = 2, θ1 = 0, θ2 = π/2, (k1, k2, k3) = (1, 2, 3):
        // J = [[−2, −2], [1, 0]], det J = 2, J⁻¹ = [[0, 1], [−½, −1]], Kj = [[4, 3], [3, 5]],
        // K = J⁻ᵀ Kj J⁻¹ = [[1.25, 1], [1, 3]] (multiplied out by hand).
        let arm = ArmGeometry { l1_m: 1.0, l2_m: 2.0 };
        let q = JointAngles::new(0.0, std::f64::consts::FRAC_PI_2);
        let k = MuscleStiffness::new(1.0, 2.0, 3.0).endpoint_stiffness(&arm, q).expect("regular");
        for (got, want) in [(k.m11, 1.25), (k.m12, 1.0), (k.m21, 1.0), (k.m22, 3.0)] {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn printed_eq4_is_wrong_and_the_corrected_one_matches() {
        // Same case: the printed k11 uses k2 (l1 sin θ1 + l2 sin θ3)² = 2·4 = 8 instead of
        // k2 (l1 cos θ1 + l2 cos θ3)² = 2·1 = 2, giving 11/4 = 2.75 rather than 5/4.
        let arm = ArmGeometry { l1_m: 1.0, l2_m: 2.0 };
        let q = JointAngles::new(0.0, std::f64::consts::FRAC_PI_2);
        let k = MuscleStiffness::new(1.0, 2.0, 3.0).endpoint_stiffness(&arm, q).expect("regular");
        assert!((k.m11 - 2.75).abs() > 1.0);
        let arm = ArmGeometry { l1_m: 0.3, l2_m: 0.28 };
        let q = JointAngles::new(0.35, 1.4);
        let m = MuscleStiffness::new(6.0, 2.5, 4.0);
        let k = m.endpoint_stiffness(&arm, q).expect("regular");
        let [k11, k12, k22] = closed_form(m, &arm, q);
        assert!((k.m11 - k11).abs() < 1e-9 && (k.m12 - k12).abs() < 1e-9 && (k.m22 - k22).abs() < 1e-9);
    }

    #[test]
    fn inverse_of_isotropic_command() {
        // K = k·I gives A = k·JᵀJ. For θ1 = 0, θ2 = π/2, l1 = l2 = 1: J = [[−1, −1], [1, 0]],
        // JᵀJ = [[2, 1], [1, 1]], so k3 = k, k1 = k, k2 = 0.
        let arm = ArmGeometry { l1_m: 1.0, l2_m: 1.0 };
        let q = JointAngles::new(0.0, std::f64::consts::FRAC_PI_2);
        let m = MuscleStiffness::from_endpoint(Mat2::diag(100.0, 100.0), &arm, q);
        assert!((m.k1_nm_per_rad - 100.0).abs() < 1e-9);
        assert!(m.k2_nm_per_rad.abs() < 1e-9);
        assert!((m.k3_nm_per_rad - 100.0).abs() < 1e-9);
    }

    #[test]
    fn infeasible_command_gets_a_nearest_feasible_ellipse() {
        let arm = ArmGeometry { l1_m: 0.3, l2_m: 0.3 };
        let q = JointAngles::new(0.1, 1.6);
        let r = StiffnessRange { min_nm_per_rad: 1.0, max_nm_per_rad: 20.0 };
        let ranges = [r; 3];
        // A feasible one: realised by (5, 4, 3).
        let k_ok = MuscleStiffness::new(5.0, 4.0, 3.0).endpoint_stiffness(&arm, q).expect("regular");
        let f = feasibility(k_ok, &arm, q, &ranges).expect("regular");
        assert!(f.feasible() && f.nearest.is_none());
        // Needs k3 < 0: infeasible; the nearest lies inside the box and is no farther than
        // any corner of the box or the plain clamp.
        let k_bad = MuscleStiffness::new(5.0, 4.0, -3.0).endpoint_stiffness(&arm, q).expect("regular");
        let f = feasibility(k_bad, &arm, q, &ranges).expect("regular");
        assert!(!f.feasible());
        assert_eq!(f.pair_feasible, [true, true, false]);
        let n = f.nearest.expect("nearest");
        assert!(n.muscle.to_array().iter().all(|&k| (1.0 - 1e-9..=20.0 + 1e-9).contains(&k)));
        let frob = |m: Mat2| sym_vec(m).iter().map(|v| v * v).sum::<f64>().sqrt();
        let clamp = MuscleStiffness::new(5.0, 4.0, 1.0).endpoint_stiffness(&arm, q).expect("regular");
        assert!(n.distance_n_per_m <= frob(clamp - k_bad) + 1e-9);
        assert!((n.distance_n_per_m - frob(n.endpoint_n_per_m - k_bad)).abs() < 1e-9);
    }

    #[test]
    fn ellipse_of_known_symmetric_matrix() {
        // [[3, 1], [1, 3]] has eigenvalues 4 (along (1, 1)) and 2.
        let e = StiffnessEllipse::of(Mat2::symmetric(3.0, 1.0, 3.0));
        assert!((e.major_n_per_m - 4.0).abs() < 1e-12);
        assert!((e.minor_n_per_m - 2.0).abs() < 1e-12);
        assert!((e.major_axis_angle_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        // Only the symmetric part counts: [[3, 0], [2, 3]] is [[3, 1], [1, 3]] plus a skew part.
        let skew = StiffnessEllipse::of(Mat2::new(3.0, 0.0, 2.0, 3.0));
        assert!((skew.major_n_per_m - 4.0).abs() < 1e-12 && (skew.minor_n_per_m - 2.0).abs() < 1e-12);
        // Stiff along y: the angle is +π/2 (the range is (−π/2, π/2]); isotropic: 0.
        let e = StiffnessEllipse::of(Mat2::diag(100.0, 400.0));
        assert!((e.major_axis_angle_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{e:?}");
        assert!(StiffnessEllipse::of(Mat2::diag(7.0, 7.0)).major_axis_angle_rad.abs() < 1e-15);
        assert!(StiffnessEllipse::of(Mat2::new(f64::NAN, 0.0, 0.0, 1.0)).major_n_per_m.is_nan());
    }

    #[test]
    fn oriented_matrix_has_requested_ellipse() {
        for angle in [0.3, -1.2, 1.5, -0.01] {
            let e = StiffnessEllipse::of(Mat2::oriented(angle, 500.0, 50.0));
            assert!((e.major_n_per_m - 500.0).abs() < 1e-9);
            assert!((e.minor_n_per_m - 50.0).abs() < 1e-9);
            assert!((e.major_axis_angle_rad - angle).abs() < 1e-12, "{angle}: {e:?}");
        }
    }

    proptest! {
        #[test]
        fn muscle_to_endpoint_to_muscle_round_trips(
            k1 in 0.0f64..50.0, k2 in 0.0f64..50.0, k3 in 0.0f64..50.0,
            t1 in -1.0f64..1.5, t2 in 0.3f64..2.6,
        ) {
            let arm = ArmGeometry { l1_m: 0.3, l2_m: 0.3 };
            let q = JointAngles::new(t1, t2);
            let m = MuscleStiffness::new(k1, k2, k3);
            let k = m.endpoint_stiffness(&arm, q).expect("regular");
            let back = MuscleStiffness::from_endpoint(k, &arm, q);
            for (a, b) in m.to_array().iter().zip(back.to_array()) {
                prop_assert!((a - b).abs() < 1e-7 * (1.0 + a.abs()));
            }
            let [k11, k12, k22] = closed_form(m, &arm, q);
            let scale = 1.0 + k11.abs() + k22.abs();
            prop_assert!((k.m11 - k11).abs() < 1e-9 * scale && (k.m12 - k12).abs() < 1e-9 * scale && (k.m22 - k22).abs() < 1e-9 * scale);
        }

        #[test]
        fn nearest_feasible_is_never_worse_than_clamping(
            k1 in -30.0f64..60.0, k2 in -30.0f64..60.0, k3 in -30.0f64..60.0,
        ) {
            let arm = ArmGeometry { l1_m: 0.3, l2_m: 0.3 };
            let q = JointAngles::new(0.2, 1.7);
            let ranges = [StiffnessRange { min_nm_per_rad: 0.5, max_nm_per_rad: 40.0 }; 3];
            let k_cmd = MuscleStiffness::new(k1, k2, k3).endpoint_stiffness(&arm, q).expect("regular");
            let f = feasibility(k_cmd, &arm, q, &ranges).expect("regular");
            if let Some(n) = f.nearest {
                let clamped = MuscleStiffness::new(k1.clamp(0.5, 40.0), k2.clamp(0.5, 40.0), k3.clamp(0.5, 40.0));
                let kc = clamped.endpoint_stiffness(&arm, q).expect("regular");
                let d = sym_vec(kc - k_cmd).iter().map(|v| v * v).sum::<f64>().sqrt();
                prop_assert!(n.distance_n_per_m <= d + 1e-9);
            } else {
                prop_assert!(f.feasible());
            }
        }
    }
}
