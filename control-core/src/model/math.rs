//! Small fixed-size linear algebra for the planar arm: [`Vec2`] and [`Mat2`].
//!
//! Everything here is `Copy` and allocation-free so it can be used inside the control tick.

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// A 2-D vector (usually metres, newtons or metres per second in the robot's plane).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vec2 {
    /// Forward component (x axis).
    pub x: f64,
    /// Sideways component (y axis).
    pub y: f64,
}

impl Vec2 {
    /// The zero vector.
    pub const ZERO: Self = Self { x: 0.0, y: 0.0 };

    /// Builds a vector from its components.
    #[must_use]
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Unit vector at `angle_rad` from the x axis.
    #[must_use]
    pub fn from_angle(angle_rad: f64) -> Self {
        Self::new(angle_rad.cos(), angle_rad.sin())
    }

    /// Dot product.
    #[must_use]
    pub fn dot(self, other: Self) -> f64 {
        self.x * other.x + self.y * other.y
    }

    /// Euclidean length.
    #[must_use]
    pub fn norm(self) -> f64 {
        // Plain square root rather than `hypot`: the magnitudes here never overflow.
        self.x.mul_add(self.x, self.y * self.y).sqrt()
    }

    /// The vector turned by +90° (counter-clockwise).
    #[must_use]
    pub const fn perp(self) -> Self {
        Self::new(-self.y, self.x)
    }

    /// True when both components are finite.
    #[must_use]
    pub const fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }

    /// Scales the vector so its length is at most `max_len`.
    #[must_use]
    pub fn clamp_norm(self, max_len: f64) -> Self {
        let n = self.norm();
        if n > max_len && n > 0.0 { self * (max_len / n) } else { self }
    }
}

impl Add for Vec2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y)
    }
}
impl AddAssign for Vec2 {
    fn add_assign(&mut self, o: Self) {
        self.x += o.x;
        self.y += o.y;
    }
}
impl Sub for Vec2 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y)
    }
}
impl SubAssign for Vec2 {
    fn sub_assign(&mut self, o: Self) {
        self.x -= o.x;
        self.y -= o.y;
    }
}
impl Mul<f64> for Vec2 {
    type Output = Self;
    fn mul(self, s: f64) -> Self {
        Self::new(self.x * s, self.y * s)
    }
}
impl Neg for Vec2 {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y)
    }
}

/// A 2×2 matrix stored row-major: `[[a, b], [c, d]]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mat2 {
    /// Row 0, column 0.
    pub a: f64,
    /// Row 0, column 1.
    pub b: f64,
    /// Row 1, column 0.
    pub c: f64,
    /// Row 1, column 1.
    pub d: f64,
}

/// Eigen-decomposition of a symmetric 2×2 matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SymEigen {
    /// The larger eigenvalue.
    pub max: f64,
    /// The smaller eigenvalue.
    pub min: f64,
    /// Angle of the eigenvector of `max` from the x axis, in (−π/2, π/2].
    pub major_angle_rad: f64,
}

impl Mat2 {
    /// The zero matrix.
    pub const ZERO: Self = Self { a: 0.0, b: 0.0, c: 0.0, d: 0.0 };
    /// The identity.
    pub const IDENTITY: Self = Self { a: 1.0, b: 0.0, c: 0.0, d: 1.0 };

    /// Builds a matrix from its rows.
    #[must_use]
    pub const fn new(a: f64, b: f64, c: f64, d: f64) -> Self {
        Self { a, b, c, d }
    }

    /// A symmetric matrix `[[xx, xy], [xy, yy]]`.
    #[must_use]
    pub const fn symmetric(xx: f64, xy: f64, yy: f64) -> Self {
        Self::new(xx, xy, xy, yy)
    }

    /// `diag(d0, d1)`.
    #[must_use]
    pub const fn diag(d0: f64, d1: f64) -> Self {
        Self::new(d0, 0.0, 0.0, d1)
    }

    /// Rotation by `angle_rad`.
    #[must_use]
    pub fn rotation(angle_rad: f64) -> Self {
        let (s, c) = angle_rad.sin_cos();
        Self::new(c, -s, s, c)
    }

    /// `R(φ) diag(along, across) R(φ)ᵀ`: a symmetric matrix with eigenvalue `along` in
    /// direction φ and `across` perpendicular to it.
    #[must_use]
    pub fn oriented(angle_rad: f64, along: f64, across: f64) -> Self {
        let r = Self::rotation(angle_rad);
        r * Self::diag(along, across) * r.transpose()
    }

    /// Determinant.
    #[must_use]
    pub fn det(self) -> f64 {
        self.a * self.d - self.b * self.c
    }

    /// Transpose.
    #[must_use]
    pub const fn transpose(self) -> Self {
        Self::new(self.a, self.c, self.b, self.d)
    }

    /// Inverse, or `None` when the determinant is (numerically) zero.
    #[must_use]
    pub fn inverse(self) -> Option<Self> {
        let det = self.det();
        let scale = self.a.abs() + self.b.abs() + self.c.abs() + self.d.abs();
        if !det.is_finite() || det.abs() <= 1e-15 * scale * scale {
            return None;
        }
        Some(Self::new(self.d / det, -self.b / det, -self.c / det, self.a / det))
    }

