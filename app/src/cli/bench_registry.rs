//! `tonus bench registry`: opening a patient's progress from the index when the patient has
//! many sessions (target: 500 sessions in at most 200 ms). A scratch data folder gets one real
//! simulated session (two stages, an assessment-free file as the CLI records it) registered
//! under `--sessions` names and start times — the index rows are what `progress` reads, so the
//! files themselves need not be there — and `progress_of` (open the folder and the index, read
//! the patient's rows, build the progress with its trends) is timed.

use super::patient_progress::progress_of;
use crate::disk::registry::{DataFolder, Patient};
use anyhow::{Context, Result};
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

/// `bench registry --json`.
#[derive(Debug, Serialize)]
pub struct RegistryBenchJson {
    /// Sessions of the patient.
    pub sessions: usize,
    /// Times `progress` was opened.
    pub runs: usize,
    /// Median time to open it, ms.
    pub p50_ms: f64,
    /// Slowest, ms.
    pub max_ms: f64,
    /// The target, ms.
    pub target_ms: f64,
    /// Registering the sessions, s (one transaction each, as consoles do).
    pub register_secs: f64,
}

/// Runs the benchmark with `sessions` sessions and `runs` openings.
///
/// # Errors
/// When the scratch folder cannot be written.
pub fn bench_registry(sessions: usize, runs: usize, json: bool) -> Result<ExitCode> {
    let dir = std::env::temp_dir().join(format!("tonus-bench-registry-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let result = measure(&dir, sessions, runs);
    let _ = std::fs::remove_dir_all(&dir);
    let v = result?;
    if json {
        super::output::print_json(&v);
    } else {
        crate::outln!(
            "progress of a patient with {} sessions: p50 {:.1} ms, max {:.1} ms over {} runs (target ≤ {:.0} ms); registering them took {:.2} s",
            v.sessions,
            v.p50_ms,
            v.max_ms,
            v.runs,
            v.target_ms,
            v.register_secs
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn measure(dir: &std::path::Path, sessions: usize, runs: usize) -> Result<RegistryBenchJson> {
    let mut folder = DataFolder::open(dir)?;
    let p = Patient { pseudonym: "P-bench".into(), affected_side: None, notes: String::new(), created_unix_secs: 0 };
    folder.add_patient(&p)?;
    // One real session, 130 s in two stages (movements in the passive one).
    let setup = control_core::session::runner::SessionSetup {
        robot: control_core::config::RobotConfig::simulator_default(),
        protocol: control_core::config::Protocol::seed000(),
        patient: control_core::config::PatientConfig::builtin("healthy").context("healthy")?,
        stage: control_core::model::stage::Stage::Active,
        duration_secs: 130.0,
        seed: 1,
        patient_pseudonym: p.pseudonym.clone(),
        faults: Vec::new(),
    };
    let path = folder.claim_session_path(&p.pseudonym)?;
    let runner = control_core::session::runner::HeadlessRunner::new(setup).context("cannot start the simulation")?;
    let mut header = runner.header();
    header.started_unix_secs = Some(0);
    let mut file = crate::disk::files::SessionFile::create(&path, &header)?;
    let session = runner.run(|_, _| {});
    for s in &session.samples {
        file.push(s)?;
    }
    file.finish(&session.events, 0)?;
    let entry = folder.register(&path)?;
    let started = Instant::now();
    for i in 1..sessions {
        let mut e = entry.clone();
        e.file = format!("sessions/bench-{i:05}.session");
        e.started_unix_secs = i as u64 * 86_400;
        e.content_hash = format!("{i:064x}");
        folder.put_session(&e)?;
    }
    let register_secs = started.elapsed().as_secs_f64();
    drop(folder);
    let mut ms: Vec<f64> = Vec::with_capacity(runs);
    for _ in 0..runs {
        let t = Instant::now();
        let folder = DataFolder::open(dir)?;
        let progress = progress_of(&folder, &p.pseudonym)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        anyhow::ensure!(progress.sessions.len() == sessions, "the index holds {} sessions", progress.sessions.len());
    }
    ms.sort_by(f64::total_cmp);
    Ok(RegistryBenchJson {
        sessions,
        runs,
        p50_ms: ms[ms.len() / 2],
        max_ms: ms[ms.len() - 1],
        target_ms: 200.0,
        register_secs,
    })
}
