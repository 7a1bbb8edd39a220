//! The endpoint impedance from a perturbation (seed 002, eq. 2; SPEC §3.8):
//! `M_e dẍ + B_e dẋ + K_e dX = −dF`, with `dX = X(t) − X(t0)`, `dF = F(t) − F(t0)` and `t0`
//! the moment the perturbation starts, solved for `M_e`, `B_e`, `K_e` by least squares —
//! scalars in 1-D, 2×2 matrices at a planar arm tip (each force component a row of the
//! matrices, from the same six regressors `dẍ_x, dẍ_y, dẋ_x, dẋ_y, dX_x, dX_y`).
//!
//! Position and force are filtered by the same zero-phase low-pass ([`Butterworth2`], 10 Hz by
//! default) before the position is differentiated (central differences), so the filter leaves
//! eq. 2 true (see [`super::filter`]). The least squares are solved with nalgebra's SVD on the
//! column-scaled regressor; a regressor whose columns are (nearly) dependent — a 2-D record
//! perturbed along one direction only, or no movement at all — is refused, not fitted.

use super::filter::{Butterworth2, derivative};
use crate::model::math::Mat2;
use nalgebra::{DMatrix, DVector};

/// How the estimate is made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateOptions {
    /// Cutoff of the zero-phase low-pass applied to position and force, Hz.
    pub cutoff_hz: f64,
    /// The smallest displacement that counts as a perturbation, m.
    pub min_perturbation_m: f64,
    /// The fewest samples from `t0` to the record's end.
    pub min_samples: usize,
}

impl Default for EstimateOptions {
    /// 10 Hz (seed 002's perturbations are 100–200 ms pulses, a human arm's natural frequency
    /// is a few Hz; the estimate is unbiased at any cutoff, as both signals are filtered, and
    /// a low one quiets the twice-differentiated encoder steps), 0.2 mm (40 steps of this
    /// robot's 5 µm encoder), 100 samples.
    fn default() -> Self {
        Self { cutoff_hz: 10.0, min_perturbation_m: 0.0002, min_samples: 100 }
    }
}

/// Estimated impedance. In 1-D only the `(0, 0)` entries are used (the rest are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpedanceFit {
    /// 1 or 2.
    pub dimensions: usize,
    /// `M_e`, kg.
    pub mass_kg: Mat2,
    /// `B_e`, N·s/m.
    pub damping_ns_per_m: Mat2,
    /// `K_e`, N/m.
    pub stiffness_n_per_m: Mat2,
    /// Coefficient of determination of `−dF` by the model, all components together.
    pub r_squared: f64,
    /// RMS of the force residual, N.
    pub residual_rms_n: f64,
    /// Start of the perturbation, s (the record's time).
    pub t0_secs: f64,
    /// Samples fitted (from `t0` to the end).
    pub samples: usize,
    /// The largest displacement from the posture at the start, m.
    pub largest_displacement_m: f64,
}

/// Why a record cannot be estimated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EstimateError {
    /// The record is not one or two dimensional, or its columns differ in length.
    #[error("{0}")]
    Shape(String),
    /// A value is NaN or infinite.
    #[error("{column} is not a finite number at row {row}")]
    NotFinite {
        /// Column name.
        column: &'static str,
        /// Data row, from 1.
        row: usize,
    },
    /// Time does not increase.
    #[error("time does not increase at row {row} ({before} s, then {after} s)")]
    TimeNotIncreasing {
        /// Data row, from 1.
        row: usize,
        /// The time before, s.
        before: f64,
        /// The time at `row`, s.
        after: f64,
    },
    /// The samples are not evenly spaced (the filter needs a fixed rate).
    #[error(
        "time step {step} s at row {row} differs from the record's {expected} s by more than 1%: the samples must be evenly spaced"
    )]
    UnevenTime {
        /// Data row, from 1.
        row: usize,
        /// The step there, s.
        step: f64,
        /// The record's mean step, s.
        expected: f64,
    },
    /// Too few samples.
    #[error("too short: {got} samples (from the perturbation's start, when it has one), at least {needed} needed")]
    TooShort {
        /// Samples there are.
        got: usize,
        /// Samples needed.
        needed: usize,
    },
    /// The position never leaves the posture.
    #[error(
        "no perturbation in it: the position moves at most {:.3} mm from where it starts, at least {:.3} mm needed",
        largest_m * 1e3,
        needed_m * 1e3
    )]
    NoPerturbation {
        /// Largest displacement, m.
        largest_m: f64,
        /// The least that counts, m.
        needed_m: f64,
    },
    /// The regressors are (nearly) dependent.
    #[error("{0}")]
    NotExcited(String),
}

