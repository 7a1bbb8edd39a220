//! Session metrics per stage segment (seed 000, Fig. 10-11).
//!
//! For each contiguous run of one stage: the mean distance between tip and target, the mean
//! absolute error along the movement direction and across it, and the mean absolute patient
//! force along each direction. Samples are labelled with the stage being moved to, so the
//! ramp of a stage change (1 s by default) counts in the new stage's segment. Samples taken
//! while the supervisor was tripped are no exercise and do not count; a segment's duration is
//! the time of the samples that do.
//!
//! A force-training segment also carries [`ForceTrainingMetrics`] (seed 001): when the hand's
//! position converged onto the path — the first time after which the error stays under the
//! protocol's `converged_error_m` for the rest of the segment — and, after it, the mean α, the
//! position RMSE, the RMSE of the seed's interaction force `F_r = Γ F_h + (I − Γ) F_d′` (its
//! eq. 13 right-hand side, what its Fig. 4c compares with `F_d′`) against `F_d′`, and the RMSE
//! of the patient's force `F_h` against the desired force `F_d`. Computed one sample at a time:
//! the sums after convergence restart whenever the error goes over the threshold.
//!
//! A reach segment carries [`ReachMetrics`] (seed 002): a trial begins when the target jumps
//! forward along the movement direction (the way back, a jump backward, is no trial); the
//! movement is the first run of samples moving toward the goal (velocity above zero) that goes
//! faster than [`REACH_MOVING_M_PER_S`] — slower runs are the hand's small drift before it — and
//! its onset the run's first sample; `t_v` is the time from the onset to the first sample after
//! it whose velocity toward the goal is zero or less (seed 002: "the first time when the velocity
//! becomes zero after starting the motion"), and `E = |X_d − X_e(t_v)|`, `X_e` the hand's
//! distance from where the trial began along the way to the goal. A trial whose velocity does
//! not return to zero before the target moves again is not counted.

use crate::model::math::{Vec2, Vec2Ext};
use crate::model::stage::Stage;
use crate::session::{SafetyState, Sample};
use serde::{Deserialize, Serialize};

/// Metrics of one stage segment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SegmentMetrics {
    /// Stage of the segment.
    pub stage: Stage,
    /// Start time, s.
    pub start_secs: f64,
    /// Duration, s.
    pub duration_secs: f64,
    /// Mean |tip − target|, m.
    pub mean_distance_m: f64,
    /// Mean |error · movement direction|, m.
    pub mean_abs_error_movement_m: f64,
    /// Mean |error · cross direction|, m.
    pub mean_abs_error_cross_m: f64,
    /// Mean |force · movement direction|, N.
    pub mean_abs_force_movement_n: f64,
    /// Mean |force · cross direction|, N.
    pub mean_abs_force_cross_n: f64,
    /// Number of samples.
    pub samples: usize,
    /// Force training only: convergence, α and the force and position errors after it.
    #[serde(default)]
    pub force_training: Option<ForceTrainingMetrics>,
    /// Reach only: the trials' `t_v` and `E`.
    #[serde(default)]
    pub reach: Option<ReachMetrics>,
}

/// The velocity toward the goal that tells a reach from the hand's drift before it, m/s (a
/// healthy 50 mm reach peaks at some 170 mm/s; the drift stays within ±10 mm/s).
pub const REACH_MOVING_M_PER_S: f64 = 0.05;

/// What a reach segment adds (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReachMetrics {
    /// Trials counted.
    pub trials: usize,
    /// Mean `t_v`, s (`None` without a trial).
    pub t_v_secs_mean: Option<f64>,
    /// Mean `E`, m.
    pub error_m_mean: Option<f64>,
    /// Sample standard deviation of `t_v`, s (`None` with fewer than two trials).
    pub t_v_secs_sd: Option<f64>,
    /// Sample standard deviation of `E`, m.
    pub error_m_sd: Option<f64>,
}

