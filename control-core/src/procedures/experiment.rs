//! The tracking experiment of seed 000 (§III, Fig. 7–11), run on the simulator, and the check
//! of its four conclusions (SPEC §3.6):
//!
//! 1. no subject, passive: tracking improves as the mechanical stiffness rises;
//! 2. active subject, active stage: a higher mechanical stiffness obstructs the movement (the
//!    error rises);
//! 3. the error rises as assistance falls: passive ≈ active-assistive < active, and
//!    active-assistive is not significantly worse than passive in either direction;
//! 4. the mean force along the movement direction is largest in active-assistive.
//!
//! "Not significantly worse" is made exact here: in each direction the active-assistive mean
//! error is at most 1.5 × the passive one (the seed's five subjects could not resolve a smaller
//! difference). Every check is made per seed, not on averages.

use crate::config::{PatientConfig, Protocol, RobotConfig};
use crate::model::stage::Stage;
use crate::session::metrics::{SegmentMetrics, segment_metrics};
use crate::session::runner::{HeadlessRunner, RunError, SessionSetup};
use serde::Serialize;

/// The mechanical stiffnesses of the grid, N/m (the seed's 83 N/m with one lower, one higher).
pub const MECH_STIFFNESS_GRID_N_PER_M: [f64; 3] = [40.0, 83.0, 160.0];
/// "Not significantly worse": the largest ratio of active-assistive to passive error.
pub const NOT_WORSE_RATIO: f64 = 1.5;

/// One run of the grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GridRun {
    /// Virtual patient name.
    pub patient: String,
    /// Stage.
    pub stage: Stage,
    /// Mechanical stiffness, N/m.
    pub mech_stiffness_n_per_m: f64,
    /// Seed.
    pub seed: u64,
    /// Metrics of the run (one segment).
    pub metrics: SegmentMetrics,
}

/// Everything the four findings need for one seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// Runs: each patient × stage × mechanical stiffness.
    pub runs: Vec<GridRun>,
    /// Whether findings 1–4 hold for this seed.
    pub findings: [bool; 4],
}

/// The configs the experiment runs with.
#[derive(Clone, Debug)]
pub struct ExperimentConfig {
    /// Robot.
    pub robot: RobotConfig,
    /// Protocol (its mechanical stiffness is overridden by the grid).
    pub protocol: Protocol,
    /// The "no subject" patient.
    pub none: PatientConfig,
    /// The "healthy subject" patient.
    pub healthy: PatientConfig,
    /// Length of each run, s (the seed: 100 s).
    pub duration_secs: f64,
}

impl ExperimentConfig {
    /// The shipped configs and the seed's 100 s runs.
    ///
    /// # Errors
    /// Never for the shipped configs; kept fallible for custom ones.
    pub fn shipped() -> Result<Self, crate::config::ConfigError> {
        Ok(Self {
            robot: RobotConfig::simulator_default(),
            protocol: Protocol::seed000(),
            none: PatientConfig::builtin("none")?,
            healthy: PatientConfig::builtin("healthy")?,
            duration_secs: 100.0,
        })
    }

    fn run(&self, patient: &PatientConfig, stage: Stage, mech: f64, seed: u64) -> Result<GridRun, RunError> {
        let mut protocol = self.protocol.clone();
        protocol.mech_stiffness_n_per_m = mech;
        let dir = protocol.trajectory.movement_dir();
        let setup = SessionSetup {
            robot: self.robot.clone(),
            protocol,
            patient: patient.clone(),
            stage,
            duration_secs: self.duration_secs,
            seed,
            patient_pseudonym: "experiment".into(),
            faults: Vec::new(),
        };
        let runner = HeadlessRunner::new(setup)?;
        let session = runner.run(|_, _| {});
        if let Some(detail) = session.events.iter().find_map(|e| match &e.kind {
            crate::session::EventKind::Trip { cause, detail } => Some(format!("{cause}: {detail}")),
            _ => None,
        }) {
            return Err(RunError::Tripped(detail));
        }
        let metrics = segment_metrics(&session.samples, dir, session.header.dt_secs)[0];
        Ok(GridRun { patient: patient.name.clone(), stage, mech_stiffness_n_per_m: mech, seed, metrics })
    }

