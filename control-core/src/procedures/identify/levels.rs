//! The running sums of one stiffness level: what the still samples of a level add up to, and
//! the stiffness fitted from them.

use super::plan::{IdentifyError, IdentifyPlan, LevelResult};
use crate::model::math::{Mat2, Mat2Ext, Vec2, solve3};
use nalgebra::{Matrix3, Matrix3x2, Vector3};

/// Fewest still samples a level needs.
const MIN_STILL_SAMPLES: usize = 50;

/// Running sums of one level.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LevelSums {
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
    pub(super) fn add(&mut self, dq: Vec2, tau: Vec2, dx: Vec2, pressures_pa: &[f64; 6]) {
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
    pub(super) fn excitation_m(&self) -> f64 {
        if self.n < 2 {
            return 0.0;
        }
        let n = self.n as f64;
        let m = self.x * (1.0 / n);
        let cov = self.xx / n - m * m.transpose();
        cov.symmetric_eigenvalues().min().max(0.0).sqrt()
    }

    /// Whether the still samples so far determine the stiffness.
    pub(super) fn excited(&self, plan: &IdentifyPlan) -> bool {
        self.n >= MIN_STILL_SAMPLES && self.excitation_m() >= plan.min_excitation_m
    }

    pub(super) fn finish(&self, pair: usize, level_pa: f64, plan: &IdentifyPlan) -> Result<LevelResult, IdentifyError> {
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
