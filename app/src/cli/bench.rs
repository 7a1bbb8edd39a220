//! `tonus bench loop`: the jitter benchmark. In one run it alternates, round by round, a bare
//! reference loop (the control loop's own pacing — sleep to just before each deadline, spin the
//! rest — doing nothing) and the real control loop over the simulator, first alone and then with
//! a busy load on the other core, and prints both period-error distributions. Both run on the
//! same named thread with the same priority, so the difference between them is the tick.

use super::bench_record::{RecordBenchArgs, bench_record};
use super::scratch::Scratch;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use control_core::config::{PatientConfig, Protocol};
use control_core::model::stage::Stage;
use control_core::runtime::{LoopChannels, LoopStats, MonotonicClock, Priority, request_realtime_priority, run_bare};
use control_core::session::runner::SessionSetup;
use crossbeam_channel::bounded;
use serde::Serialize;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Arguments of `tonus bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    pub what: BenchWhat,
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchWhat {
    /// Loop jitter: bare reference loop vs the control loop, alone and with a busy core.
    Loop(LoopBenchArgs),
    /// Console frame time with 60 s of 1 kHz traces, and telemetry lag in a live session.
    Gui(GuiBenchArgs),
    /// Session file size per tick and `report` time on a long simulated session.
    Record(RecordBenchArgs),
    /// Opening the progress of a patient with many sessions from the registry's index.
    Registry(RegistryBenchArgs),
}

/// Arguments of `tonus bench registry`.
#[derive(Debug, Args)]
pub struct RegistryBenchArgs {
    /// Sessions of the patient.
    #[arg(long, default_value_t = 500, value_parser = super::args::bounded_count::<usize>("--sessions"))]
    pub sessions: usize,
    /// Times the progress is opened.
    #[arg(long, default_value_t = 20, value_parser = super::args::bounded_count::<usize>("--runs"))]
    pub runs: usize,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `tonus bench gui`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct GuiBenchArgs {
    /// Seconds of the live simulated session.
    #[arg(long, default_value_t = 10.0, value_parser = super::args::bounded("--live-secs"))]
    pub live_secs: f64,
    /// Frames drawn with the recorded minute on screen (at least 1).
    #[arg(long, default_value_t = 300, value_parser = super::args::bounded_count::<u32>("--frames"))]
    pub frames: u32,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `tonus bench loop`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct LoopBenchArgs {
    /// Rounds of each loop per phase (they alternate: bare, control, bare, control, …).
    /// Short rounds, many of them: both loops see the same stalls of a shared machine.
    #[arg(long, default_value_t = 20, value_parser = super::args::bounded_count::<u32>("--rounds"))]
    pub rounds: u32,
    /// Seconds per round.
    #[arg(long, default_value_t = 0.5, value_parser = super::args::bounded("--round-secs"))]
    pub round_secs: f64,
    /// Robot config (RON) for the rate and spin time. Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<std::path::PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `tonus bench`.
///
/// # Errors
/// Bad input or a thread that cannot be started.
pub fn run(a: &BenchArgs) -> Result<ExitCode> {
    match &a.what {
        BenchWhat::Loop(l) => bench_loop(l),
        BenchWhat::Record(r) => bench_record(r),
        BenchWhat::Registry(r) => super::bench_registry::bench_registry(r.sessions, r.runs, r.json),
        BenchWhat::Gui(g) => {
            let v = super::bench_gui::bench_gui(g.live_secs, g.frames)?;
            if g.json {
                super::output::print_json(&v);
            } else {
                let (s, l, lag) = (&v.static_60s_traces, &v.live, &v.telemetry_lag);
                crate::outln!(
                    "frame CPU time, 60 s of 1 kHz traces on screen: p50 {:.2} ms, p95 {:.2} ms, max {:.2} ms (target p95 ≤ 4 ms)",
                    s.p50_ms,
                    s.p95_ms,
                    s.max_ms
                );
                crate::outln!(
                    "live session at 60 fps: frame p50 {:.2} ms, p95 {:.2} ms; telemetry lag p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms (target p99 ≤ 20 ms)",
                    l.p50_ms,
                    l.p95_ms,
                    lag.p50_ms,
                    lag.p99_ms,
                    lag.max_ms
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// One phase's distributions.
struct Phase {
    bare: LoopStats,
    control: LoopStats,
    /// The control loop again, every tick recorded to a session file by a recorder thread, as
    /// in a live session.
    recording: LoopStats,
    /// Samples the recording rounds dropped (the recorder behind the loop).
    dropped_samples: u64,
}

/// `bench loop --json`.
#[derive(Debug, Serialize)]
struct LoopBenchJson {
    rate_hz: f64,
    rounds: u32,
    round_secs: f64,
    /// Cores available to the process.
    cpus: usize,
    /// The benchmark thread's scheduling, e.g. `SCHED_FIFO`.
    priority: String,
    /// Nothing else running.
    alone: PhaseJson,
    /// A busy load on another core.
    loaded: PhaseJson,
}

/// `bench loop --json`: one phase.
#[derive(Debug, Serialize)]
struct PhaseJson {
    bare: LoopSummaryJson,
    control: LoopSummaryJson,
    /// The control loop with every tick recorded (format 3, a recorder thread).
    recording: LoopSummaryJson,
    /// Control loop's median period error over the bare loop's.
    ratio_p50: f64,
    /// The same of the 99th percentiles.
    ratio_p99: f64,
    /// Samples the recording rounds dropped.
    recording_dropped_samples: u64,
}

impl PhaseJson {
    fn of(p: &Phase) -> Self {
        Self {
            bare: LoopSummaryJson::of(&p.bare),
            control: LoopSummaryJson::of(&p.control),
            recording: LoopSummaryJson::of(&p.recording),
            ratio_p50: ratio(p, 0.5),
            ratio_p99: ratio(p, 0.99),
            recording_dropped_samples: p.dropped_samples,
        }
    }
}

/// `bench loop --json`: one loop's period error distribution.
#[derive(Debug, Serialize)]
struct LoopSummaryJson {
    ticks: u64,
    period_error_p50_us: f64,
    period_error_p99_us: f64,
    period_error_p9999_us: f64,
    period_error_max_us: f64,
    missed_periods: u64,
}

impl LoopSummaryJson {
    fn of(s: &LoopStats) -> Self {
        Self {
            ticks: s.ticks,
            period_error_p50_us: s.quantile_us(0.5),
            period_error_p99_us: s.quantile_us(0.99),
            period_error_p9999_us: s.quantile_us(0.9999),
            period_error_max_us: s.max_error_secs * 1e6,
            missed_periods: s.missed_periods,
        }
    }
}

/// Ratio of the control loop's quantile to the bare loop's (both are bin upper edges, ≥ 1 µs).
fn ratio(p: &Phase, q: f64) -> f64 {
    p.control.quantile_us(q) / p.bare.quantile_us(q).max(1.0)
}

fn bench_loop(a: &LoopBenchArgs) -> Result<ExitCode> {
    let robot = crate::disk::files::robot_config(a.robot.as_deref())?;
    if a.rounds == 0 {
        anyhow::bail!("--rounds must be at least 1");
    }
    let ticks = (a.round_secs * robot.rate_hz).round() as u64;
    let setup = SessionSetup {
        robot: robot.clone(),
        protocol: Protocol::seed000(),
        patient: PatientConfig::builtin("healthy")?,
        stage: Stage::ActiveAssistive,
        duration_secs: a.round_secs,
        seed: 1,
        patient_pseudonym: "bench".into(),
        faults: Vec::new(),
    };
    // Check the setup once here, so the measuring thread cannot fail half-way.
    setup.sim_core().context("cannot start the simulator")?;
    let scratch = Scratch::new(std::env::temp_dir().join(format!("tonus-bench-loop-{}.session", std::process::id())));
    let ([alone, loaded], priority) = measure(setup, a.rounds, ticks, scratch.0.clone())?;
    drop(scratch);
    let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let priority_text = match &priority {
        Priority::RealTime => "SCHED_FIFO".to_owned(),
        Priority::Normal(why) => format!("normal ({why})"),
    };
    if a.json {
        super::output::print_json(&LoopBenchJson {
            rate_hz: robot.rate_hz,
            rounds: a.rounds,
            round_secs: a.round_secs,
            cpus,
            priority: priority_text,
            alone: PhaseJson::of(&alone),
            loaded: PhaseJson::of(&loaded),
        });
    } else {
        crate::outln!(
            "loop jitter at {:.0} Hz, {} alternating rounds of {:.1} s each, {cpus} CPUs, priority {priority_text}",
            robot.rate_hz,
            a.rounds,
            a.round_secs
        );
        print_loop_table(&[alone, loaded]);
    }
    Ok(ExitCode::SUCCESS)
}

/// Both phases (alone, then with a busy core), `rounds` alternating rounds of `ticks` ticks of
/// each loop, on one named thread at real-time priority when granted.
///
/// # Errors
/// When the thread cannot be started or panics.
fn measure(
    setup: SessionSetup,
    rounds: u32,
    ticks: u64,
    scratch: std::path::PathBuf,
) -> Result<([Phase; 2], Priority)> {
    let worker = std::thread::Builder::new()
        .name("tonus-control".into())
        .spawn(move || {
            let priority = request_realtime_priority();
            let period = 1.0 / setup.robot.rate_hz;
            let spin = setup.robot.timing.spin_secs;
            let phases = [false, true].map(|loaded| {
                let load = loaded.then(BusyLoad::start);
                let mut phase = Phase {
                    bare: LoopStats::default(),
                    control: LoopStats::default(),
                    recording: LoopStats::default(),
                    dropped_samples: 0,
                };
                for _ in 0..rounds {
                    phase.bare.merge(&run_bare(MonotonicClock::new(), period, spin, ticks));
                    phase.control.merge(&control_round(&setup));
                    let (stats, dropped) = recording_round(&setup, &scratch);
                    phase.recording.merge(&stats);
                    phase.dropped_samples += dropped;
                }
                drop(load);
                phase
            });
            (phases, priority)
        })
        .context("cannot start the benchmark thread")?;
    worker.join().map_err(|_| anyhow::anyhow!("the benchmark thread panicked"))
}

/// The phases as a table: a row per loop, then the control/bare ratios.
fn print_loop_table(phases: &[Phase; 2]) {
    crate::outln!("phase    loop        ticks   p50 µs   p99 µs   p99.99 µs    max µs   missed");
    for (name, p) in ["alone", "loaded"].iter().zip(phases) {
        for (kind, s) in [("bare", &p.bare), ("control", &p.control), ("+record", &p.recording)] {
            crate::outln!(
                "{name:<8} {kind:<8} {:>8} {:>8.0} {:>8.0} {:>11.0} {:>9.0} {:>8}",
                s.ticks,
                s.quantile_us(0.5),
                s.quantile_us(0.99),
                s.quantile_us(0.9999),
                s.max_error_secs * 1e6,
                s.missed_periods
            );
        }
        crate::outln!("{name:<8} control/bare: p50 {:.2}×, p99 {:.2}× (target ≤ 1.2×)", ratio(p, 0.5), ratio(p, 0.99));
        crate::outln!(
            "{name:<8} recording: {} samples dropped; missed periods {} against the control loop's {}",
            p.dropped_samples,
            p.recording.missed_periods,
            p.control.missed_periods
        );
    }
}

/// One round of the real control loop over a fresh simulator; its timing statistics.
fn control_round(setup: &SessionSetup) -> LoopStats {
    let Ok(core) = setup.sim_core() else { return LoopStats::default() };
    let (_cmd_tx, commands) = bounded(16);
    let (telemetry, _tel_rx) = bounded(1);
    let (events, _ev_rx) = bounded(64);
    let channels = LoopChannels { commands, telemetry, samples: None, events };
    // The sessions' own loop (as the console drives it: a trip latches, the round runs on),
    // for the setup's duration: as many ticks as the bare round.
    let l = crate::live::control_loop(core, MonotonicClock::new(), setup, crate::live::Driver::Console, channels);
    l.run_with_stats().1
}

/// One round of the control loop with every tick recorded to a session file at `path` by a
/// recorder thread, as a live session does; its timing statistics and the samples it dropped.
fn recording_round(setup: &SessionSetup, path: &std::path::Path) -> (LoopStats, u64) {
    let Ok(core) = setup.sim_core() else { return (LoopStats::default(), 0) };
    let _ = std::fs::remove_file(path);
    let Ok(mut file) = crate::disk::files::SessionFile::create(path, &setup.header()) else {
        return (LoopStats::default(), 0);
    };
    let (_cmd_tx, commands) = bounded(16);
    let (telemetry, _tel_rx) = bounded(1);
    let (events, _ev_rx) = bounded(64);
    let (samples, sample_rx) = bounded(16_384);
    let channels = LoopChannels { commands, telemetry, samples: Some(samples), events };
    let recorder = std::thread::Builder::new().name("tonus-recorder".into()).spawn(move || {
        for s in sample_rx {
            file.push(&s)?;
        }
        file.finish(&[], 0)
    });
    let l = crate::live::control_loop(core, MonotonicClock::new(), setup, crate::live::Driver::Console, channels);
    // The loop's channels go with it: the recorder then ends.
    let (report, stats, _) = l.run_with_stats();
    if let Ok(r) = recorder {
        let _ = r.join();
    }
    (stats, report.dropped_samples)
}

/// A thread that keeps a core busy (arithmetic and memory traffic) until dropped.
struct BusyLoad {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BusyLoad {
    fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("tonus-bench-load".into())
            .spawn(move || {
                let mut buf = vec![0_u64; 1 << 20];
                let mut x = 1_u64;
                while !flag.load(Ordering::Relaxed) {
                    for (i, v) in buf.iter_mut().enumerate().step_by(7) {
                        x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(i as u64);
                        *v ^= x;
                    }
                }
                std::hint::black_box(&buf);
            })
            .ok();
        Self { stop, thread }
    }
}

impl Drop for BusyLoad {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