/// A record: times, and per axis position and force (one column each in 1-D, two in 2-D).
#[derive(Clone, Copy, Debug)]
pub struct Record<'a> {
    /// Sample times, s (increasing, evenly spaced).
    pub t_secs: &'a [f64],
    /// Position per axis, m.
    pub position_m: &'a [Vec<f64>],
    /// Force per axis (the force the limb applies to the robot), N.
    pub force_n: &'a [Vec<f64>],
    /// Which samples to fit, in windows (`None`: all from the perturbation's start, with one
    /// constant). The filter and the derivatives run over the whole record; only samples
    /// numbered other than 0 enter the least squares, and each run of consecutive samples
    /// with the same number is a window with a baseline of its own — a constant and a drift,
    /// in the force and in every regressor, taken out before the least squares (by the
    /// Frisch–Waugh–Lovell theorem the same as fitting them alongside M, B and K). An
    /// assessment numbers each pulse and its settling (see `procedures::assess`): between
    /// pulses the hand moves only with the patient's own slow force noise, which would
    /// correlate the displacement with the force error, and within a pulse the baseline takes
    /// up the slow part of that noise.
    pub fit_windows: Option<&'a [u32]>,
}

const POSITION_NAMES: [&str; 2] = ["x", "y"];
/// A 2-D record must move across its main direction at least this share of along it.
const MIN_SPREAD_ACROSS: f64 = 0.2;
const FORCE_NAMES_1D: [&str; 1] = ["f"];
const FORCE_NAMES_2D: [&str; 2] = ["fx", "fy"];

impl Record<'_> {
    fn dimensions(&self) -> Result<usize, EstimateError> {
        let d = self.position_m.len();
        if !(d == 1 || d == 2) || self.force_n.len() != d {
            return Err(EstimateError::Shape(format!(
                "{d} position and {} force columns: 1-D takes t,x,f and 2-D t,x,y,fx,fy",
                self.force_n.len()
            )));
        }
        let n = self.t_secs.len();
        if self.position_m.iter().chain(self.force_n).any(|c| c.len() != n) {
            return Err(EstimateError::Shape("the columns differ in length".into()));
        }
        Ok(d)
    }

    /// Checks values and time; returns the time step.
    fn check(&self, d: usize) -> Result<f64, EstimateError> {
        let force_names: &[&'static str] = if d == 1 { &FORCE_NAMES_1D } else { &FORCE_NAMES_2D };
        let columns = std::iter::once(("t", self.t_secs))
            .chain(POSITION_NAMES.iter().zip(self.position_m).map(|(n, c)| (*n, c.as_slice())))
            .chain(force_names.iter().zip(self.force_n).map(|(n, c)| (*n, c.as_slice())));
        for (name, c) in columns {
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return Err(EstimateError::NotFinite { column: name, row: i + 1 });
            }
        }
        let t = self.t_secs;
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(EstimateError::TimeNotIncreasing { row: i + 2, before: t[i], after: t[i + 1] });
        }
        let n = t.len();
        if n < 2 {
            return Err(EstimateError::TooShort { got: n, needed: 2 });
        }
        let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
        if let Some(i) = t.windows(2).position(|w| ((w[1] - w[0]) - dt).abs() > 0.01 * dt) {
            return Err(EstimateError::UnevenTime { row: i + 2, step: t[i + 1] - t[i], expected: dt });
        }
        Ok(dt)
    }
}

