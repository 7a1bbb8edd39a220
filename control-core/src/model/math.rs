//! Linear algebra for the planar arm: nalgebra's fixed-size types, and the few domain helpers
//! nalgebra lacks.
//!
//! [`Vec2`] and [`Mat2`] are nalgebra's `Vector2<f64>` and `Matrix2<f64>`: `Copy`, on the stack,
//! allocation-free, so they can be used inside the control tick. [`Vec2Ext`] and [`Mat2Ext`] add
//! what the therapy maths needs on top (unit vector at an angle, the turn by +90°, a length cap,
//! `R(φ) diag(a, b) R(φ)ᵀ`, an inverse that refuses a numerically singular matrix), and
//! [`solve3`] puts our singularity rule on nalgebra's LU. The file
//! formats keep their own shapes: [`serde_vec2`] writes a `Vec2` as `(x: …, y: …)`.

use nalgebra::{Matrix2, Matrix3, Rotation2, SMatrix, Vector2};

/// A 2-D vector (usually metres, newtons or metres per second in the robot's plane).
pub type Vec2 = Vector2<f64>;

/// A 2×2 matrix; `Mat2::new(m11, m12, m21, m22)` takes it row by row.
pub type Mat2 = Matrix2<f64>;

/// Planar-vector helpers nalgebra lacks.
pub trait Vec2Ext: Sized {
    /// Unit vector at `angle_rad` from the x axis.
    #[must_use]
    fn from_angle(angle_rad: f64) -> Self;

    /// The vector turned by +90° (counter-clockwise). nalgebra's `perp` is the 2-D cross product.
    #[must_use]
    fn perp_ccw(self) -> Self;

    /// Scales the vector so its length is at most `max_len` (a zero vector stays zero).
    #[must_use]
    fn clamp_norm(self, max_len: f64) -> Self;

    /// True when both components are finite.
    #[must_use]
    fn all_finite(self) -> bool;
}

impl Vec2Ext for Vec2 {
    fn from_angle(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self::new(c, s)
    }

    fn perp_ccw(self) -> Self {
        Self::new(-self.y, self.x)
    }

    fn clamp_norm(self, max_len: f64) -> Self {
        let n = self.norm();
        if n > max_len && n > 0.0 { self * (max_len / n) } else { self }
    }

    fn all_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

/// 2×2-matrix helpers nalgebra lacks.
pub trait Mat2Ext: Sized {
    /// A symmetric matrix `[[xx, xy], [xy, yy]]`.
    #[must_use]
    fn symmetric(xx: f64, xy: f64, yy: f64) -> Self;

    /// `diag(d0, d1)`.
    #[must_use]
    fn diag(d0: f64, d1: f64) -> Self;

    /// Rotation by `angle_rad` (counter-clockwise).
    #[must_use]
    fn rotation(angle_rad: f64) -> Self;

    /// `R(φ) diag(along, across) R(φ)ᵀ`: a symmetric matrix with eigenvalue `along` in
    /// direction φ and `across` perpendicular to it.
    #[must_use]
    fn oriented(angle_rad: f64, along: f64, across: f64) -> Self;

    /// Inverse, or `None` when the determinant is numerically zero: not finite, or at most
    /// `1e-15 · (Σ|mᵢⱼ|)²` (nalgebra's `try_inverse` refuses only an exact zero).
    #[must_use]
    fn regular_inverse(self) -> Option<Self>;

    /// True when all elements are finite.
    #[must_use]
    fn all_finite(self) -> bool;

    /// `selfᵀ · k · self` (a stiffness carried through a Jacobian, or `R diag Rᵀ` with
    /// `self = Rᵀ`), written out: the same products in the same order as nalgebra's
    /// `self.transpose() * k * self`, so the same to the bit.
    #[must_use]
    fn congruence(self, k: Self) -> Self;

    /// Rows as nested arrays, `[[m11, m12], [m21, m22]]` (nalgebra's own arrays are columns).
    #[must_use]
    fn to_rows(self) -> [[f64; 2]; 2];
}

impl Mat2Ext for Mat2 {
    fn symmetric(xx: f64, xy: f64, yy: f64) -> Self {
        Self::new(xx, xy, xy, yy)
    }

    fn diag(d0: f64, d1: f64) -> Self {
        Self::from_diagonal(&Vec2::new(d0, d1))
    }

    fn rotation(angle_rad: f64) -> Self {
        Rotation2::new(angle_rad).into_inner()
    }