/// A reach trial under way.
#[derive(Clone, Copy, Debug)]
struct ReachTrial {
    origin_m: Vec2,
    /// Unit vector from the origin to the goal.
    dir: Vec2,
    distance_m: f64,
    /// The first sample of the present run toward the goal.
    run_from_secs: Option<f64>,
    onset_secs: Option<f64>,
    done: bool,
}

/// The running sums of a reach segment.
#[derive(Clone, Copy, Debug, Default)]
struct ReachAcc {
    u: Vec2,
    last_target_m: Option<Vec2>,
    trial: Option<ReachTrial>,
    n: usize,
    tv: f64,
    tv2: f64,
    e: f64,
    e2: f64,
}

impl ReachAcc {
    fn new(u: Vec2) -> Self {
        Self { u, ..Self::default() }
    }

    fn add(&mut self, s: &Sample) {
        if let Some(last) = self.last_target_m
            && (s.target_m - last).norm() > 1e-6
        {
            let jump = s.target_m - last;
            let d = jump.norm();
            self.trial = (jump.dot(&self.u) > 0.0).then(|| ReachTrial {
                origin_m: last,
                dir: jump * (1.0 / d),
                distance_m: d,
                run_from_secs: None,
                onset_secs: None,
                done: false,
            });
        }
        self.last_target_m = Some(s.target_m);
        let Some(trial) = self.trial.as_mut().filter(|t| !t.done) else { return };
        let v = s.tip_velocity_m_per_s.dot(&trial.dir);
        match trial.onset_secs {
            None => {
                trial.run_from_secs = if v > 0.0 { trial.run_from_secs.or(Some(s.t_secs)) } else { None };
                if v > REACH_MOVING_M_PER_S {
                    trial.onset_secs = trial.run_from_secs;
                }
            }
            Some(onset) if v <= 0.0 => {
                let tv = s.t_secs - onset;
                let e = (trial.distance_m - (s.tip_m - trial.origin_m).dot(&trial.dir)).abs();
                trial.done = true;
                self.n += 1;
                self.tv += tv;
                self.tv2 += tv * tv;
                self.e += e;
                self.e2 += e * e;
            }
            _ => {}
        }
    }

    fn finish(&self) -> ReachMetrics {
        let n = self.n as f64;
        let mean = |sum: f64| (self.n > 0).then(|| sum / n);
        let sd = |sum: f64, sum2: f64| {
            (self.n > 1).then(|| (sum2.mul_add(n, -(sum * sum)) / (n * (n - 1.0))).max(0.0).sqrt())
        };
        ReachMetrics {
            trials: self.n,
            t_v_secs_mean: mean(self.tv),
            error_m_mean: mean(self.e),
            t_v_secs_sd: sd(self.tv, self.tv2),
            error_m_sd: sd(self.e, self.e2),
        }
    }
}

/// What a force-training segment adds (see the module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ForceTrainingMetrics {
    /// Time from the segment's start until the position error stays under the threshold, s
    /// (`None`: it never did to the end).
    pub position_converged_secs: Option<f64>,
    /// The threshold used, m.
    pub converged_error_m: f64,
    /// The smallest α (either axis) in the segment.
    pub alpha_min: f64,
    /// Mean α (both axes) after convergence.
    pub alpha_mean_after_convergence: Option<f64>,
    /// RMS of `|F_r − F_d′|` after convergence, N.
    pub force_rmse_n: Option<f64>,
    /// RMS of `|tip − target|` after convergence, m.
    pub position_rmse_m: Option<f64>,
    /// RMS of `|F_h − F_d|` after convergence: how well the patient produced the desired
    /// force, N.
    pub patient_force_rmse_n: Option<f64>,
}

/// The running sums of a force-training segment.
#[derive(Clone, Copy, Debug, Default)]
struct HybridAcc {
    threshold_m: f64,
    dt_secs: f64,
    alpha_min: f64,
    /// Time of the last sample over the threshold (`None`: none yet).
    last_over_secs: Option<f64>,
    /// The sums since then.
    after: AfterConvergence,
}