/// Where the perturbation starts (the record's index) and the largest displacement. The
/// posture is the mean of the first 20 ms (at least 5 samples); the onset is the last sample
/// before the first one 5% of the largest displacement away that is no farther from the
/// posture than the first 20 ms strayed from it (its noise).
fn onset(position: &[Vec<f64>], dt: f64) -> (usize, f64) {
    let n = position[0].len();
    let base_n = ((0.02 / dt).round() as usize).max(5).min(n);
    let posture: Vec<f64> = position.iter().map(|c| c[..base_n].iter().sum::<f64>() / base_n as f64).collect();
    let away = |i: usize| position.iter().zip(&posture).map(|(c, p)| (c[i] - p).powi(2)).sum::<f64>().sqrt();
    let largest = (0..n).map(away).fold(0.0, f64::max);
    let noise = (0..base_n).map(away).fold(0.0, f64::max);
    let first = (0..n).find(|&i| away(i) > 0.05 * largest).unwrap_or(0);
    let start = (0..first).rev().find(|&i| away(i) <= noise).unwrap_or(0);
    (start, largest)
}

/// The smallest spread of the displacement across its main direction, as a share of the
/// spread along it (2-D): `√(λ_min/λ_max)` of the displacements' second moments.
fn spread_across(columns: &[Vec<f64>]) -> f64 {
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in columns[0].iter().zip(&columns[1]) {
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
    }
    let m = nalgebra::Matrix2::new(sxx, sxy, sxy, syy);
    let e = m.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi > 0.0 { (lo.max(0.0) / hi).sqrt() } else { 0.0 }
}

/// Keeps the rows of the fit windows (`windows`, numbered per sample of the record; the
/// regressor `columns` start at the record's sample `from`, the forces `rhs` at 0), drops the
/// constant column and takes each window's baseline out of every column and force. Returns
/// the rows kept.
fn fit_windows(
    t_secs: &[f64],
    windows: &[u32],
    from: usize,
    rows: usize,
    min_samples: usize,
    system: &mut System,
) -> Result<usize, EstimateError> {
    let System { columns, rhs } = system;
    if windows.len() != t_secs.len() {
        return Err(EstimateError::Shape(format!(
            "the fit windows number {} samples of {}",
            windows.len(),
            t_secs.len()
        )));
    }
    let keep: Vec<usize> = (0..rows).filter(|&r| windows[from + r] != 0).collect();
    if keep.len() < min_samples {
        return Err(EstimateError::TooShort { got: keep.len(), needed: min_samples });
    }
    let t: Vec<f64> = keep.iter().map(|&r| t_secs[from + r]).collect();
    let id: Vec<u32> = keep.iter().map(|&r| windows[from + r]).collect();
    *columns = columns.iter().map(|c| keep.iter().map(|&r| c[r]).collect()).collect();
    *rhs = rhs.iter().map(|f| keep.iter().map(|&r| f[from + r]).collect()).collect();
    columns.pop();
    let rows = keep.len();
    let mut start = 0;
    while start < rows {
        let end =
            (start..rows).find(|&r| id[r] != id[start] || (r > start && keep[r] != keep[r - 1] + 1)).unwrap_or(rows);
        for c in columns.iter_mut().chain(rhs.iter_mut()) {
            remove_baseline(&t[start..end], &mut c[start..end]);
        }
        start = end;
    }
    Ok(rows)
}

/// The zero-phase filter at `cutoff_hz` for samples `dt` apart.
fn low_pass(cutoff_hz: f64, dt: f64) -> Result<Butterworth2, EstimateError> {
    Butterworth2::new(cutoff_hz, 1.0 / dt).ok_or_else(|| {
        EstimateError::Shape(format!("a {cutoff_hz} Hz filter needs a sampling rate above {} Hz", 2.0 * cutoff_hz))
    })
}