    /// Runs the grid for one seed — both patients, the three stages of Table I, the three
    /// mechanical stiffnesses — and checks the findings.
    ///
    /// # Errors
    /// [`RunError`] when the configs do not allow a run.
    pub fn run_seed(&self, seed: u64) -> Result<SeedResult, RunError> {
        let mut runs = Vec::with_capacity(18);
        for patient in [&self.none, &self.healthy] {
            for stage in [Stage::Passive, Stage::ActiveAssistive, Stage::Active] {
                for k in MECH_STIFFNESS_GRID_N_PER_M {
                    runs.push(self.run(patient, stage, k, seed)?);
                }
            }
        }
        let cell = |patient: &PatientConfig, stage: Stage, i: usize| {
            runs.iter()
                .find(|r| {
                    r.patient == patient.name
                        && r.stage == stage
                        && r.mech_stiffness_n_per_m.total_cmp(&MECH_STIFFNESS_GRID_N_PER_M[i]).is_eq()
                })
                .map(|r| r.metrics)
                .unwrap_or_default()
        };
        let none = [0, 1, 2].map(|i| cell(&self.none, Stage::Passive, i));
        let active = [0, 1, 2].map(|i| cell(&self.healthy, Stage::Active, i));
        let passive = cell(&self.healthy, Stage::Passive, 1);
        let assisted = cell(&self.healthy, Stage::ActiveAssistive, 1);
        let findings = check_findings(&none, &active, &passive, &assisted);
        Ok(SeedResult { seed, runs, findings })
    }
}

/// The four findings from the metrics of one seed: `none` and `active` at the three
/// mechanical stiffnesses of the grid (rising), `passive` and `assisted` (healthy) at 83 N/m.
#[must_use]
pub fn check_findings(
    none: &[SegmentMetrics; 3],
    active: &[SegmentMetrics; 3],
    passive: &SegmentMetrics,
    assisted: &SegmentMetrics,
) -> [bool; 4] {
    let d = |m: &SegmentMetrics| m.mean_distance_m;
    let (p, aa, a) = (passive, assisted, &active[1]);
    [
        none.windows(2).all(|w| d(&w[0]) > d(&w[1])),
        active.windows(2).all(|w| d(&w[0]) < d(&w[1])),
        d(p) < d(a)
            && d(aa) < d(a)
            && aa.mean_abs_error_movement_m <= NOT_WORSE_RATIO * p.mean_abs_error_movement_m
            && aa.mean_abs_error_cross_m <= NOT_WORSE_RATIO * p.mean_abs_error_cross_m,
        aa.mean_abs_force_movement_n > p.mean_abs_force_movement_n
            && aa.mean_abs_force_movement_n > a.mean_abs_force_movement_n,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(dist_mm: f64, move_mm: f64, cross_mm: f64, force_move_n: f64) -> SegmentMetrics {
        SegmentMetrics {
            stage: Stage::Passive,
            start_secs: 0.0,
            duration_secs: 100.0,
            mean_distance_m: dist_mm * 1e-3,
            mean_abs_error_movement_m: move_mm * 1e-3,
            mean_abs_error_cross_m: cross_mm * 1e-3,
            mean_abs_force_movement_n: force_move_n,
            mean_abs_force_cross_n: 0.0,
            samples: 100_000,
            force_training: None,
            reach: None,
        }
    }

    #[test]
    fn the_checks_hold_and_fail_on_hand_made_metrics() {
        let none = [m(1.0, 0.8, 0.6, 0.0), m(0.9, 0.7, 0.5, 0.0), m(0.8, 0.6, 0.4, 0.0)];
        let active = [m(1.6, 1.4, 0.5, 1.8), m(1.7, 1.5, 0.5, 2.0), m(1.8, 1.6, 0.5, 2.1)];
        let passive = m(0.7, 0.5, 0.4, 0.2);
        let assisted = m(0.8, 0.6, 0.4, 2.1);
        assert_eq!(check_findings(&none, &active, &passive, &assisted), [true; 4]);
        // 1: stiffer robot tracks worse with no subject.
        let bad_none = [none[0], none[2], none[1]];
        assert!(!check_findings(&bad_none, &active, &passive, &assisted)[0]);
        // 2: active error falls with stiffness.
        let bad_active = [active[2], active[1], active[0]];
        assert!(!check_findings(&none, &bad_active, &passive, &assisted)[1]);
        // 3: active-assistive 1.6× worse than passive along the path.
        assert!(!check_findings(&none, &active, &passive, &m(0.9, 0.8, 0.4, 2.1))[2]);
        // 3: active better than passive.
        assert!(!check_findings(&none, &active, &m(1.75, 0.5, 0.4, 0.2), &assisted)[2]);
        // 4: active pushes harder along the path than active-assistive.
        assert!(!check_findings(&none, &active, &passive, &m(0.8, 0.6, 0.4, 1.9))[3]);
    }

    #[test]
    fn a_short_grid_runs_and_reports_every_cell() {
        let mut cfg = ExperimentConfig::shipped().expect("configs");
        cfg.duration_secs = 2.0;
        let r = cfg.run_seed(1).expect("runs");
        assert_eq!(r.runs.len(), 18);
        assert!(r.runs.iter().all(|g| g.metrics.samples == 2000));
    }
}