    fn oriented(angle_rad: f64, along: f64, across: f64) -> Self {
        let r = Self::rotation(angle_rad);
        r * Self::diag(along, across) * r.transpose()
    }

    fn regular_inverse(self) -> Option<Self> {
        // nalgebra's own 2×2 inverse, to the bit (the same determinant, the same divisions),
        // without working the determinant out twice.
        let det = self.m11 * self.m22 - self.m21 * self.m12;
        let scale = self.abs().sum();
        if !det.is_finite() || det.abs() <= 1e-15 * scale * scale {
            return None;
        }
        Some(Self::new(self.m22 / det, -self.m12 / det, -self.m21 / det, self.m11 / det))
    }

    fn all_finite(self) -> bool {
        self.iter().all(|v| v.is_finite())
    }

    fn congruence(self, k: Self) -> Self {
        let j = self;
        // p = jᵀ k, then p j; element (r, c) of a product is a(r,0) b(0,c) + a(r,1) b(1,c).
        let p = Self::new(
            j.m11 * k.m11 + j.m21 * k.m21,
            j.m11 * k.m12 + j.m21 * k.m22,
            j.m12 * k.m11 + j.m22 * k.m21,
            j.m12 * k.m12 + j.m22 * k.m22,
        );
        Self::new(
            p.m11 * j.m11 + p.m12 * j.m21,
            p.m11 * j.m12 + p.m12 * j.m22,
            p.m21 * j.m11 + p.m22 * j.m21,
            p.m21 * j.m12 + p.m22 * j.m22,
        )
    }

    fn to_rows(self) -> [[f64; 2]; 2] {
        [[self.m11, self.m12], [self.m21, self.m22]]
    }
}

/// Solves `m x = rhs` (one column of `x` per column of `rhs`) by nalgebra's LU decomposition
/// with partial pivoting; `None` when `m` is singular (a pivot not above `1e-300`, or NaN) or
/// the solution is not finite.
#[must_use]
pub fn solve3<const C: usize>(m: Matrix3<f64>, rhs: SMatrix<f64, 3, C>) -> Option<SMatrix<f64, 3, C>> {
    let lu = m.lu();
    if !lu.u().diagonal().iter().all(|p| p.abs() > 1e-300) {
        return None;
    }
    lu.solve(&rhs).filter(|x| x.iter().all(|v| v.is_finite()))
}

/// Serde adapter for a [`Vec2`] field: the struct `(x: …, y: …)` the config and session files
/// have always used, not nalgebra's `[x, y]`. Use as `#[serde(with = "crate::model::math::serde_vec2")]`.
pub mod serde_vec2 {
    use super::Vec2;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// The on-disk shape of a vector.
    #[derive(Serialize, Deserialize)]
    #[serde(rename = "Vec2", deny_unknown_fields)]
    struct Xy {
        x: f64,
        y: f64,
    }

    /// Writes `v` as `(x: …, y: …)`.
    ///
    /// # Errors
    /// Whatever the serializer reports.
    pub fn serialize<S: Serializer>(v: &Vec2, s: S) -> Result<S::Ok, S::Error> {
        Xy { x: v.x, y: v.y }.serialize(s)
    }

    /// Reads `(x: …, y: …)`.
    ///
    /// # Errors
    /// A missing or unknown field, or a value that is not a number.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec2, D::Error> {
        Xy::deserialize(d).map(|Xy { x, y }| Vec2::new(x, y))
    }
}