/// Takes the least-squares line through `(t, y)` out of `y` (a window too short for a line
/// is zeroed: it then adds nothing to the fit).
fn remove_baseline(t: &[f64], y: &mut [f64]) {
    let n = t.len();
    if n < 3 {
        y.fill(0.0);
        return;
    }
    let nf = n as f64;
    let (tm, ym) = (t.iter().sum::<f64>() / nf, y.iter().sum::<f64>() / nf);
    let (mut stt, mut sty) = (0.0, 0.0);
    for (ti, yi) in t.iter().zip(y.iter()) {
        stt += (ti - tm) * (ti - tm);
        sty += (ti - tm) * (yi - ym);
    }
    let slope = if stt > 0.0 { sty / stt } else { 0.0 };
    for (ti, yi) in t.iter().zip(y.iter_mut()) {
        *yi -= slope.mul_add(ti - tm, ym);
    }
}

/// The least-squares fit of eq. 2 to `record` (see the module's doc).
///
/// # Errors
/// The record's shape or values ([`EstimateError`] names what and where), a record too short
/// or without a perturbation, or one that does not excite every parameter.
pub fn estimate(record: &Record<'_>, options: &EstimateOptions) -> Result<ImpedanceFit, EstimateError> {
    let d = record.dimensions()?;
    let dt = record.check(d)?;
    let (i0, largest) = checked_onset(record, options, dt)?;
    let filtering = Filtering {
        filter: low_pass(options.cutoff_hz, dt)?,
        // Padding: some ten time constants of the filter.
        pad: ((10.0 / (options.cutoff_hz * dt)).ceil() as usize).max(10),
        dt,
    };
    // The fit starts a few filter time constants before the onset: the zero-phase filter
    // spreads the perturbation that far back in time.
    let lead = (3.0 / (options.cutoff_hz * dt)).ceil() as usize;
    let mut from = i0.saturating_sub(lead);
    let mut rows = record.t_secs.len() - from;
    let rhs: Vec<Vec<f64>> =
        record.force_n.iter().take(d).map(|f| filtering.filter.filtfilt(f, filtering.pad)).collect();
    let mut force_origin: Vec<f64> = rhs.iter().map(|f| f[i0]).collect();
    let mut system = System { columns: regressors(&filtering, record.position_m, i0, from), rhs };
    if d == 2 && spread_across(&system.columns[2 * d..3 * d]) < MIN_SPREAD_ACROSS {
        return Err(EstimateError::NotExcited(
            "the perturbations do not span the plane (a 2-D estimate needs pushes in at least two directions)".into(),
        ));
    }
    if let Some(windows) = record.fit_windows {
        // Each window's baseline stands in for the one constant (and for the origins).
        rows = fit_windows(record.t_secs, windows, from, rows, options.min_samples, &mut system)?;
        from = 0;
        force_origin = vec![0.0; d];
    }
    let solved = solve(&system, rows, from, &force_origin, d)?;
    let [mass_kg, damping_ns_per_m, stiffness_n_per_m] = solved.matrices;
    Ok(ImpedanceFit {
        dimensions: d,
        mass_kg,
        damping_ns_per_m,
        stiffness_n_per_m,
        r_squared: if solved.ss_tot > 0.0 { 1.0 - solved.ss_res / solved.ss_tot } else { 0.0 },
        residual_rms_n: (solved.ss_res / solved.count as f64).sqrt(),
        t0_secs: record.t_secs[i0],
        samples: rows,
        largest_displacement_m: largest,
    })
}

/// The regression the fit solves: the regressor columns and the forces (one per axis).
struct System {
    columns: Vec<Vec<f64>>,
    rhs: Vec<Vec<f64>>,
}

/// The zero-phase filter with its padding, for samples `dt` apart.
struct Filtering {
    filter: Butterworth2,
    pad: usize,
    dt: f64,
}

