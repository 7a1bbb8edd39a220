//! Movements and their clinical metrics (issue 14).
//!
//! A *movement* is a stretch of samples between two turns of the target along the movement
//! direction: a half-cycle of the tracking target, or, in the reach stage, the time from one
//! jump of the target to the next. Movements cut by the session's ends, by a stage change or
//! by a safety trip are left out (their metrics would describe a part).
//!
//! Per movement, from the hand's recorded velocity and position:
//! - **SPARC**, the spectral arc length of the speed profile (Balasubramanian, Melendez-Calderon,
//!   Roby-Brami & Burdet 2015, "On the analysis of movement smoothness", *J. `NeuroEng`. Rehabil.*
//!   12:112): the arc length of the speed's Fourier magnitude spectrum, normalised by its value at
//!   0 Hz, over 0 Hz to the last frequency up to 10 Hz where it is at least 0.05, the frequency
//!   axis normalised by that band — the authors' published parameters (zero padding to
//!   `2^(⌈log₂ N⌉ + 4)` points). Closer to zero is smoother: about −1.40 for a minimum-jerk
//!   reach (−1.52 for its part above 10 % of the peak speed, which is what is scored here: the
//!   cut costs a little); a second submovement, or tremor, makes it more negative.
//! - **LDLJ**, the log dimensionless jerk from the velocity (Hogan & Sternad 2009;
//!   Balasubramanian et al. 2015): `−ln( T³ / v_peak² ∫ |d²v/dt²|² dt )`, `T` the movement time
//!   and `v_peak` its peak speed; −5.32 (`−ln 204.8`) for a minimum-jerk reach, more negative when
//!   less smooth. The velocity is first low-passed at 10 Hz (zero phase) so that the sensor noise,
//!   twice differentiated, does not stand for jerk.
//! - **path-length ratio**: the hand's path length over the straight distance from its start to
//!   its end (1 for a straight path; positions low-passed at 10 Hz first).
//! - **speed peaks**: maxima of the (low-passed) speed separated by dips of at least 10 % of the
//!   peak speed on each side (a movement that moves has at least one; a second submovement
//!   adds one; Rohrer et al. 2002 count them as a sign of recovery).
//! - **mean and peak speed**, and the **movement time**.
//!
//! All of them but the tracking error are taken over the part of the movement where the hand
//! moves: from the first to the last sample whose low-passed speed is at least 10 % of the
//! movement's peak speed (the hold before and after a reach is not movement).

use crate::model::impedance::filter::Butterworth2;
use crate::model::math::Vec2;
use crate::model::stage::Stage;
use crate::session::{SafetyState, Sample};
use serde::{Deserialize, Serialize};

/// A movement's samples: `samples[from..to]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    /// Its stage.
    pub stage: Stage,
    /// First sample.
    pub from: usize,
    /// One past the last.
    pub to: usize,
}

/// The target moving more than this in one sample is a jump (the reach stage), m.
const JUMP_M: f64 = 0.005;

/// The whole movements of `samples` (see the module doc): a turn is where the target's motion
/// along `u` changes sign; a sample where the target does not move continues the movement; a
/// jump of the target starts one.
#[must_use]
pub fn spans(samples: &[Sample], u: Vec2) -> Vec<Span> {
    let mut t = MovementTracker::new(u);
    samples.iter().filter_map(|s| t.push(s)).map(|(span, _)| span).collect()
}

/// The movement under way.
#[derive(Clone, Copy, Debug)]
struct Open {
    stage: Stage,
    from: usize,
    /// Which way the target moves along `u` (0 until it has moved).
    dir: i8,
    /// Begun at a turn (not at the session's start or a stage change), not tripped.
    whole: bool,
    /// Σ |error along `u`| over its samples, m.
    error_sum_m: f64,
}

/// Movements found one sample at a time: what [`spans`] runs over a recording, and what a
/// plan's progression watches live (see `session::plan`).
#[derive(Clone, Copy, Debug)]
pub struct MovementTracker {
    u: Vec2,
    cur: Option<Open>,
    last_target_m: Option<Vec2>,
    next: usize,
}

impl MovementTracker {
    /// Movements along `u`.
    #[must_use]
    pub const fn new(u: Vec2) -> Self {
        Self { u, cur: None, last_target_m: None, next: 0 }
    }

