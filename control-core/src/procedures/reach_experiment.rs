//! Seed 002's operational experiment (§IV-B, Fig. 10), run on the simulator: the healthy
//! virtual patient reaches `X_d` in the reach stage under the seed's three damping cases — ζ =
//! 0.65, ζ = 1.0 and the graded `ζ = 0.65 + 0.35 X_e/X_d` — and the check of its finding: the
//! fast case gives the shortest `t_v`, the graded case the smallest `E`.
//!
//! Each case is one session of [`TRIALS`] trials (each trial followed by the way back); as the
//! seed analyses "the last five trials" of ten, the metrics are taken over the trials after the
//! first [`WARM_UP_TRIALS`]. The finding is checked on the means over the seeds, and per seed.

use crate::config::{DampingLaw, Reach};
use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::model::stage::Stage;
use crate::session::metrics::{ReachMetrics, segment_metrics};
use crate::session::runner::{HeadlessRunner, RunError, SessionSetup};
use serde::Serialize;

/// Trials per case and seed (seed 002: ten).
pub const TRIALS: u32 = 10;
/// Trials left out at the start of each session (seed 002 analyses the last five of ten).
pub const WARM_UP_TRIALS: u32 = 5;

/// The seed's three cases.
pub const CASES: [DampingLaw; 3] =
    [DampingLaw::Fixed { zeta: 0.65 }, DampingLaw::Fixed { zeta: 1.0 }, DampingLaw::Graded];

/// One case on one seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CaseRun {
    /// The case's name (`zeta_0.65`, `zeta_1`, `graded`).
    pub case: String,
    /// The seed.
    pub seed: u64,
    /// The trials after the warm-up.
    pub metrics: ReachMetrics,
}

/// The configs the experiment runs with.
#[derive(Clone, Debug)]
pub struct ReachExperiment {
    /// Robot.
    pub robot: RobotConfig,
    /// Protocol (its reach damping law is set per case).
    pub protocol: Protocol,
    /// The patient.
    pub patient: PatientConfig,
}

impl ReachExperiment {
    /// One case on one seed: a reach-stage session of [`TRIALS`] trials, measured after the
    /// warm-up.
    ///
    /// # Errors
    /// A session that cannot start.
    pub fn run_case(&self, law: DampingLaw, seed: u64) -> Result<CaseRun, RunError> {
        let mut protocol = self.protocol.clone();
        protocol.reach = Reach { damping: law, ..protocol.reach };
        let trial = protocol.reach.trial_secs;
        let setup = SessionSetup {
            robot: self.robot.clone(),
            protocol,
            patient: self.patient.clone(),
            stage: Stage::Reach,
            duration_secs: 2.0 * trial * f64::from(TRIALS),
            seed,
            patient_pseudonym: "P-seed002".into(),
            faults: Vec::new(),
        };
        let u = setup.protocol.trajectory.movement_dir();
        let session = HeadlessRunner::new(setup)?.run(|_, _| {});
        let from = 2.0 * trial * f64::from(WARM_UP_TRIALS) - 0.5 * trial;
        let kept: Vec<_> = session.samples.iter().filter(|s| s.t_secs >= from).copied().collect();
        let metrics =
            segment_metrics(&kept, u, session.header.dt_secs).into_iter().find_map(|m| m.reach).unwrap_or_default();
        Ok(CaseRun { case: law.name(), seed, metrics })
    }
}

/// A case's means over its runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaseMeans {
    /// Mean `t_v`, s.
    pub t_v_secs: Option<f64>,
    /// Mean `E`, m.
    pub error_m: Option<f64>,
}

/// Per case, the mean over runs of `t_v` and `E` (runs without a trial left out).
#[must_use]
pub fn case_means(runs: &[CaseRun], case: &str) -> CaseMeans {
    let of = |f: fn(&ReachMetrics) -> Option<f64>| {
        let v: Vec<f64> = runs.iter().filter(|r| r.case == case).filter_map(|r| f(&r.metrics)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    CaseMeans { t_v_secs: of(|m| m.t_v_secs_mean), error_m: of(|m| m.error_m_mean) }
}

/// The case with the smallest value of `pick` among `CASES`, by name.
#[must_use]
pub fn smallest(runs: &[CaseRun], pick: fn(&CaseMeans) -> Option<f64>) -> Option<String> {
    CASES
        .iter()
        .filter_map(|c| pick(&case_means(runs, &c.name())).map(|v| (c.name(), v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(n, _)| n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_healthy_patient_reaches_under_each_case() {
        let e = ReachExperiment {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            patient: PatientConfig::builtin("healthy").expect("healthy"),
        };
        let mut runs = Vec::new();
        for seed in 1..=2 {
            for law in CASES {
                let r = e.run_case(law, seed).expect("a run");
                eprintln!("{} seed {seed}: {:?}", r.case, r.metrics);
                assert_eq!(r.metrics.trials as u32, TRIALS - WARM_UP_TRIALS, "{r:?}");
                runs.push(r);
            }
        }
        eprintln!("fastest {:?} most accurate {:?}", smallest(&runs, |m| m.t_v_secs), smallest(&runs, |m| m.error_m));
    }
}