/// A number in few characters: `1e308`, `0.25`, `86400`, `1.5e-7`.
#[must_use]
pub fn compact(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) { format!("{v:e}") } else { format!("{v}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_of_known_system() {
        // x + y + z = 6, 2y + 5z = −4, 2x + 5y − z = 27 → (5, 3, −2), worked by hand; the zero
        // in the first column of row 2 needs a pivot swap.
        let m = Matrix3::new(0.0, 2.0, 5.0, 1.0, 1.0, 1.0, 2.0, 5.0, -1.0);
        let x = solve3(m, nalgebra::Vector3::new(-4.0, 6.0, 27.0)).expect("regular");
        for (got, want) in x.iter().zip([5.0, 3.0, -2.0]) {
            assert!((got - want).abs() < 1e-12, "{x:?}");
        }
        let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 1.0, 1.0);
        assert!(solve3(singular, nalgebra::Vector3::new(1.0, 2.0, 3.0)).is_none());
        assert!(solve3(Matrix3::identity() * 1e-301, nalgebra::Vector3::new(1.0, 2.0, 3.0)).is_none());
    }

    #[test]
    fn regular_inverse_of_known_matrix() {
        // [[2, 1], [1, 1]]⁻¹ = [[1, −1], [−1, 2]] (det 1), worked by hand.
        let inv = Mat2::new(2.0, 1.0, 1.0, 1.0).regular_inverse().expect("invertible");
        assert_eq!(inv, Mat2::new(1.0, -1.0, -1.0, 2.0));
        assert!(Mat2::new(1.0, 2.0, 2.0, 4.0).regular_inverse().is_none());
        // det = 2⁻⁵² is not exactly zero (nalgebra would invert it), but far below 1e-15 · 4².
        let eps = f64::EPSILON;
        assert!(Mat2::new(1.0, 1.0, 1.0, 1.0 + eps).try_inverse().is_some());
        assert!(Mat2::new(1.0, 1.0, 1.0, 1.0 + eps).regular_inverse().is_none());
        assert!(Mat2::new(1.0, 1.0, 1.0, 1.0 + 1e-9).regular_inverse().is_some());
        assert!(Mat2::new(f64::NAN, 0.0, 0.0, 1.0).regular_inverse().is_none());
        // Where it inverts, it is nalgebra's inverse to the bit; the congruence is nalgebra's
        // product to the bit.
        let k = Mat2::new(412.5, -37.25, -36.75, 88.125);
        for m in
            [Mat2::new(0.3, -0.21, 0.27, 0.11), Mat2::new(-1e-3, 7.0, 2.5, 1e3), Mat2::new(0.1, 0.2, 0.3, 0.4 + 1e-7)]
        {
            let ours = m.regular_inverse().expect("regular").to_rows();
            let theirs = m.try_inverse().expect("regular").to_rows();
            assert_eq!(ours.map(|r| r.map(f64::to_bits)), theirs.map(|r| r.map(f64::to_bits)), "{m:?}");
            let (ours, theirs) = (m.congruence(k).to_rows(), (m.transpose() * k * m).to_rows());
            assert_eq!(ours.map(|r| r.map(f64::to_bits)), theirs.map(|r| r.map(f64::to_bits)), "{m:?}");
        }
    }

    #[test]
    fn rows_are_rows() {
        assert_eq!(Mat2::new(1.0, 2.0, 3.0, 4.0).to_rows(), [[1.0, 2.0], [3.0, 4.0]]);
    }

    #[test]
    fn turn_and_angle_helpers() {
        assert_eq!(Vec2::new(3.0, 4.0).perp_ccw(), Vec2::new(-4.0, 3.0));
        let u = Vec2::from_angle(std::f64::consts::FRAC_PI_2);
        assert!(u.x.abs() < 1e-15 && (u.y - 1.0).abs() < 1e-15);
        // |(3, 4)| = 5, capped to 2.5 → (1.5, 2); a short vector and the zero vector stay.
        assert_eq!(Vec2::new(3.0, 4.0).clamp_norm(2.5), Vec2::new(1.5, 2.0));
        assert_eq!(Vec2::new(0.3, 0.4).clamp_norm(2.5), Vec2::new(0.3, 0.4));
        assert_eq!(Vec2::zeros().clamp_norm(-1.0), Vec2::zeros());
        assert!(!Vec2::new(f64::INFINITY, 0.0).all_finite() && Vec2::new(1.0, 2.0).all_finite());
    }

    #[test]
    fn oriented_matrix_worked_by_hand() {
        // φ = 90°: R = [[0, −1], [1, 0]], R diag(5, 2) Rᵀ = diag(2, 5).
        let m = Mat2::oriented(std::f64::consts::FRAC_PI_2, 5.0, 2.0);
        for (got, want) in m.to_rows().iter().flatten().zip([2.0, 0.0, 0.0, 5.0]) {
            assert!((got - want).abs() < 1e-12, "{m:?}");
        }
    }

    #[test]
    fn vec2_keeps_its_file_shape() {
        #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
        struct Holder {
            #[serde(with = "serde_vec2")]
            p: Vec2,
        }
        let text = ron::to_string(&Holder { p: Vec2::new(0.35, -0.5) }).expect("serialise");
        assert_eq!(text, "(p:(x:0.35,y:-0.5))");
        let back: Holder = ron::from_str("(p: (x: 0.35, y: -0.5))").expect("read");
        assert_eq!(back.p, Vec2::new(0.35, -0.5));
        assert!(ron::from_str::<Holder>("(p: (x: 1.0, y: 2.0, z: 3.0))").is_err());
        assert!(ron::from_str::<Holder>("(p: (1.0, 2.0))").is_err());
    }
}