    /// The next sample; the whole movement that ended just before it, if one did, with its
    /// mean |error along the movement|, m.
    pub fn push(&mut self, s: &Sample) -> Option<(Span, f64)> {
        let i = self.next;
        self.next += 1;
        let step = self.last_target_m.map_or(0.0, |p| (s.target_m - p).dot(&self.u));
        self.last_target_m = Some(s.target_m);
        let dir: i8 = if step > 1e-12 {
            1
        } else if step < -1e-12 {
            -1
        } else {
            0
        };
        let (ends, whole_next) = match &self.cur {
            None => (true, false),
            Some(c) if c.stage != s.stage => (true, false),
            Some(c) => (step.abs() > JUMP_M || (dir != 0 && c.dir != 0 && dir != c.dir), true),
        };
        let mut done = None;
        if ends {
            // A movement ended by a stage change is cut, not whole.
            if let Some(c) = self.cur.take().filter(|c| c.whole && whole_next && i > c.from) {
                let n = (i - c.from) as f64;
                done = Some((Span { stage: c.stage, from: c.from, to: i }, c.error_sum_m / n));
            }
            self.cur = Some(Open { stage: s.stage, from: i, dir, whole: whole_next, error_sum_m: 0.0 });
        }
        if let Some(c) = self.cur.as_mut() {
            if c.dir == 0 && step.abs() <= JUMP_M {
                c.dir = dir;
            }
            if s.safety != SafetyState::Ok {
                c.whole = false;
            }
            c.error_sum_m += (s.target_m - s.tip_m).dot(&self.u).abs();
        }
        done
    }
}

impl MovementTracker {
    /// The sample the movement under way started at (the numbering of [`Self::push`]).
    #[must_use]
    pub fn current_start(&self) -> Option<usize> {
        self.cur.map(|c| c.from)
    }
}

/// The clinical metrics of each whole movement as the samples arrive, for a live view (the
/// console's metrics panel): the samples of the movement under way are kept until it ends,
/// then scored by [`metrics_of`], as [`movement_metrics`] scores a recording. It allocates, so
/// it never runs in the control tick. A movement longer than `max_samples` is not scored.
#[derive(Clone, Debug)]
pub struct LiveMovements {
    tracker: MovementTracker,
    u: Vec2,
    dt_secs: f64,
    /// The samples from `base` on (the tracker's numbering).
    kept: Vec<Sample>,
    base: usize,
    next: usize,
    max_samples: usize,
    metrics: Vec<MovementMetrics>,
}

impl LiveMovements {
    /// Movements along `u`, sampled every `dt_secs`, of at most `max_samples` samples each.
    #[must_use]
    pub fn new(u: Vec2, dt_secs: f64, max_samples: usize) -> Self {
        Self {
            tracker: MovementTracker::new(u),
            u,
            dt_secs,
            kept: Vec::new(),
            base: 0,
            next: 0,
            max_samples: max_samples.max(1),
            metrics: Vec::new(),
        }
    }

    /// The next sample; the metrics of the movement it ended, if it ended one that could be
    /// scored.
    pub fn push(&mut self, s: &Sample) -> Option<MovementMetrics> {
        let i = self.next;
        self.next += 1;
        let ended = self.tracker.push(s);
        let mut scored = None;
        if let Some((span, _)) = ended.filter(|(span, _)| span.from >= self.base && span.to <= i) {
            let m =
                metrics_of(&self.kept[span.from - self.base..span.to - self.base], span.stage, self.u, self.dt_secs);
            self.metrics.push(m);
            scored = Some(m);
        }
        // Keep only the movement under way (it may have started at this sample).
        let start = self.tracker.current_start().unwrap_or(i);
        if start > self.base {
            let drop = (start - self.base).min(self.kept.len());
            self.kept.drain(..drop);
            self.base = start;
        }
        if self.kept.len() >= self.max_samples {
            // Too long to score: forget it (its end will not be scored).
            self.kept.clear();
            self.base = i + 1;
            return scored;
        }
        self.kept.push(*s);
        scored
    }

    /// The movements scored so far.
    #[must_use]
    pub fn metrics(&self) -> &[MovementMetrics] {
        &self.metrics
    }
}

