//! `tonus experiment seed000`: the tracking experiment of seed 000 on the simulator, over
//! several seeds, with the check of its four findings; `tonus experiment seed002`: seed 002's
//! reaches under its three damping cases, with the check of its finding.

use super::output::print_json;
use super::progress::Progress;
use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use control_core::procedures::experiment::{
    ExperimentConfig, GridRun, MECH_STIFFNESS_GRID_N_PER_M, NOT_WORSE_RATIO, SeedResult,
};
use serde::Serialize;
use std::process::ExitCode;

/// Which experiment.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Which {
    /// Seed 000: staged stiffness control, the 100 s tracking task (SPEC §3.6).
    Seed000,
    /// Seed 002: reaches under ζ = 0.65, ζ = 1.0 and the graded ζ (SPEC §3.8).
    Seed002,
}

/// Arguments of `tonus experiment`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct ExperimentArgs {
    /// The experiment to run.
    #[arg(value_enum)]
    pub which: Which,
    /// Number of seeds (virtual subjects), 1..=N.
    #[arg(long, default_value_t = 5, value_parser = super::args::bounded_count::<u64>("--seeds"))]
    pub seeds: u64,
    /// Length of each run, s (seed000; seed002's runs are ten trials each).
    #[arg(long, default_value_t = 100.0, value_parser = super::args::bounded("--duration"))]
    pub duration: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

const FINDINGS: [&str; 4] = [
    "no subject, passive: error falls as mechanical stiffness rises",
    "active subject, active: error rises with mechanical stiffness",
    "passive ≈ active-assistive < active; active-assistive not worse than passive by more than 1.5× in either direction",
    "force along the movement direction is largest in active-assistive",
];

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

/// `experiment --json`.
#[derive(Debug, Serialize)]
struct ExperimentJson<'a> {
    experiment: &'static str,
    seeds: u64,
    duration_secs: f64,
    /// How much worse than passive active-assistive may be and still count as "not worse".
    not_worse_ratio: f64,
    findings: Vec<FindingJson>,
    /// Every run of every seed, with its metrics.
    runs: Vec<RunJson<'a>>,
}

/// `experiment --json`: one run of the grid; the stage by its command-line name.
#[derive(Debug, Serialize)]
struct RunJson<'a> {
    patient: &'a str,
    stage: &'static str,
    mech_stiffness_n_per_m: f64,
    seed: u64,
    metrics: super::report::SegmentJson,
}

impl<'a> RunJson<'a> {
    fn of(r: &'a GridRun) -> Self {
        Self {
            patient: &r.patient,
            stage: r.stage.name(),
            mech_stiffness_n_per_m: r.mech_stiffness_n_per_m,
            seed: r.seed,
            metrics: super::report::SegmentJson::of(&r.metrics),
        }
    }
}

/// `experiment --json`: one finding of the seed and how many seeds it holds for.
#[derive(Debug, Serialize)]
struct FindingJson {
    /// 1 to 4.
    finding: usize,
    description: &'static str,
    seeds_holding: u64,
    /// Whether it holds for every seed.
    holds: bool,
}