    /// Element-wise linear blend `(1 − s)·self + s·other`.
    #[must_use]
    pub fn lerp(self, other: Self, s: f64) -> Self {
        self * (1.0 - s) + other * s
    }

    /// True when all elements are finite.
    #[must_use]
    pub const fn is_finite(self) -> bool {
        self.a.is_finite() && self.b.is_finite() && self.c.is_finite() && self.d.is_finite()
    }

    /// Rows as nested arrays, `[[a, b], [c, d]]`.
    #[must_use]
    pub const fn to_rows(self) -> [[f64; 2]; 2] {
        [[self.a, self.b], [self.c, self.d]]
    }

    /// Eigen-decomposition, treating the matrix as symmetric (the mean of `b` and `c` is used).
    #[must_use]
    pub fn sym_eigen(self) -> SymEigen {
        let off = 0.5 * (self.b + self.c);
        let mean = 0.5 * (self.a + self.d);
        let half_diff = 0.5 * (self.a - self.d);
        let radius = half_diff.hypot(off);
        let major_angle_rad = if radius == 0.0 { 0.0 } else { 0.5 * (2.0 * off).atan2(self.a - self.d) };
        SymEigen { max: mean + radius, min: mean - radius, major_angle_rad }
    }
}

impl Add for Mat2 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.a + o.a, self.b + o.b, self.c + o.c, self.d + o.d)
    }
}
impl Sub for Mat2 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.a - o.a, self.b - o.b, self.c - o.c, self.d - o.d)
    }
}
impl Mul for Mat2 {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.a * o.a + self.b * o.c,
            self.a * o.b + self.b * o.d,
            self.c * o.a + self.d * o.c,
            self.c * o.b + self.d * o.d,
        )
    }
}
impl Mul<Vec2> for Mat2 {
    type Output = Vec2;
    fn mul(self, v: Vec2) -> Vec2 {
        Vec2::new(self.a * v.x + self.b * v.y, self.c * v.x + self.d * v.y)
    }
}
impl Mul<f64> for Mat2 {
    type Output = Self;
    fn mul(self, s: f64) -> Self {
        Self::new(self.a * s, self.b * s, self.c * s, self.d * s)
    }
}

/// Solves the 3×3 system `m x = r` by Gaussian elimination with partial pivoting; `None`
/// when `m` is singular (a pivot below `1e-300` or not finite).
#[must_use]
pub fn solve3(mut m: [[f64; 3]; 3], mut r: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let pivot = (col..3).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        let p = m[pivot][col].abs();
        if p.is_nan() || p <= 1e-300 {
            return None;
        }
        m.swap(col, pivot);
        r.swap(col, pivot);
        let (pivot_row, pivot_r) = (m[col], r[col]);
        for (row, r_row) in m.iter_mut().zip(r.iter_mut()).skip(col + 1) {
            let f = row[col] / pivot_row[col];
            for (x, p) in row.iter_mut().zip(pivot_row).skip(col) {
                *x -= f * p;
            }
            *r_row -= f * pivot_r;
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let tail: f64 = (row + 1..3).map(|k| m[row][k] * x[k]).sum();
        x[row] = (r[row] - tail) / m[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve3_of_known_system() {
        // x + y + z = 6, 2y + 5z = −4, 2x + 5y − z = 27 → (5, 3, −2), worked by hand; the zero
        // in the first column of row 2 needs a pivot swap.
        let x = solve3([[0.0, 2.0, 5.0], [1.0, 1.0, 1.0], [2.0, 5.0, -1.0]], [-4.0, 6.0, 27.0]).expect("regular");
        for (got, want) in x.iter().zip([5.0, 3.0, -2.0]) {
            assert!((got - want).abs() < 1e-12, "{x:?}");
        }
        assert!(solve3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]], [1.0, 2.0, 3.0]).is_none());
    }

    #[test]
    fn inverse_of_known_matrix() {
        // [[2, 1], [1, 1]]⁻¹ = [[1, −1], [−1, 2]] (det 1), worked by hand.
        let inv = Mat2::new(2.0, 1.0, 1.0, 1.0).inverse().expect("invertible");
        assert_eq!(inv, Mat2::new(1.0, -1.0, -1.0, 2.0));
        assert!(Mat2::new(1.0, 2.0, 2.0, 4.0).inverse().is_none());
    }

    #[test]
    fn eigen_of_known_symmetric_matrix() {
        // [[3, 1], [1, 3]] has eigenvalues 4 (along (1, 1)) and 2.
        let e = Mat2::symmetric(3.0, 1.0, 3.0).sym_eigen();
        assert!((e.max - 4.0).abs() < 1e-12);
        assert!((e.min - 2.0).abs() < 1e-12);
        assert!((e.major_angle_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn oriented_matrix_has_requested_eigen_structure() {
        let m = Mat2::oriented(0.3, 500.0, 50.0);
        let e = m.sym_eigen();
        assert!((e.max - 500.0).abs() < 1e-9);
        assert!((e.min - 50.0).abs() < 1e-9);
        assert!((e.major_angle_rad - 0.3).abs() < 1e-12);
    }
}