/// One movement's metrics (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MovementMetrics {
    /// Its stage.
    pub stage: Stage,
    /// Start, s.
    pub start_secs: f64,
    /// Movement time, s.
    pub movement_time_secs: f64,
    /// Mean |error along the movement direction|, m.
    pub mean_abs_error_movement_m: f64,
    /// Spectral arc length (dimensionless, ≤ 0; `None` when the hand did not move).
    pub sparc: Option<f64>,
    /// Log dimensionless jerk (`None` when the hand did not move or had no jerk at all).
    pub ldlj: Option<f64>,
    /// Path length over the straight distance (`None` when start and end coincide).
    pub path_length_ratio: Option<f64>,
    /// Speed peaks.
    pub speed_peaks: usize,
    /// Mean speed, m/s.
    pub mean_speed_m_per_s: f64,
    /// Peak speed, m/s.
    pub peak_speed_m_per_s: f64,
}

/// Low-pass cutoff for jerk, path and peaks, Hz.
pub const SMOOTHING_HZ: f64 = 10.0;
/// SPARC's band limit, Hz (Balasubramanian et al. 2015).
pub const SPARC_MAX_HZ: f64 = 10.0;
/// SPARC's amplitude threshold.
pub const SPARC_THRESHOLD: f64 = 0.05;
/// A dip between speed peaks, as a fraction of the peak speed.
pub const PEAK_DIP: f64 = 0.10;
/// The hand moves where its speed is at least this fraction of the movement's peak speed.
pub const MOVING_FRACTION: f64 = 0.10;

/// The metrics of every whole movement of `samples` (period `dt_secs`).
#[must_use]
pub fn movement_metrics(samples: &[Sample], u: Vec2, dt_secs: f64) -> Vec<MovementMetrics> {
    spans(samples, u).into_iter().map(|s| metrics_of(&samples[s.from..s.to], s.stage, u, dt_secs)).collect()
}

/// The metrics of the samples of one movement: over the part where the hand moves — from the
/// first to the last sample whose (low-passed) speed is at least [`MOVING_FRACTION`] of the
/// peak speed, so that the hold before and after a reach is not scored as movement — except
/// the tracking error, which is over the whole movement.
#[must_use]
pub fn metrics_of(m: &[Sample], stage: Stage, u: Vec2, dt_secs: f64) -> MovementMetrics {
    let smooth = |x: Vec<f64>| match Butterworth2::new(SMOOTHING_HZ, 1.0 / dt_secs) {
        Some(f) if x.len() > 8 => f.filtfilt(&x, (x.len() / 4).min(500)),
        _ => x,
    };
    let vx = smooth(m.iter().map(|s| s.tip_velocity_m_per_s.x).collect());
    let vy = smooth(m.iter().map(|s| s.tip_velocity_m_per_s.y).collect());
    let px = smooth(m.iter().map(|s| s.tip_m.x).collect());
    let py = smooth(m.iter().map(|s| s.tip_m.y).collect());
    // `sqrt(x² + y²)`, not `hypot` (a libm call ten times slower; no overflow at these sizes).
    let speed: Vec<f64> = vx.iter().zip(&vy).map(|(x, y)| (x * x + y * y).sqrt()).collect();
    let peak = speed.iter().copied().fold(0.0, f64::max);
    let moving = |v: &f64| *v >= MOVING_FRACTION * peak;
    let from = speed.iter().position(moving).unwrap_or(0);
    let to = speed.iter().rposition(moving).map_or(speed.len(), |i| i + 1);
    let (vx, vy, px, py, speed) = (&vx[from..to], &vy[from..to], &px[from..to], &py[from..to], &speed[from..to]);
    let raw_speed: Vec<f64> = m[from..to].iter().map(|s| s.tip_velocity_m_per_s.norm()).collect();
    let path: f64 = px
        .windows(2)
        .zip(py.windows(2))
        .map(|(x, y)| {
            let (dx, dy) = (x[1] - x[0], y[1] - y[0]);
            (dx * dx + dy * dy).sqrt()
        })
        .sum();
    let straight = match (px.first().zip(py.first()), px.last().zip(py.last())) {
        (Some((x0, y0)), Some((x1, y1))) => (x1 - x0).hypot(y1 - y0),
        _ => 0.0,
    };
    MovementMetrics {
        stage,
        start_secs: m.first().map_or(0.0, |s| s.t_secs),
        movement_time_secs: (to - from) as f64 * dt_secs,
        mean_abs_error_movement_m: m.iter().map(|s| (s.target_m - s.tip_m).dot(&u).abs()).sum::<f64>()
            / m.len().max(1) as f64,
        sparc: sparc(&raw_speed, 1.0 / dt_secs),
        ldlj: ldlj(vx, vy, dt_secs),
        path_length_ratio: (straight > 1e-9).then(|| path / straight),
        speed_peaks: speed_peaks(speed, PEAK_DIP * peak),
        mean_speed_m_per_s: raw_speed.iter().sum::<f64>() / raw_speed.len().max(1) as f64,
        peak_speed_m_per_s: peak,
    }
}