/// The perturbation's onset sample and largest displacement, m, once the record is long
/// enough before and after it and the perturbation is large enough.
fn checked_onset(record: &Record<'_>, options: &EstimateOptions, dt: f64) -> Result<(usize, f64), EstimateError> {
    let n = record.t_secs.len();
    if n < options.min_samples {
        return Err(EstimateError::TooShort { got: n, needed: options.min_samples });
    }
    let (i0, largest) = onset(record.position_m, dt);
    if largest < options.min_perturbation_m {
        return Err(EstimateError::NoPerturbation { largest_m: largest, needed_m: options.min_perturbation_m });
    }
    if n - i0 < options.min_samples {
        return Err(EstimateError::TooShort { got: n - i0, needed: options.min_samples });
    }
    Ok((i0, largest))
}

/// Regressors from sample `from` on: dẍ, dẋ, dX per axis, and a constant. The constant takes
/// up X(t0) and F(t0) (eq. 2's deviations), so that no single sample's noise — nor a
/// perturbation already under way at the record's first sample — sets the origin of every
/// other.
fn regressors(filtering: &Filtering, signal: &[Vec<f64>], i0: usize, from: usize) -> Vec<Vec<f64>> {
    let d = signal.len();
    let rows = signal.first().map_or(0, |c| c.len() - from);
    let mut columns: Vec<Vec<f64>> = Vec::with_capacity(3 * d + 1);
    let kinematics: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = signal
        .iter()
        .map(|c| {
            let x = filtering.filter.filtfilt(c, filtering.pad);
            let v = derivative(&x, filtering.dt);
            let a = derivative(&v, filtering.dt);
            (a, v, x)
        })
        .collect();
    for which in 0..3 {
        for (a, v, x) in &kinematics {
            let (col, origin) = match which {
                0 => (a, 0.0),
                1 => (v, 0.0),
                _ => (x, x[i0]),
            };
            columns.push(col[from..].iter().map(|c| c - origin).collect::<Vec<f64>>());
        }
    }
    columns.push(vec![1.0; rows]);
    columns
}

/// What the least-squares solution gave: M, B, K and the sums for R² and the residual.
struct Solved {
    matrices: [Mat2; 3],
    ss_res: f64,
    ss_tot: f64,
    count: usize,
}

/// Solves the system per axis (columns scaled to unit norm, by SVD) for the `rows` rows from
/// `from`, the forces taken from `force_origin`.
fn solve(system: &System, rows: usize, from: usize, force_origin: &[f64], d: usize) -> Result<Solved, EstimateError> {
    let columns = &system.columns;
    let p = columns.len();
    let norm = |c: &Vec<f64>| c.iter().map(|v| v * v).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
    let scale: Vec<f64> = columns.iter().map(norm).collect();
    let a = DMatrix::from_fn(rows, p, |r, c| columns[c][r] / scale[c]);
    let svd = a.clone().svd(true, true);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if smin.is_nan() || smin <= 1e-6 * smax {
        return Err(EstimateError::NotExcited(
            "the perturbation does not excite acceleration, velocity and displacement apart".into(),
        ));
    }
    let mut solved = Solved { matrices: [Mat2::zeros(); 3], ss_res: 0.0, ss_tot: 0.0, count: 0 };
    for (i, f) in system.rhs.iter().enumerate() {
        let b = DVector::from_iterator(rows, f[from..].iter().map(|v| -(v - force_origin[i])));
        let sol = svd.solve(&b, 0.0).map_err(|e| EstimateError::NotExcited(format!("least squares failed: {e}")))?;
        let fitted = &a * &sol;
        let mean = b.mean();
        solved.ss_res += (&b - &fitted).norm_squared();
        solved.ss_tot += b.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        solved.count += rows;
        for (m, matrix) in solved.matrices.iter_mut().enumerate() {
            for j in 0..d {
                matrix[(i, j)] = sol[m * d + j] / scale[m * d + j];
            }
        }
    }
    Ok(solved)
}

#[cfg(test)]
pub(crate) mod synthetic {
    //! Recordings of known spring–mass–damper systems, moved by a robot along a raised-cosine
    //! pulse (out and back), with an encoder's quantization and a force sensor's noise and
    //! resolution — the seed's validation, on the bench.

    use std::f64::consts::PI;

    /// A small deterministic generator (xorshift64*, Box–Muller) for the sensor noise.
    pub struct Noise(u64);