/// Sums over the samples since the last one over the threshold: their number, α,
/// `|F_r − F_d′|²`, `|e|²`, `|F_h − F_d|²`.
#[derive(Clone, Copy, Debug, Default)]
struct AfterConvergence {
    n: usize,
    alpha: f64,
    fr2: f64,
    e2: f64,
    fh2: f64,
}

impl HybridAcc {
    fn new(threshold_m: f64, dt_secs: f64) -> Self {
        Self { threshold_m, dt_secs, alpha_min: f64::INFINITY, ..Self::default() }
    }

    fn add(&mut self, s: &Sample) {
        let e = (s.tip_m - s.target_m).norm();
        self.alpha_min = self.alpha_min.min(s.alpha.x.min(s.alpha.y));
        if e >= self.threshold_m || e.is_nan() {
            // Over the threshold (or not a number): convergence, if any, comes later.
            self.last_over_secs = Some(s.t_secs);
            self.after = AfterConvergence::default();
            return;
        }
        let (a, fh, fr) = (s.alpha, s.force_n, s.force_reference_n);
        // F_r − F_d′ = Γ F_h + (I − Γ) F_d′ − F_d′ = Γ (F_h − F_d′).
        let d = fh - fr;
        let gap = Vec2::new(a.x * d.x, a.y * d.y);
        let sums = &mut self.after;
        sums.n += 1;
        sums.alpha += 0.5 * (a.x + a.y);
        sums.fr2 += gap.norm_squared();
        sums.e2 += e * e;
        sums.fh2 += (fh - s.desired_force_n).norm_squared();
    }