/// Movements longer than this many samples have their speed averaged in blocks before SPARC
/// (to this many samples or fewer, at no less than [`SPARC_MIN_RATE_HZ`]): a tracking
/// half-cycle of 31 s at 1 kHz would otherwise take a 2^19-point transform (the zero padding
/// stays the authors' four levels: fewer change SPARC by some 0.06).
pub const SPARC_MAX_SAMPLES: usize = 2048;
/// The lowest rate the speed is averaged down to for SPARC, Hz (2.5 times its band).
pub const SPARC_MIN_RATE_HZ: f64 = 25.0;

/// SPARC of the speed profile `speed` sampled at `rate_hz` (the module doc); `None` when the
/// speed is zero throughout or the profile is too short.
#[must_use]
pub fn sparc(speed: &[f64], rate_hz: f64) -> Option<f64> {
    if speed.len() < 2 || rate_hz.is_nan() || rate_hz <= 0.0 {
        return None;
    }
    // Long movements: block means (a boxcar, whose first null is at the new rate, far above the
    // 10 Hz band).
    let q = speed.len().div_ceil(SPARC_MAX_SAMPLES).min(((rate_hz / SPARC_MIN_RATE_HZ).floor() as usize).max(1));
    let (speed, rate_hz): (std::borrow::Cow<'_, [f64]>, f64) = if q > 1 {
        (speed.chunks(q).map(|c| c.iter().sum::<f64>() / c.len() as f64).collect(), rate_hz / q as f64)
    } else {
        (speed.into(), rate_hz)
    };
    let n = speed.len();
    let nfft = 1usize << ((n as f64).log2().ceil() as u32 + 4);
    let mut re: Vec<f64> = speed.iter().copied().chain(std::iter::repeat_n(0.0, nfft - n)).collect();
    let mut im = vec![0.0; nfft];
    fft(&mut re, &mut im);
    let df = rate_hz / nfft as f64;
    let bins = ((SPARC_MAX_HZ / df).floor() as usize).min(nfft / 2);
    let mag: Vec<f64> = (0..=bins).map(|k| (re[k] * re[k] + im[k] * im[k]).sqrt()).collect();
    // A non-negative profile's spectrum is largest at 0 Hz.
    let top = mag.iter().copied().fold(0.0, f64::max);
    if top.is_nan() || top <= 0.0 {
        return None;
    }
    let first = mag.iter().position(|m| m / top >= SPARC_THRESHOLD)?;
    let last = mag.iter().rposition(|m| m / top >= SPARC_THRESHOLD)?;
    if last <= first {
        return Some(0.0);
    }
    let width = (last - first) as f64;
    let arc: f64 = mag[first..=last].windows(2).map(|w| (1.0 / width).hypot((w[1] - w[0]) / top)).sum();
    Some(-arc)
}

/// In-place radix-2 decimation-in-time FFT of `(re, im)`, whose length is a power of two.
fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    debug_assert!(n.is_power_of_two() && im.len() == n);
    // Bit-reversed order.
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let (ws, wc) = (-std::f64::consts::TAU / len as f64).sin_cos();
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0f64, 0.0f64);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let (tr, ti) = (re[b] * cr - im[b] * ci, re[b] * ci + im[b] * cr);
                (re[b], im[b]) = (re[a] - tr, im[a] - ti);
                re[a] += tr;
                im[a] += ti;
                (cr, ci) = (cr * wc - ci * ws, cr * ws + ci * wc);
            }
        }
        len <<= 1;
    }
}

