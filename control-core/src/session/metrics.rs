//! Session metrics per stage segment (seed 000, Fig. 10-11).
//!
//! For each contiguous run of one stage: the mean distance between tip and target, the mean
//! absolute error along the movement direction and across it, and the mean absolute patient
//! force along each direction. Samples are labelled with the stage being moved to, so the
//! ramp of a stage change (1 s by default) counts in the new stage's segment. Samples taken
//! while the supervisor was tripped are no exercise and do not count; a segment's duration is
//! the time of the samples that do.

use crate::control::stage::Stage;
use crate::model::math::{Vec2, Vec2Ext};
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
}

#[derive(Clone, Copy, Debug, Default)]
struct Acc {
    n: usize,
    dist: f64,
    em: f64,
    ec: f64,
    fm: f64,
    fc: f64,
}

impl Acc {
    fn add(&mut self, s: &Sample, u: Vec2, n: Vec2) {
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
        }
    }
}

/// Metrics for each contiguous stage segment of `samples`; `movement_dir` is the unit vector
/// of the movement direction, `dt_secs` the sample period.
#[must_use]
pub fn segment_metrics(samples: &[Sample], movement_dir: Vec2, dt_secs: f64) -> Vec<SegmentMetrics> {
    let mut t = SegmentTracker::new(movement_dir, dt_secs);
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
    done: Vec<SegmentMetrics>,
    current: Option<(Stage, f64, f64, Acc)>,
}

impl SegmentTracker {
    /// A tracker for a path along `movement_dir` sampled every `dt_secs`.
    #[must_use]
    pub fn new(movement_dir: Vec2, dt_secs: f64) -> Self {
        Self { u: movement_dir, dt_secs, done: Vec::new(), current: None }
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
                let mut acc = Acc::default();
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
    }
}