/// Runs `tonus experiment`.
///
/// # Errors
/// When the seed count is zero or a run cannot start.
pub fn run(a: &ExperimentArgs) -> Result<ExitCode> {
    if a.seeds == 0 || a.seeds > 1000 {
        bail!("--seeds must be within 1..=1000, got {}", a.seeds);
    }
    if let Which::Seed002 = a.which {
        return run_seed002(a);
    }
    let mut cfg = ExperimentConfig::shipped()?;
    cfg.duration_secs = a.duration;
    let progress = Progress::new(a.seeds, "running seeds", a.json);
    let mut results = Vec::new();
    for seed in 1..=a.seeds {
        results.push(cfg.run_seed(seed)?);
        progress.set(seed);
    }
    progress.finish();
    let holds: Vec<u64> = (0..4).map(|i| results.iter().filter(|r| r.findings[i]).count() as u64).collect();
    if a.json {
        print_json(&ExperimentJson {
            experiment: "seed000",
            seeds: a.seeds,
            duration_secs: a.duration,
            not_worse_ratio: NOT_WORSE_RATIO,
            findings: FINDINGS
                .iter()
                .zip(&holds)
                .enumerate()
                .map(|(i, (d, h))| FindingJson {
                    finding: i + 1,
                    description: d,
                    seeds_holding: *h,
                    holds: *h == a.seeds,
                })
                .collect(),
            runs: results.iter().flat_map(|r| r.runs.iter()).map(RunJson::of).collect(),
        });
    } else {
        print_table(a, &results, &holds);
    }
    // A finding that does not hold on every seed is a failed experiment (exit 1).
    Ok(if holds.iter().all(|&h| h == a.seeds) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// The results as a Markdown table, mean ± s.d. over the seeds per cell, then the findings.
fn print_table(a: &ExperimentArgs, results: &[SeedResult], holds: &[u64]) {
    crate::outln!(
        "seed 000 tracking experiment, {} seeds × {} s, mean ± s.d. over seeds (mm, N)\n",
        a.seeds,
        a.duration
    );
    crate::outln!(
        "| patient | stage | mech N/m | distance mm | error movement mm | error cross mm | force movement N | force cross N |"
    );
    crate::outln!("|---|---|---|---|---|---|---|---|");
    let mut cells: Vec<(&str, &str, f64)> = Vec::new();
    for patient in ["none", "healthy"] {
        for stage in ["passive", "active-assistive", "active"] {
            for k in MECH_STIFFNESS_GRID_N_PER_M {
                cells.push((patient, stage, k));
            }
        }
    }
    for (patient, stage, k) in cells {
        let runs: Vec<&GridRun> = results
            .iter()
            .flat_map(|r| r.runs.iter())
            .filter(|g| g.patient == patient && g.stage.name() == stage && (g.mech_stiffness_n_per_m - k).abs() < 1e-9)
            .collect();
        let col = |f: &dyn Fn(&GridRun) -> f64| {
            let v: Vec<f64> = runs.iter().map(|g| f(g)).collect();
            let (m, s) = mean_sd(&v);
            format!("{m:.2} ± {s:.2}")
        };
        crate::outln!(
            "| {patient} | {stage} | {k} | {} | {} | {} | {} | {} |",
            col(&|g| g.metrics.mean_distance_m * 1e3),
            col(&|g| g.metrics.mean_abs_error_movement_m * 1e3),
            col(&|g| g.metrics.mean_abs_error_cross_m * 1e3),
            col(&|g| g.metrics.mean_abs_force_movement_n),
            col(&|g| g.metrics.mean_abs_force_cross_n),
        );
    }
    crate::outln!();
    for (i, (d, h)) in FINDINGS.iter().zip(holds).enumerate() {
        crate::outln!("finding {}: {} — holds for {h}/{} seeds", i + 1, d, a.seeds);
    }
}

/// `experiment seed002 --json`: one case over the seeds.
#[derive(Debug, Serialize)]
struct CaseJson {
    case: String,
    /// Means over the seeds of each seed's mean over its measured trials.
    t_v_secs_mean: Option<f64>,
    error_m_mean: Option<f64>,
    /// Standard deviations of the seeds' means.
    t_v_secs_sd_over_seeds: f64,
    error_m_sd_over_seeds: f64,
}

/// `experiment seed002 --json`: the finding.
#[derive(Debug, Serialize)]
struct Seed002Findings {
    /// The case with the shortest mean `t_v`, and the one with the smallest mean `E`.
    fastest: Option<String>,
    most_accurate: Option<String>,
    /// The seed's finding, part by part: ζ = 0.65 fastest, the graded ζ most accurate.
    fastest_is_zeta_0_65: bool,
    most_accurate_is_graded: bool,
    /// Seeds on which each part holds on its own.
    seeds_fastest_is_zeta_0_65: u64,
    seeds_most_accurate_is_graded: u64,
    /// Both parts, on the means.
    holds: bool,
}

#[derive(Debug, Serialize)]
struct Seed002Json<'a> {
    experiment: &'static str,
    seeds: u64,
    trials_per_case: u32,
    trials_measured: u32,
    cases: Vec<CaseJson>,
    findings: Seed002Findings,
    runs: &'a [control_core::procedures::reach_experiment::CaseRun],
}

/// Seed 002's experiment.
fn run_seed002(a: &ExperimentArgs) -> Result<ExitCode> {
    use control_core::procedures::reach_experiment::{CASES, ReachExperiment, TRIALS, WARM_UP_TRIALS};
    let e = ReachExperiment {
        robot: control_core::config::RobotConfig::simulator_default(),
        protocol: control_core::config::Protocol::seed000(),
        patient: control_core::config::PatientConfig::builtin("healthy")?,
    };
    let progress = Progress::new(a.seeds, "running seeds", a.json);
    let mut runs = Vec::new();
    for seed in 1..=a.seeds {
        for law in CASES {
            runs.push(e.run_case(law, seed)?);
        }
        progress.set(seed);
    }
    progress.finish();
    let cases = case_summaries(&runs);
    let findings = findings_of(&runs, a.seeds);
    let holds = findings.holds;
    if a.json {
        print_json(&Seed002Json {
            experiment: "seed002",
            seeds: a.seeds,
            trials_per_case: TRIALS,
            trials_measured: TRIALS - WARM_UP_TRIALS,
            cases,
            findings,
            runs: &runs,
        });
    } else {
        print_seed002(a.seeds, &cases, &findings);
    }
    // As for seed 000: a finding that does not hold is a failed experiment (exit 1).
    Ok(if holds { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// Each case's means over all `runs`, and their spread over the seeds.
fn case_summaries(runs: &[control_core::procedures::reach_experiment::CaseRun]) -> Vec<CaseJson> {
    use control_core::procedures::reach_experiment::{CASES, case_means};
    CASES
        .iter()
        .map(|law| {
            let name = law.name();
            let means = case_means(runs, &name);
            let (tv, err) = (means.t_v_secs, means.error_m);
            let per_seed = |f: fn(&control_core::session::metrics::ReachMetrics) -> Option<f64>| {
                let v: Vec<f64> = runs.iter().filter(|r| r.case == name).filter_map(|r| f(&r.metrics)).collect();
                if v.is_empty() { 0.0 } else { mean_sd(&v).1 }
            };
            let (tv_sd, err_sd) = (per_seed(|m| m.t_v_secs_mean), per_seed(|m| m.error_m_mean));
            CaseJson {
                case: name,
                t_v_secs_mean: tv,
                error_m_mean: err,
                t_v_secs_sd_over_seeds: tv_sd,
                error_m_sd_over_seeds: err_sd,
            }
        })
        .collect()
}

/// Seed 002's findings of `runs` over `seeds` seeds: the fastest case and the most accurate,
/// overall and seed by seed.
fn findings_of(runs: &[control_core::procedures::reach_experiment::CaseRun], seeds: u64) -> Seed002Findings {
    use control_core::procedures::reach_experiment::smallest;
    let fastest = smallest(runs, |m| m.t_v_secs);
    let most_accurate = smallest(runs, |m| m.error_m);
    let per_seed = |pick: fn(&control_core::procedures::reach_experiment::CaseMeans) -> Option<f64>, want: &str| {
        (1..=seeds)
            .filter(|&seed| {
                let mine: Vec<_> = runs.iter().filter(|r| r.seed == seed).cloned().collect();
                smallest(&mine, pick).as_deref() == Some(want)
            })
            .count() as u64
    };
    let fast_ok = fastest.as_deref() == Some("zeta_0.65");
    let accurate_ok = most_accurate.as_deref() == Some("graded");
    Seed002Findings {
        seeds_fastest_is_zeta_0_65: per_seed(|m| m.t_v_secs, "zeta_0.65"),
        seeds_most_accurate_is_graded: per_seed(|m| m.error_m, "graded"),
        fastest,
        most_accurate,
        fastest_is_zeta_0_65: fast_ok,
        most_accurate_is_graded: accurate_ok,
        holds: fast_ok && accurate_ok,
    }
}

/// Seed 002's experiment as a Markdown table and the finding.
fn print_seed002(seeds: u64, cases: &[CaseJson], findings: &Seed002Findings) {
    use control_core::procedures::reach_experiment::{TRIALS, WARM_UP_TRIALS};
    crate::outln!(
        "seed 002 reach experiment, healthy virtual patient, {} seeds × {TRIALS} trials per case (the last {} measured)\n",
        seeds,
        TRIALS - WARM_UP_TRIALS
    );
    crate::outln!("| case | t_v s | E mm |");
    crate::outln!("|---|---|---|");
    for c in cases {
        let f = |v: Option<f64>, k: f64, sd: f64, d: usize| {
            v.map_or_else(|| "-".to_owned(), |v| format!("{:.d$} ± {:.d$}", v * k, sd * k))
        };
        crate::outln!(
            "| {} | {} | {} |",
            c.case,
            f(c.t_v_secs_mean, 1.0, c.t_v_secs_sd_over_seeds, 3),
            f(c.error_m_mean, 1e3, c.error_m_sd_over_seeds, 2)
        );
    }
    crate::outln!();
    crate::outln!(
        "fastest: {} (seed 002: zeta_0.65) — {}; per seed {}/{}",
        findings.fastest.as_deref().unwrap_or("-"),
        if findings.fastest_is_zeta_0_65 { "holds" } else { "does not hold" },
        findings.seeds_fastest_is_zeta_0_65,
        seeds
    );
    crate::outln!(
        "most accurate: {} (seed 002: graded) — {}; per seed {}/{}",
        findings.most_accurate.as_deref().unwrap_or("-"),
        if findings.most_accurate_is_graded { "holds" } else { "does not hold" },
        findings.seeds_most_accurate_is_graded,
        seeds
    );
}