/// LDLJ of the velocity `(vx, vy)` sampled every `dt` (the module doc), the jerk by central
/// differences (one-sided at the ends).
#[must_use]
pub fn ldlj(vx: &[f64], vy: &[f64], dt: f64) -> Option<f64> {
    let n = vx.len().min(vy.len());
    if n < 3 || dt.is_nan() || dt <= 0.0 {
        return None;
    }
    let d2 = |v: &[f64]| {
        let d = crate::model::impedance::filter::derivative(v, dt);
        crate::model::impedance::filter::derivative(&d, dt)
    };
    let (jx, jy) = (d2(&vx[..n]), d2(&vy[..n]));
    let integral: f64 = jx.iter().zip(&jy).map(|(x, y)| x * x + y * y).sum::<f64>() * dt;
    let peak = vx.iter().zip(vy).map(|(x, y)| (x * x + y * y).sqrt()).fold(0.0, f64::max);
    let t = n as f64 * dt;
    // A jerk that is rounding error only (a constant speed) has no smoothness to measure.
    let dlj = if peak > 0.0 { t.powi(3) / (peak * peak) * integral } else { 0.0 };
    (dlj > 1e-9).then(|| -dlj.ln())
}

/// Maxima of `speed` separated by dips of more than `dip` on each side; at least one when
/// the speed ever exceeds `dip`.
#[must_use]
pub fn speed_peaks(speed: &[f64], dip: f64) -> usize {
    if dip.is_nan() || dip <= 0.0 {
        return 0;
    }
    // Hysteresis: a peak is counted when the speed, having risen to a maximum, falls more
    // than `dip` below it; the plateau left at the end counts too.
    let (mut peaks, mut low, mut high, mut rising) = (0, 0.0f64, 0.0f64, true);
    for &v in speed {
        if rising {
            high = high.max(v);
            if high - v > dip && high - low > dip {
                peaks += 1;
                rising = false;
                low = v;
            }
        } else {
            low = low.min(v);
            if v - low > dip {
                rising = true;
                high = v;
            }
        }
    }
    if rising && high - low > dip {
        peaks += 1;
    }
    peaks
}

/// Means over `metrics` of those of `stage`: the segment view of the movement metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MovementSummary {
    /// Movements counted.
    pub movements: usize,
    /// Mean SPARC (of those that have one).
    pub sparc_mean: Option<f64>,
    /// Mean LDLJ.
    pub ldlj_mean: Option<f64>,
    /// Mean path-length ratio.
    pub path_length_ratio_mean: Option<f64>,
    /// Mean number of speed peaks.
    pub speed_peaks_mean: Option<f64>,
    /// Mean of the movements' mean speeds, m/s.
    pub mean_speed_m_per_s: Option<f64>,
    /// Mean of the movements' peak speeds, m/s.
    pub peak_speed_m_per_s: Option<f64>,
    /// Mean movement time, s.
    pub movement_time_secs_mean: Option<f64>,
    /// Mean of the movements' mean |error along the movement|, m.
    pub error_movement_m_mean: Option<f64>,
    /// Its movement-to-movement sample standard deviation, m (two or more movements).
    pub error_movement_m_sd: Option<f64>,
}