    impl Noise {
        pub const fn new(seed: u64) -> Self {
            Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
        }
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1_u64 << 53) as f64
        }
        pub fn gauss(&mut self) -> f64 {
            (-2.0 * self.uniform().ln()).sqrt() * (2.0 * PI * self.uniform()).cos()
        }
    }

    /// The sensors: encoder step, m; force noise s.d. and resolution, N.
    #[derive(Clone, Copy)]
    pub struct Sensors {
        pub encoder_m: f64,
        pub force_sd_n: f64,
        pub force_step_n: f64,
    }

    /// This robot's: 5 µm at the tip (the seed's table had 1 µm), 0.05 N noise, 0.025 N steps
    /// (the seed's sensor resolution).
    pub const SENSORS: Sensors = Sensors { encoder_m: 5e-6, force_sd_n: 0.05, force_step_n: 0.025 };

    /// A pulse along `dir` (unit, per axis): `A sin⁴(π s/T)` for `s = t − start` in `[0, T]` —
    /// smooth to the acceleration, as a robot's (or a spring–mass rig's) motion is: a raised
    /// cosine's acceleration steps at its ends, a force step no real apparatus makes.
    #[derive(Clone, Copy)]
    pub struct Pulse {
        pub start_secs: f64,
        pub length_secs: f64,
        pub amplitude_m: f64,
        pub dir: [f64; 2],
    }

    impl Pulse {
        /// Position, velocity and acceleration along the pulse's direction at `t`.
        fn at(&self, t: f64) -> (f64, f64, f64) {
            let s = t - self.start_secs;
            if !(0.0..=self.length_secs).contains(&s) {
                return (0.0, 0.0, 0.0);
            }
            let c = PI / self.length_secs;
            let (sn, cs) = (c * s).sin_cos();
            let a = self.amplitude_m;
            (a * sn.powi(4), 4.0 * a * c * sn.powi(3) * cs, 4.0 * a * c * c * (3.0 * sn * sn * cs * cs - sn.powi(4)))
        }
    }

    /// Columns `t`, positions, forces of the system `(m, b, k)` (row-major 2×2 in 2-D, the
    /// `[0][0]` entries in 1-D) at posture `x0`, preload `f0`, moved by `pulses`, at 1 kHz for
    /// `secs`.
    #[allow(clippy::type_complexity, clippy::too_many_arguments)]
    pub fn record(
        d: usize,
        m: [[f64; 2]; 2],
        b: [[f64; 2]; 2],
        k: [[f64; 2]; 2],
        pulses: &[Pulse],
        secs: f64,
        sensors: Sensors,
        seed: u64,
    ) -> (Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let mut noise = Noise::new(seed);
        let (x0, f0) = ([0.35, 0.15], [12.0, -4.0]);
        let n = (secs * 1000.0).round() as usize;
        let t: Vec<f64> = (0..n).map(|i| i as f64 / 1000.0).collect();
        let mut pos = vec![Vec::with_capacity(n); d];
        let mut force = vec![Vec::with_capacity(n); d];
        for &ti in &t {
            let (mut x, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            for p in pulses {
                let (px, pv, pa) = p.at(ti);
                for j in 0..2 {
                    x[j] += px * p.dir[j];
                    v[j] += pv * p.dir[j];
                    a[j] += pa * p.dir[j];
                }
            }
            for i in 0..d {
                let restoring: f64 = (0..d).map(|j| m[i][j] * a[j] + b[i][j] * v[j] + k[i][j] * x[j]).sum();
                let q = |v: f64, step: f64| (v / step).round() * step;
                pos[i].push(q(x0[i] + x[i], sensors.encoder_m));
                force[i].push(q(f0[i] - restoring + sensors.force_sd_n * noise.gauss(), sensors.force_step_n));
            }
        }
        (t, pos, force)
    }
}

#[cfg(test)]
mod tests {
    use super::synthetic::{Pulse, SENSORS, record};
    use super::*;

    fn diag(v: f64) -> [[f64; 2]; 2] {
        [[v, 0.0], [0.0, v]]
    }