    fn finish(&self, start_secs: f64) -> ForceTrainingMetrics {
        let sums = self.after;
        let converged = sums.n > 0;
        let k = 1.0 / sums.n.max(1) as f64;
        let after = |v: f64| converged.then_some(v);
        ForceTrainingMetrics {
            position_converged_secs: after(self.last_over_secs.map_or(0.0, |t| t + self.dt_secs - start_secs)),
            converged_error_m: self.threshold_m,
            alpha_min: if self.alpha_min.is_finite() { self.alpha_min } else { 0.0 },
            alpha_mean_after_convergence: after(sums.alpha * k),
            force_rmse_n: after((sums.fr2 * k).sqrt()),
            position_rmse_m: after((sums.e2 * k).sqrt()),
            patient_force_rmse_n: after((sums.fh2 * k).sqrt()),
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Acc {
    n: usize,
    dist: f64,
    em: f64,
    ec: f64,
    fm: f64,
    fc: f64,
    hybrid: Option<HybridAcc>,
    reach: Option<ReachAcc>,
}

impl Acc {
    fn add(&mut self, s: &Sample, u: Vec2, n: Vec2) {
        if let Some(h) = &mut self.hybrid {
            h.add(s);
        }
        if let Some(r) = &mut self.reach {
            r.add(s);
        }
        let e = s.tip_m - s.target_m;
        self.n += 1;
        self.dist += e.norm();
        self.em += e.dot(&u).abs();
        self.ec += e.dot(&n).abs();
        self.fm += s.force_n.dot(&u).abs();
        self.fc += s.force_n.dot(&n).abs();
    }

    fn finish(&self, stage: Stage, start_secs: f64, duration_secs: f64) -> SegmentMetrics {
        let k = 1.0 / self.n.max(1) as f64;
        SegmentMetrics {
            stage,
            start_secs,
            duration_secs,
            mean_distance_m: self.dist * k,
            mean_abs_error_movement_m: self.em * k,
            mean_abs_error_cross_m: self.ec * k,
            mean_abs_force_movement_n: self.fm * k,
            mean_abs_force_cross_n: self.fc * k,
            samples: self.n,
            force_training: self.hybrid.map(|h| h.finish(start_secs)),
            reach: self.reach.map(|r| r.finish()),
        }
    }
}

/// Metrics for each contiguous stage segment of `samples`; `movement_dir` is the unit vector
/// of the movement direction, `dt_secs` the sample period.
#[must_use]
pub fn segment_metrics(samples: &[Sample], movement_dir: Vec2, dt_secs: f64) -> Vec<SegmentMetrics> {
    segment_metrics_within(samples, movement_dir, dt_secs, crate::config::ForceTraining::seed001().converged_error_m)
}

/// [`segment_metrics`] with force training's convergence threshold `converged_error_m`.
#[must_use]
pub fn segment_metrics_within(
    samples: &[Sample],
    movement_dir: Vec2,
    dt_secs: f64,
    converged_error_m: f64,
) -> Vec<SegmentMetrics> {
    let mut t = SegmentTracker::new(movement_dir, dt_secs).converged_within(converged_error_m);
    for s in samples {
        t.push(s);
    }
    t.segments()
}

/// The same metrics, kept up to date one sample at a time (the live console).
#[derive(Clone, Debug, Default)]
pub struct SegmentTracker {
    u: Vec2,
    dt_secs: f64,
    converged_error_m: f64,
    done: Vec<SegmentMetrics>,
    current: Option<(Stage, f64, f64, Acc)>,
}

impl SegmentTracker {
    /// A tracker for a path along `movement_dir` sampled every `dt_secs`; force training's
    /// convergence threshold is the seed-001 protocol's until [`SegmentTracker::converged_within`].
    #[must_use]
    pub fn new(movement_dir: Vec2, dt_secs: f64) -> Self {
        let converged_error_m = crate::config::ForceTraining::seed001().converged_error_m;
        Self { u: movement_dir, dt_secs, converged_error_m, done: Vec::new(), current: None }
    }

    /// The tracker with force training's convergence threshold `m` (the protocol's
    /// `force_training.converged_error_m`).
    #[must_use]
    pub const fn converged_within(mut self, m: f64) -> Self {
        self.converged_error_m = m;
        self
    }

    /// Adds a sample; a new stage starts a new segment. A tripped sample is left out.
    pub fn push(&mut self, s: &Sample) {
        if s.safety == SafetyState::Tripped {
            return;
        }
        match &mut self.current {
            Some((stage, _, last, acc)) if *stage == s.stage => {
                *last = s.t_secs;
                acc.add(s, self.u, self.u.perp_ccw());
            }
            _ => {
                if let Some((stage, start, _, acc)) = self.current.take() {
                    self.done.push(acc.finish(stage, start, acc.n as f64 * self.dt_secs));
                }
                let hybrid =
                    (s.stage == Stage::ForceTraining).then(|| HybridAcc::new(self.converged_error_m, self.dt_secs));
                let reach = (s.stage == Stage::Reach).then(|| ReachAcc::new(self.u));
                let mut acc = Acc { hybrid, reach, ..Acc::default() };
                acc.add(s, self.u, self.u.perp_ccw());
                self.current = Some((s.stage, s.t_secs, s.t_secs, acc));
            }
        }
    }

    /// Every segment so far, the running one last.
    #[must_use]
    pub fn segments(&self) -> Vec<SegmentMetrics> {
        let mut out = self.done.clone();
        if let Some((stage, start, _, acc)) = &self.current {
            out.push(acc.finish(*stage, *start, acc.n as f64 * self.dt_secs));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_trials_time_the_movement_and_measure_where_it_stopped() {
        // Samples 10 ms apart along x; the start at 0, the goal 50 mm on. A trial from t0: the
        // target jumps at t0 + 0.1, the hand moves at 0.1 m/s from t0 + 0.2 (the onset), and
        // stops at t0 + 0.6 with its velocity −1 mm/s, 47 mm on: t_v = 0.4 s, E = 3 mm. Then
        // the target jumps back (no trial), and a second trial the same from 2 s.
        let (start, goal) = (Vec2::new(0.0, 0.0), Vec2::new(0.05, 0.0));
        let sample = |i: u32| {
            let t = f64::from(i) * 0.01;
            let local = t % 2.0;
            let target = if (0.1..1.0).contains(&local) { goal } else { start };
            let (v, x) = match local {
                l if l < 0.2 => (0.0, 0.0),
                l if l < 0.6 - 1e-9 => (0.1, 0.1 * (l - 0.2)),
                l if l < 1.0 => (-0.001, 0.047),
                _ => (0.0, 0.0),
            };
            Sample {
                t_secs: t,
                stage: Stage::Reach,
                target_m: target,
                tip_m: Vec2::new(x, 0.0),
                tip_velocity_m_per_s: Vec2::new(v, 0.0),
                ..Sample::default()
            }
        };
        let samples: Vec<Sample> = (0..400).map(sample).collect();
        let m = segment_metrics(&samples, Vec2::new(1.0, 0.0), 0.01);
        let r = m[0].reach.expect("a reach segment");
        assert_eq!(r.trials, 2);
        assert!((r.t_v_secs_mean.expect("t_v") - 0.4).abs() < 1e-9, "{r:?}");
        assert!((r.error_m_mean.expect("E") - 0.003).abs() < 1e-9, "{r:?}");
        assert!(r.t_v_secs_sd.expect("sd") < 1e-6);
        // Another stage has none; a reach that never stops is not counted.
        assert!(segment_metrics(&samples[..50], Vec2::new(1.0, 0.0), 0.01)[0].reach.expect("reach").trials == 0);
        let passive: Vec<Sample> = samples.iter().map(|s| Sample { stage: Stage::Passive, ..*s }).collect();
        assert!(segment_metrics(&passive, Vec2::new(1.0, 0.0), 0.01)[0].reach.is_none());
    }

    #[test]
    fn tripped_samples_are_no_exercise() {
        let mk = |t: f64, safety| Sample {
            t_secs: t,
            stage: Stage::Resistive,
            safety,
            tip_m: Vec2::new(0.0, 0.01),
            ..Sample::default()
        };
        // 2 s exercised, 3 s tripped (the arm far off), 1 s exercised again after the reset.
        let mut samples: Vec<Sample> = (0..2000).map(|i| mk(f64::from(i) * 0.001, SafetyState::Ok)).collect();
        samples.extend(
            (2000..5000)
                .map(|i| Sample { tip_m: Vec2::new(0.0, 0.5), ..mk(f64::from(i) * 0.001, SafetyState::Tripped) }),
        );
        samples.extend((5000..6000).map(|i| mk(f64::from(i) * 0.001, SafetyState::Ok)));
        let m = segment_metrics(&samples, Vec2::new(0.0, 1.0), 0.001);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].samples, 3000);
        assert!((m[0].duration_secs - 3.0).abs() < 1e-9, "{}", m[0].duration_secs);
        assert!((m[0].mean_distance_m - 0.01).abs() < 1e-12, "{}", m[0].mean_distance_m);
    }

    #[test]
    fn worked_segment() {
        // Two passive samples with errors (3, 4) mm and (0, −2) mm, forces (1, −2) and (−3, 0) N,
        // then one active sample. Movement along y.
        let mk =
            |t: f64, stage, e: Vec2, f: Vec2| Sample { t_secs: t, stage, tip_m: e, force_n: f, ..Sample::default() };
        let s = [
            mk(0.0, Stage::Passive, Vec2::new(0.003, 0.004), Vec2::new(1.0, -2.0)),
            mk(0.001, Stage::Passive, Vec2::new(0.0, -0.002), Vec2::new(-3.0, 0.0)),
            mk(0.002, Stage::Active, Vec2::zeros(), Vec2::zeros()),
        ];
        let m = segment_metrics(&s, Vec2::new(0.0, 1.0), 0.001);
        assert_eq!(m.len(), 2);
        let p = m[0];
        assert!((p.mean_distance_m - 0.0035).abs() < 1e-12); // (5 + 2) / 2 mm
        assert!((p.mean_abs_error_movement_m - 0.003).abs() < 1e-12); // (4 + 2) / 2
        assert!((p.mean_abs_error_cross_m - 0.0015).abs() < 1e-12); // (3 + 0) / 2
        assert!((p.mean_abs_force_movement_n - 1.0).abs() < 1e-12); // (2 + 0) / 2
        assert!((p.mean_abs_force_cross_n - 2.0).abs() < 1e-12); // (1 + 3) / 2
        assert!((p.duration_secs - 0.002).abs() < 1e-12);
        assert_eq!(m[1].stage, Stage::Active);
        assert!(p.force_training.is_none());
    }

    #[test]
    fn force_training_convergence_and_errors_after_it() {
        // 10 ms samples: errors 50, 40, 20 mm (the 40 mm one is the last over 30 mm), then
        // 10 mm and 0 with α (0.1, 0.3) and (0.05, 0.05), F_h (10, 0) N, F_d′ (4, 0) N,
        // F_d (10, 3) N. Converged at 0.02 + 0.01 s; after it 3 samples (20, 10, 0 mm):
        // position RMSE √((4 + 1 + 0)/3 · 1e-4) m; α mean (0.2 + 0.2 + 0.05)/3 — the first of
        // them is the 20 mm one with α (0.1, 0.3); F_r − F_d′ = Γ (F_h − F_d′) = (0.6, 0) N,
        // (0.6, 0), (0.3, 0) → RMSE √((0.36 + 0.36 + 0.09)/3); F_h − F_d = (0, −3) → 3 N.
        let mk = |i: u32, e_mm: f64, a: Vec2| Sample {
            t_secs: f64::from(i) * 0.01,
            stage: Stage::ForceTraining,
            tip_m: Vec2::new(e_mm * 1e-3, 0.0),
            alpha: a,
            force_n: Vec2::new(10.0, 0.0),
            force_reference_n: Vec2::new(4.0, 0.0),
            desired_force_n: Vec2::new(10.0, 3.0),
            ..Sample::default()
        };
        let s = [
            mk(0, 50.0, Vec2::new(0.5, 0.5)),
            mk(1, 20.0, Vec2::new(0.2, 0.2)),
            mk(2, 40.0, Vec2::new(0.4, 0.04)),
            mk(3, 20.0, Vec2::new(0.1, 0.3)),
            mk(4, 10.0, Vec2::new(0.1, 0.3)),
            mk(5, 0.0, Vec2::new(0.05, 0.05)),
        ];
        let m = segment_metrics_within(&s, Vec2::new(0.0, 1.0), 0.01, 0.03)[0].force_training.expect("force training");
        assert!((m.position_converged_secs.expect("converged") - 0.03).abs() < 1e-12, "{m:?}");
        assert!((m.alpha_min - 0.04).abs() < 1e-12);
        assert!((m.alpha_mean_after_convergence.expect("α") - 0.45 / 3.0).abs() < 1e-12, "{m:?}");
        assert!((m.position_rmse_m.expect("e") - (5e-4_f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((m.force_rmse_n.expect("F_r") - (0.81_f64 / 3.0).sqrt()).abs() < 1e-12, "{m:?}");
        assert!((m.patient_force_rmse_n.expect("F_h") - 3.0).abs() < 1e-12);
        // Ending over the threshold: never converged, nothing after it.
        let never = segment_metrics_within(&s[..3], Vec2::new(0.0, 1.0), 0.01, 0.03)[0].force_training.expect("ft");
        assert_eq!((never.position_converged_secs, never.force_rmse_n), (None, None));
    }
}