/// The summary of the movements of one stage.
#[must_use]
pub fn summary(metrics: &[MovementMetrics], stage: Stage) -> MovementSummary {
    let of: Vec<&MovementMetrics> = metrics.iter().filter(|m| m.stage == stage).collect();
    let mean = |f: &dyn Fn(&MovementMetrics) -> Option<f64>| {
        let v: Vec<f64> = of.iter().filter_map(|m| f(m)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let errors: Vec<f64> = of.iter().map(|m| m.mean_abs_error_movement_m).collect();
    let sd = (errors.len() >= 2).then(|| {
        let n = errors.len() as f64;
        let m = errors.iter().sum::<f64>() / n;
        (errors.iter().map(|e| (e - m) * (e - m)).sum::<f64>() / (n - 1.0)).sqrt()
    });
    MovementSummary {
        movements: of.len(),
        sparc_mean: mean(&|m| m.sparc),
        ldlj_mean: mean(&|m| m.ldlj),
        path_length_ratio_mean: mean(&|m| m.path_length_ratio),
        speed_peaks_mean: mean(&|m| Some(m.speed_peaks as f64)),
        mean_speed_m_per_s: mean(&|m| Some(m.mean_speed_m_per_s)),
        peak_speed_m_per_s: mean(&|m| Some(m.peak_speed_m_per_s)),
        movement_time_secs_mean: mean(&|m| Some(m.movement_time_secs)),
        error_movement_m_mean: mean(&|m| Some(m.mean_abs_error_movement_m)),
        error_movement_m_sd: sd,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 1000.0;

    /// Minimum-jerk speed of a reach of `a` metres over `d` seconds from `t0`, at `t`.
    fn min_jerk(t: f64, t0: f64, d: f64, a: f64) -> f64 {
        let tau = ((t - t0) / d).clamp(0.0, 1.0);
        a / d * 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau)
    }

    /// Samples of a movement along x with speed `v(t)`, from x = 0.3, 1 kHz, `n` samples.
    fn reach(n: usize, v: impl Fn(f64) -> f64) -> Vec<Sample> {
        let mut x = 0.3;
        (0..n)
            .map(|i| {
                let t = i as f64 / RATE;
                let s = Sample {
                    t_secs: t,
                    stage: Stage::Reach,
                    target_m: Vec2::new(0.4, 0.2),
                    tip_m: Vec2::new(x, 0.2),
                    tip_velocity_m_per_s: Vec2::new(v(t), 0.0),
                    ..Sample::default()
                };
                x += v(t) / RATE;
                s
            })
            .collect()
    }

    #[test]
    fn a_minimum_jerk_reach() {
        // Reference values: SPARC −1.5230 from the authors' published Python (numpy FFT,
        // padlevel 4, fc 10 Hz, threshold 0.05) on the moving part (speed ≥ 10 % of the peak:
        // samples 87 to 913, 827 of them, mean speed 0.11955 m/s; of the whole profile it is
        // −1.4024: the cut's steps cost some smoothness); LDLJ of the whole profile analytic:
        // ∫ jerk² = 720 A²/T⁵, v_peak = 1.875 A/T, so DLJ = 720/1.875² = 204.8, −ln = −5.322;
        // of the moving part −4.032 (numpy, np.gradient twice).
        let samples = reach(1001, |t| min_jerk(t, 0.0, 1.0, 0.1));
        let m = metrics_of(&samples, Stage::Reach, Vec2::new(1.0, 0.0), 1e-3);
        assert!((m.sparc.expect("sparc") + 1.5230).abs() < 2e-3, "{m:?}");
        let raw: Vec<f64> = samples.iter().map(|s| s.tip_velocity_m_per_s.x).collect();
        let unfiltered = ldlj(&raw, &vec![0.0; raw.len()], 1e-3).expect("ldlj");
        assert!((unfiltered + 5.322).abs() < 0.01, "{unfiltered}");
        // The movement's own LDLJ is of its moving part, the velocity low-passed at 10 Hz.
        let own = m.ldlj.expect("ldlj");
        assert!((own + 4.032).abs() < 0.05, "{own}");
        assert_eq!(m.speed_peaks, 1);
        assert!((m.peak_speed_m_per_s - 0.1875).abs() < 1e-3, "{m:?}");
        assert!((m.mean_speed_m_per_s - 0.119_55).abs() < 2e-4, "{m:?}");
        assert!((m.path_length_ratio.expect("ratio") - 1.0).abs() < 1e-6, "{m:?}");
        assert!((m.movement_time_secs - 0.827).abs() < 0.002, "{m:?}");
        // The same reach with a second of holding still around it: the same movement.
        let held = reach(3001, |t| min_jerk(t, 1.0, 1.0, 0.1));
        let h = metrics_of(&held, Stage::Reach, Vec2::new(1.0, 0.0), 1e-3);
        assert!((h.sparc.expect("sparc") - m.sparc.expect("sparc")).abs() < 1e-3, "{h:?}");
        assert!((h.movement_time_secs - m.movement_time_secs).abs() < 0.002, "{h:?}");
    }

    #[test]
    fn a_second_submovement_scores_lower_smoothness() {
        // The reach and a corrective 30 mm submovement from 0.9 s over 0.5 s. Reference SPARC
        // −1.6210 of the moving part (the authors' Python, as above); LDLJ −7.852 of the whole
        // unfiltered profile, −7.261 of the moving part (numpy, np.gradient twice).
        let one = metrics_of(&reach(1001, |t| min_jerk(t, 0.0, 1.0, 0.1)), Stage::Reach, Vec2::new(1.0, 0.0), 1e-3);
        let two = metrics_of(
            &reach(1401, |t| min_jerk(t, 0.0, 1.0, 0.1) + min_jerk(t, 0.9, 0.5, 0.03)),
            Stage::Reach,
            Vec2::new(1.0, 0.0),
            1e-3,
        );
        assert!((two.sparc.expect("sparc") + 1.6210).abs() < 2e-3, "{two:?}");
        // (The 10 Hz low-pass rounds the jerk a little: within 0.1.)
        assert!((two.ldlj.expect("ldlj") + 7.261).abs() < 0.1, "{two:?}");
        let samples = reach(1401, |t| min_jerk(t, 0.0, 1.0, 0.1) + min_jerk(t, 0.9, 0.5, 0.03));
        let raw: Vec<f64> = samples.iter().map(|s| s.tip_velocity_m_per_s.x).collect();
        let unfiltered = ldlj(&raw, &vec![0.0; raw.len()], 1e-3).expect("ldlj");
        assert!((unfiltered + 7.852).abs() < 0.01, "{unfiltered}");
        assert!(two.sparc < one.sparc && two.ldlj < one.ldlj);
        assert_eq!(two.speed_peaks, 2);
    }

    #[test]
    fn a_constant_speed_segment() {
        // 50 mm/s for 1001 samples. SPARC −2.3869 (the authors' Python: a rectangle's sinc
        // spectrum keeps side lobes above the threshold out to 10 Hz); no jerk at all, so no
        // LDLJ; one plateau, a straight path.
        let m = metrics_of(&reach(1001, |_| 0.05), Stage::Reach, Vec2::new(1.0, 0.0), 1e-3);
        assert!((m.sparc.expect("sparc") + 2.3869).abs() < 1e-3, "{m:?}");
        assert_eq!(m.ldlj, None, "{m:?}");
        assert_eq!(m.speed_peaks, 1);
        assert!((m.mean_speed_m_per_s - 0.05).abs() < 1e-12 && (m.peak_speed_m_per_s - 0.05).abs() < 1e-9, "{m:?}");
        assert!((m.path_length_ratio.expect("ratio") - 1.0).abs() < 1e-9);
        // A hand that does not move has none of them.
        let still = metrics_of(&reach(100, |_| 0.0), Stage::Reach, Vec2::new(1.0, 0.0), 1e-3);
        assert_eq!((still.sparc, still.ldlj, still.path_length_ratio, still.speed_peaks), (None, None, None, 0));
    }

    #[test]
    fn the_transform_is_the_discrete_fourier_transform() {
        let x: Vec<f64> = (0..16).map(|i| f64::from(i * i % 7) - 2.0).collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; 16]);
        fft(&mut re, &mut im);
        for k in 0..16 {
            let (mut r, mut i) = (0.0, 0.0);
            for (t, v) in x.iter().enumerate() {
                let w = -std::f64::consts::TAU * (k * t) as f64 / 16.0;
                r += v * w.cos();
                i += v * w.sin();
            }
            assert!((re[k] - r).abs() < 1e-9 && (im[k] - i).abs() < 1e-9, "bin {k}");
        }
    }

    #[test]
    fn a_long_movement_is_averaged_down_with_little_change() {
        // A 20 s minimum-jerk movement at 1 kHz (20 001 samples, averaged in blocks of 5)
        // against the same profile sampled at 200 Hz (4001 samples, the exact algorithm): the
        // same smoothness within 0.01.
        let long: Vec<f64> = (0..=20_000).map(|i| min_jerk(f64::from(i) / 1000.0, 0.0, 20.0, 0.1)).collect();
        let coarse: Vec<f64> = (0..=4000).map(|i| min_jerk(f64::from(i) / 200.0, 0.0, 20.0, 0.1)).collect();
        let (a, b) = (sparc(&long, 1000.0).expect("long"), sparc(&coarse, 200.0).expect("coarse"));
        assert!((a - b).abs() < 0.01, "{a} {b}");
        assert!((a + 1.40).abs() < 0.02, "a minimum-jerk profile whatever its length: {a}");
    }

    #[test]
    fn a_detour_lengthens_the_path() {
        // Out 30 mm along x and back 30 mm up, then straight: 60 mm of path for a 42.4 mm
        // distance: ratio √2.
        let samples: Vec<Sample> = (0..2000)
            .map(|i| {
                let t = f64::from(i) / RATE;
                let (x, y) = if t < 1.0 { (0.3 + 0.03 * t, 0.2) } else { (0.33, 0.2 + 0.03 * (t - 1.0)) };
                Sample { t_secs: t, tip_m: Vec2::new(x, y), ..Sample::default() }
            })
            .collect();
        let m = metrics_of(&samples, Stage::Active, Vec2::new(1.0, 0.0), 1e-3);
        // The corner is rounded by the 10 Hz filter: a little shorter than 60 mm.
        let ratio = m.path_length_ratio.expect("ratio");
        assert!((ratio - std::f64::consts::SQRT_2).abs() < 0.01, "{ratio}");
    }

    #[test]
    fn movements_are_the_target_half_cycles_and_jumps() {
        // A target at 0.04 sin(π t) along y, 100 samples a second, 5 s: turns at 0.51, 1.51,
        // 2.51, 3.51 and 4.51 s; the first and last movements are cut by the ends.
        let samples: Vec<Sample> = (0..500)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                Sample {
                    t_secs: t,
                    stage: Stage::Active,
                    target_m: Vec2::new(0.35, 0.04 * (std::f64::consts::PI * t).sin()),
                    ..Sample::default()
                }
            })
            .collect();
        let starts: Vec<usize> = spans(&samples, Vec2::new(0.0, 1.0)).iter().map(|s| s.from).collect();
        assert_eq!(starts, vec![51, 151, 251, 351]);
        // A stage change at 2.0 s cuts the movement from 1.51 and starts a cut one.
        let mut changed = samples.clone();
        for s in &mut changed[200..] {
            s.stage = Stage::Passive;
        }
        let got: Vec<(Stage, usize, usize)> =
            spans(&changed, Vec2::new(0.0, 1.0)).iter().map(|s| (s.stage, s.from, s.to)).collect();
        assert_eq!(got, vec![(Stage::Active, 51, 151), (Stage::Passive, 251, 351), (Stage::Passive, 351, 451)]);
        // Jumps (the reach stage): forward at 1 s, back at 2 s, forward at 3 s, in 4 s.
        let jumps: Vec<Sample> = (0..400)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                let y = if (1.0..2.0).contains(&t) || t >= 3.0 { 0.05 } else { 0.0 };
                Sample { t_secs: t, stage: Stage::Reach, target_m: Vec2::new(0.35, y), ..Sample::default() }
            })
            .collect();
        let got: Vec<(usize, usize)> = spans(&jumps, Vec2::new(0.0, 1.0)).iter().map(|s| (s.from, s.to)).collect();
        assert_eq!(got, vec![(100, 200), (200, 300)]);
    }

    #[test]
    fn live_movements_score_what_the_recording_scores() {
        // The tracking target at 0.04 sin(π t) with a hand that lags and wobbles, a stage
        // change at 2.0 s (a cut movement), 100 samples a second: the live scores, one sample
        // at a time, are those of the whole recording.
        let samples: Vec<Sample> = (0..500)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                let y = 0.04 * (std::f64::consts::PI * (t - 0.05)).sin() + 0.001 * (7.0 * t).sin();
                Sample {
                    t_secs: t,
                    stage: if (2.0..3.0).contains(&t) { Stage::Passive } else { Stage::Active },
                    target_m: Vec2::new(0.35, 0.04 * (std::f64::consts::PI * t).sin()),
                    tip_m: Vec2::new(0.35, y),
                    tip_velocity_m_per_s: Vec2::new(
                        0.0,
                        0.04 * std::f64::consts::PI * (std::f64::consts::PI * (t - 0.05)).cos(),
                    ),
                    ..Sample::default()
                }
            })
            .collect();
        let u = Vec2::new(0.0, 1.0);
        let offline = movement_metrics(&samples, u, 0.01);
        // Whole: 0.51–1.51 s and 3.51–4.51 s (the stage changes cut the two between).
        assert_eq!(offline.len(), 2, "{offline:?}");
        let mut live = LiveMovements::new(u, 0.01, 10_000);
        let scored: Vec<MovementMetrics> = samples.iter().filter_map(|s| live.push(s)).collect();
        assert_eq!(scored, offline);
        assert_eq!(live.metrics(), offline.as_slice());
        // Kept no more than the movement under way.
        assert!(live.kept.len() <= 101, "{}", live.kept.len());
        // A movement longer than the limit is not scored; the ones after it are.
        let mut short = LiveMovements::new(u, 0.01, 50);
        let n = samples.iter().filter_map(|s| short.push(s)).count();
        assert_eq!(n, 0, "every half-cycle is 100 samples");
    }
}