    fn out_and_back(start: f64, dir: [f64; 2]) -> [Pulse; 2] {
        [
            Pulse { start_secs: start, length_secs: 0.2, amplitude_m: 0.004, dir },
            Pulse { start_secs: start + 0.4, length_secs: 0.2, amplitude_m: -0.004, dir },
        ]
    }

    /// The naive estimator SPEC §3.8 warns about: everything as [`estimate`] does it (the
    /// window, the constant), but only the position filtered.
    fn naive(t: &[f64], x: &[f64], f: &[f64]) -> (f64, f64, f64) {
        let dt = t[1] - t[0];
        let cutoff = EstimateOptions::default().cutoff_hz;
        let filter = Butterworth2::new(cutoff, 1.0 / dt).expect("filter");
        let xf = filter.filtfilt(x, 1000);
        let v = derivative(&xf, dt);
        let a = derivative(&v, dt);
        let (i0, _) = onset(&[x.to_vec()], dt);
        let from = i0.saturating_sub((3.0 / (cutoff * dt)).ceil() as usize);
        let rows = t.len() - from;
        let m = DMatrix::from_fn(rows, 4, |r, c| match c {
            0 => a[from + r],
            1 => v[from + r],
            2 => xf[from + r] - xf[i0],
            _ => 1.0,
        });
        let b = DVector::from_iterator(rows, f[from..].iter().map(|v| -(v - f[i0])));
        let s = m.svd(true, true).solve(&b, 0.0).expect("solve");
        (s[0], s[1], s[2])
    }

    /// The seed's validation springs and masses, each with the other three parameters: the
    /// estimate is within 1% (or 8 N/m) in K, 5% in B, 0.05 kg in M — ten times the seed's
    /// apparatus — and the naive estimator misses at least one of those bounds every time.
    #[test]
    fn the_seeds_spring_mass_systems_within_one_percent() {
        let mut seed = 0;
        let mut worst = [0.0_f64; 6];
        for k in [768.0, 1373.0, 1722.0, 2788.0] {
            for m in [1.222, 2.444, 3.666, 4.888] {
                // A light dashpot: damping ratio 0.1–0.3.
                let b = 0.2 * 2.0 * f64::sqrt(k * m);
                seed += 1;
                let (t, x, f) =
                    record(1, diag(m), diag(b), diag(k), &out_and_back(0.1, [1.0, 0.0]), 1.0, SENSORS, seed);
                let r = Record { t_secs: &t, position_m: &x, force_n: &f, fit_windows: None };
                let fit = estimate(&r, &EstimateOptions::default()).expect("fit");
                let (em, eb, ek) = (fit.mass_kg[(0, 0)], fit.damping_ns_per_m[(0, 0)], fit.stiffness_n_per_m[(0, 0)]);
                assert!((ek - k).abs() <= (0.01 * k).max(8.0), "K {ek} vs {k} (m {m})");
                assert!((eb - b).abs() <= 0.05 * b, "B {eb} vs {b} (k {k}, m {m})");
                assert!((em - m).abs() <= 0.05, "M {em} vs {m} (k {k})");
                assert!(fit.r_squared > 0.99, "{}", fit.r_squared);
                // The pulse starts at 0.1 s; the encoder sees it move one step 10 ms later.
                assert!((0.1..0.12).contains(&fit.t0_secs), "{}", fit.t0_secs);
                let (nm, nb, nk) = naive(&t, &x[0], &f[0]);
                let fails = (nk - k).abs() > (0.01 * k).max(8.0) || (nb - b).abs() > 0.05 * b || (nm - m).abs() > 0.05;
                assert!(fails, "the naive estimator passed: M {nm} B {nb} K {nk} vs {m} {b} {k}");
                for (w, e) in worst.iter_mut().zip([
                    (ek - k).abs() / k,
                    (eb - b).abs() / b,
                    (em - m).abs(),
                    (nk - k).abs() / k,
                    (nb - b).abs() / b,
                    (nm - m).abs(),
                ]) {
                    *w = w.max(e);
                }
            }
        }
        eprintln!(
            "worst: ours K {:.3}% B {:.2}% M {:.4} kg; naive K {:.2}% B {:.1}% M {:.3} kg",
            100.0 * worst[0],
            100.0 * worst[1],
            worst[2],
            100.0 * worst[3],
            100.0 * worst[4],
            worst[5]
        );
    }

    #[test]
    fn a_planar_tip_in_eight_directions() {
        // An arm-like endpoint: stiffer along x, coupled; a mass matrix of a two-link arm.
        let k = [[600.0, 150.0], [150.0, 300.0]];
        let b = [[12.0, 3.0], [3.0, 8.0]];
        let m = [[1.8, 0.4], [0.4, 1.2]];
        let pulses: Vec<Pulse> = (0..8)
            .flat_map(|i| {
                let a = f64::from(i) * std::f64::consts::FRAC_PI_4;
                out_and_back(0.1 + f64::from(i) * 0.8, [a.cos(), a.sin()])
            })
            .collect();
        let (t, x, f) = record(2, m, b, k, &pulses, 6.8, SENSORS, 7);
        let fit = estimate(
            &Record { t_secs: &t, position_m: &x, force_n: &f, fit_windows: None },
            &EstimateOptions::default(),
        )
        .expect("fit");
        assert_eq!(fit.dimensions, 2);
        for i in 0..2 {
            for j in 0..2 {
                assert!(
                    (fit.stiffness_n_per_m[(i, j)] - k[i][j]).abs() < 0.01 * 600.0,
                    "K {:?}",
                    fit.stiffness_n_per_m
                );
                assert!((fit.damping_ns_per_m[(i, j)] - b[i][j]).abs() < 0.05 * 12.0, "B {:?}", fit.damping_ns_per_m);
                assert!((fit.mass_kg[(i, j)] - m[i][j]).abs() < 0.05, "M {:?}", fit.mass_kg);
            }
        }
        assert!(fit.r_squared > 0.99);
    }

    #[test]
    fn bad_records_are_named() {
        let (t, x, f) = record(1, diag(2.0), diag(20.0), diag(1000.0), &out_and_back(0.1, [1.0, 0.0]), 1.0, SENSORS, 1);
        let opts = EstimateOptions::default();
        let fit = |t: &[f64], x: &[Vec<f64>], f: &[Vec<f64>]| {
            estimate(&Record { t_secs: t, position_m: x, force_n: f, fit_windows: None }, &opts)
        };
        let mut bad = x.clone();
        bad[0][500] = f64::NAN;
        assert_eq!(fit(&t, &bad, &f), Err(EstimateError::NotFinite { column: "x", row: 501 }));
        let mut bad_t = t.clone();
        bad_t[300] = bad_t[299];
        assert!(matches!(fit(&bad_t, &x, &f), Err(EstimateError::TimeNotIncreasing { row: 301, .. })));
        let mut uneven = t.clone();
        uneven[300] += 0.0005;
        assert!(matches!(fit(&uneven, &x, &f), Err(EstimateError::UnevenTime { row: 301, .. })));
        // Cut right after the onset: too short.
        assert!(matches!(
            fit(&t[..150], &[x[0][..150].to_vec()], &[f[0][..150].to_vec()]),
            Err(EstimateError::TooShort { .. })
        ));
        // Held still: no perturbation.
        let still = vec![vec![0.3; t.len()]];
        assert!(matches!(fit(&t, &still, &f), Err(EstimateError::NoPerturbation { .. })));
        // 2-D, pushed along x only: refused, not fitted.
        let (t2, x2, f2) =
            record(2, diag(2.0), diag(20.0), diag(1000.0), &out_and_back(0.1, [1.0, 0.0]), 1.0, SENSORS, 2);
        let e = fit(&t2, &x2, &f2).expect_err("one direction");
        assert!(e.to_string().contains("two directions"), "{e}");
        assert!(matches!(fit(&t, &x, &f2), Err(EstimateError::Shape(_))));
    }
}
