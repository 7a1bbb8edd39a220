//! `tonus simulate`: a session on the simulator, saved to a file.

use super::output::TripJson;
use super::output::print_json;
use super::progress::Progress;
use crate::disk::files;
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::device::Fault;
use control_core::model::stage::Stage;
use control_core::runtime::{MonotonicClock, Pacer};
use control_core::session::Sample;
use control_core::session::runner::{HeadlessRunner, SessionSetup};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// Arguments of `tonus simulate`.
// Command-line flags, each its own switch.
#[allow(clippy::struct_excessive_bools)]
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct SimulateArgs {
    /// Stage: passive, active-assistive, active or resistive (not with `--plan`).
    #[arg(long, value_parser = parse_stage, required_unless_present = "plan", conflicts_with = "plan")]
    pub stage: Option<Stage>,
    /// Virtual patient: none, healthy, impaired (or a patient RON file).
    #[arg(long)]
    pub patient: String,
    /// Session length, seconds (not with `--plan`: the plan's blocks set it).
    #[arg(long, value_parser = super::args::bounded("--duration"), required_unless_present = "plan", conflicts_with = "plan")]
    pub duration: Option<f64>,
    /// A therapy plan (RON): its blocks run one after the other, each with its stage and
    /// stiffness, and a block's progression rule steps the assistance as the patient manages.
    /// With a data folder, each block starts where the patient's last session of the plan
    /// left it.
    #[arg(long, value_name = "FILE", conflicts_with = "switches")]
    pub plan: Option<PathBuf>,
    /// Mechanical (muscle co-contraction) stiffness, N/m. Default: the protocol's (83 N/m).
    #[arg(long, value_parser = super::args::bounded("--mech-stiffness"))]
    pub mech_stiffness: Option<f64>,
    /// Random seed of the virtual patient and the sensors.
    #[arg(long, default_value_t = 1, value_parser = super::args::bounded_count::<u64>("--seed"))]
    pub seed: u64,
    /// Run as fast as possible instead of in real time.
    #[arg(long)]
    pub fast: bool,
    /// Session file to write (taken as given; no extension is added). An existing file is
    /// not replaced unless `--overwrite` is given. Without it the session is recorded in the
    /// data folder (`--data`, or the platform's) for the patient `--pseudonym` and registered.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The data folder to record into and register the session in (not with `--out`).
    #[command(flatten)]
    pub data: super::data::DataArgs,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Protocol (RON). Default: the seed-000 tracking protocol.
    #[arg(long)]
    pub protocol: Option<PathBuf>,
    /// Centre of the target path, x, m (default 0.350).
    #[arg(long, value_parser = super::args::bounded("--target-x"))]
    pub target_x: Option<f64>,
    /// Centre of the target path, y, m (default 0.160).
    #[arg(long, value_parser = super::args::bounded("--target-y"))]
    pub target_y: Option<f64>,
    /// Amplitude of the target motion, m (default 0.040).
    #[arg(long, value_parser = super::args::bounded("--amplitude"))]
    pub amplitude: Option<f64>,
    /// Angular frequency of the target motion, rad/s (default 0.1).
    #[arg(long, value_parser = super::args::bounded("--omega"))]
    pub omega: Option<f64>,
    /// Direction of the target motion from the x axis, rad (default π/2: along y).
    #[arg(long, value_parser = super::args::bounded("--direction"))]
    pub direction: Option<f64>,
    /// Change stage during the session, e.g. `--switch active@50` (repeatable).
    #[arg(long = "switch", value_parser = parse_switch)]
    pub switches: Vec<(Stage, f64)>,
    /// Patient pseudonym stored in the session (no control characters).
    #[arg(long, default_value = "P-000")]
    pub pseudonym: String,
    /// The start time the session records, whole seconds since 1970 (default: now). Two runs
    /// with the same value and seed write the same file, byte for byte.
    #[arg(long, value_name = "SECS", value_parser = super::args::bounded_count::<u64>("--started-unix-secs"))]
    pub started_unix_secs: Option<u64>,
    /// Inject a fault, e.g. `--fault sensor-nan@2.5` (repeatable). Kinds: force-spike,
    /// sensor-nan, encoder-stuck, valve-stuck, link-drop. A trip ends the session (exit 3).
    #[arg(long = "fault")]
    pub faults: Vec<Fault>,
    /// No approach: a change of stage puts the target away from the hand at once, and a
    /// session starts where its stage's path is, however far from the hand (seed 001's start
    /// 150 mm off the circle, its Fig. 4). Without it the robot first brings the hand there at
    /// the protocol's approach speed. The simulator only: `tonus run` refuses it on a device.
    #[arg(long)]
    pub no_approach: bool,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn parse_stage(s: &str) -> Result<Stage, String> {
    s.parse::<Stage>().map_err(|e| e.to_string())
}

fn parse_switch(s: &str) -> Result<(Stage, f64), String> {
    let (stage, at) = s.split_once('@').ok_or_else(|| format!("expected STAGE@SECONDS, got '{s}'"))?;
    Ok((parse_stage(stage)?, super::args::bounded("--switch")(at)?))
}

/// Runs `tonus simulate`.
///
/// # Errors
/// Bad configuration files, an unreachable target, or a file that cannot be written.
pub fn run(a: &SimulateArgs) -> Result<ExitCode> {
    // Ctrl-C or SIGTERM ends the session early; what ran so far is saved properly.
    let interrupted = super::exit::interrupt_flag();
    super::args::check_pseudonym(&a.pseudonym)?;
    let mut destination = super::data::Destination::choose(a.out.as_deref(), &a.data, &a.pseudonym)?;
    let plan = a.plan.as_deref().map(files::plan).transpose()?;
    let (setup, switches) = setup_from(a, plan.as_ref(), destination.given_file())?;
    let dt = 1.0 / setup.robot.rate_hz;
    let u = setup.protocol.trajectory.movement_dir();
    let mut driver = plan.map(|p| {
        let (levels, from) = destination.plan_levels(&p);
        (control_core::session::plan::PlanDriver::new(p, u, &levels), from)
    });
    let runner = HeadlessRunner::new(setup).context("cannot start the simulation")?;
    // When it ran, for the progress table's order (a re-run keeps this time: see `rerun`;
    // `--started-unix-secs` sets it, for files that must come out the same).
    let mut header = runner.header();
    header.started_unix_secs = a.started_unix_secs.or_else(crate::disk::dates::unix_now);
    let first_stage = header.initial_stage;
    let out = destination.path()?;
    let writer = files::SessionFile::create(&out, &header)?;
    let total = runner.total_ticks();
    let progress = Progress::new(total, "simulating", a.json);
    let started = Instant::now();
    let (Recorded { ticks, trip, recording_error }, blocks) = record_with(
        runner,
        switches,
        driver.as_mut().map(|d| &mut d.0),
        writer,
        &Driving { pace: Pace::fast_if(a.fast), interrupted, progress: &progress },
        "the session",
    );
    let plan_json = driver.as_ref().map(|(d, from)| PlanJson {
        name: d.plan().name.clone(),
        resumed_from: from.clone(),
        blocks: blocks.clone(),
    });
    let wall = started.elapsed().as_secs_f64();
    let sim_secs = ticks as f64 * dt;
    let exit = super::exit::session_exit(recording_error.is_some(), trip.is_some());
    // Registered once the file is closed; a file the recording could not finish is registered
    // too (what it kept).
    let registered = destination.register()?;
    let summary = SimulateJson {
        out: out.display().to_string(),
        registered,
        ticks,
        duration_secs: sim_secs,
        stage: first_stage.name(),
        plan: plan_json,
        patient: header.patient.as_ref().map(|p| p.name.clone()),
        seed: a.seed,
        mech_stiffness_n_per_m: header.protocol.mech_stiffness_n_per_m,
        wall_secs: wall,
        real_time_factor: sim_secs / wall.max(1e-9),
        interrupted: interrupted.load(Ordering::Relaxed),
        trips: TripJson::list(trip.as_ref()),
        recording_error,
    };
    if a.json {
        print_json(&summary);
    } else if summary.recording_error.is_none() {
        say_saved(&summary, first_stage, trip.as_ref(), &a.pseudonym);
    }
    Ok(exit)
}

/// What `simulate` without `--json` says of a session saved: where, how fast, and how it ended.
fn say_saved(
    s: &SimulateJson,
    first_stage: Stage,
    trip: Option<&control_core::runtime::safety::Trip>,
    pseudonym: &str,
) {
    let (ticks, sim_secs, wall) = (s.ticks, s.duration_secs, s.wall_secs);
    crate::outln!(
        "saved {ticks} ticks ({sim_secs:.1} s, {}) to {} in {wall:.2} s ({:.0}x real time)",
        first_stage,
        s.out,
        sim_secs / wall.max(1e-9)
    );
    if let Some(file) = &s.registered {
        crate::outln!("registered as {file} for \"{}\"", crate::text::printable(pseudonym));
    }
    if let Some(t) = trip {
        crate::outln!("safety trip {} at {:.3} s: {} — the session ended there", t.cause(), t.at_secs, t.detail());
    }
    if s.interrupted {
        crate::outln!("interrupted: the session was saved up to {sim_secs:.3} s");
    }
}

/// `simulate --json`.
#[derive(Debug, serde::Serialize)]
struct SimulateJson {
    out: String,
    /// The plan run (null without `--plan`).
    plan: Option<PlanJson>,
    /// The file's name in the data folder's index (null with `--out`).
    registered: Option<String>,
    ticks: u64,
    duration_secs: f64,
    stage: &'static str,
    /// The virtual patient's name.
    patient: Option<String>,
    seed: u64,
    mech_stiffness_n_per_m: f64,
    wall_secs: f64,
    /// Simulated seconds per wall second.
    real_time_factor: f64,
    /// Ended early by Ctrl-C, SIGTERM or SIGHUP.
    interrupted: bool,
    trips: Vec<TripJson>,
    /// Why the recording failed (the session was stopped at once), or null.
    recording_error: Option<String>,
}

/// `simulate --plan --json`: the plan and what each block did.
#[derive(Debug, serde::Serialize)]
struct PlanJson {
    name: String,
    /// The session the blocks' start levels came from (null: the plan's own).
    resumed_from: Option<String>,
    blocks: Vec<control_core::session::plan::BlockOutcome>,
}

/// How a recording made by [`record`] ended.
pub(super) struct Recorded {
    /// Samples the file holds: all of them, or after a failed write those it keeps.
    pub ticks: u64,
    /// The safety trip that ended the run, if any.
    pub trip: Option<control_core::runtime::safety::Trip>,
    /// Why the recording failed (the run was stopped at once), or none.
    pub recording_error: Option<String>,
}

/// How a simulated run goes: its pace, the flag that ends it early, and the progress shown.
pub(super) struct Driving<'a> {
    /// In real time, or as fast as the machine goes.
    pub pace: Pace,
    /// Set (by a signal) to end the run early.
    pub interrupted: &'a std::sync::atomic::AtomicBool,
    /// The progress shown meanwhile.
    pub progress: &'a Progress,
}

/// The pace of a simulated run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Pace {
    /// One simulated second per second (the control loop's pacer).
    RealTime,
    /// As fast as the machine goes (`--fast`, re-runs).
    Fast,
}

impl Pace {
    /// `--fast` given or not.
    pub(super) const fn fast_if(fast: bool) -> Self {
        if fast { Self::Fast } else { Self::RealTime }
    }
}

/// [`drive`], then the file finished; a recorder that fails (a full disk) ends the run at once
/// and is said on stderr (`what` stopped: "the session", "the re-run"), the caller's summary
/// still to come.
pub(super) fn record(
    runner: HeadlessRunner,
    switches: Vec<(Stage, f64)>,
    writer: files::SessionFile,
    driving: &Driving<'_>,
    what: &str,
) -> Recorded {
    record_with(runner, switches, None, writer, driving, what).0
}

/// [`record`] with a plan driving the runner; also what the plan's blocks did.
fn record_with(
    mut runner: HeadlessRunner,
    switches: Vec<(Stage, f64)>,
    mut plan: Option<&mut control_core::session::plan::PlanDriver>,
    mut writer: files::SessionFile,
    driving: &Driving<'_>,
    what: &str,
) -> (Recorded, Vec<control_core::session::plan::BlockOutcome>) {
    let driven = drive(&mut runner, switches, plan.as_deref_mut(), &mut writer, driving);
    let blocks = plan.map(|p| p.outcomes(&runner)).unwrap_or_default();
    driving.progress.finish();
    let trip = runner.trip();
    let ticks = if driven.is_ok() { writer.samples() } else { writer.samples_kept() };
    let recording_error = match driven {
        Ok(()) => writer.finish(&runner.finish(), 0).err(),
        Err(e) => Some(e),
    }
    .map(|e| format!("{e:#}"));
    if let Some(why) = &recording_error {
        crate::errln!("tonus: error: the recording failed, so {what} was stopped at once: {why}");
    }
    (Recorded { ticks, trip, recording_error }, blocks)
}

/// Steps `runner` to its end (or until `interrupted`), changing stage at the `switches`
/// (sorted by time) and recording every sample, at its `pace`. The samples are
/// encoded, compressed and written on a second thread (`tonus-recorder`), fed in blocks of 100
/// through a bounded channel, so the file costs the simulation no time on a second core (the
/// bytes are the same as from one thread: one writer, samples in order).
///
/// # Errors
/// When the file cannot be written (what was written before stays a readable file).
pub(super) fn drive(
    runner: &mut HeadlessRunner,
    switches: Vec<(Stage, f64)>,
    mut plan: Option<&mut control_core::session::plan::PlanDriver>,
    writer: &mut files::SessionFile,
    driving: &Driving<'_>,
) -> Result<()> {
    const BATCH: usize = crate::disk::recording::CHUNK_SAMPLES;
    const PACED_TICKS: u64 = 10;
    let Driving { pace, interrupted, progress } = *driving;
    let (tx, rx) = crossbeam_channel::bounded::<Vec<Sample>>(32);
    std::thread::scope(|scope| {
        let recorder = std::thread::Builder::new()
            .name("tonus-recorder".into())
            .spawn_scoped(scope, move || -> Result<()> {
                for batch in rx {
                    for sample in &batch {
                        writer.push(sample)?;
                    }
                }
                Ok(())
            })
            .context("cannot start the recorder thread")?;
        let dt = runner.header().dt_secs;
        // Real time: the control loop's pacer, one deadline per ten ticks (the first at once).
        let mut pacer = (pace == Pace::RealTime)
            .then(|| Pacer::new(MonotonicClock::new(), PACED_TICKS as f64 * dt, 0.0, f64::INFINITY));
        if let Some(p) = pacer.as_mut() {
            p.wait();
        }
        let mut next_switch = switches.into_iter().peekable();
        let mut batch = Vec::with_capacity(BATCH);
        while !interrupted.load(Ordering::Relaxed) {
            let t = runner.ticks_done() as f64 * dt;
            while let Some(&(stage, _)) = next_switch.peek().filter(|(_, at)| *at <= t) {
                runner.set_stage(stage);
                next_switch.next();
            }
            if let Some(p) = plan.as_deref_mut() {
                p.before_tick(runner, t);
            }
            let Some(sample) = runner.step() else { break };
            if let Some(p) = plan.as_deref_mut() {
                p.after_sample(runner, &sample);
            }
            batch.push(sample);
            // A failed send means the recorder stopped on an error: it is reported below.
            if batch.len() == BATCH && tx.send(std::mem::replace(&mut batch, Vec::with_capacity(BATCH))).is_err() {
                break;
            }
            let done = runner.ticks_done();
            if let Some(p) = pacer.as_mut().filter(|_| done.is_multiple_of(PACED_TICKS)) {
                p.wait();
            }
            if done.is_multiple_of(1000) {
                progress.set(done);
            }
        }
        if !batch.is_empty() {
            let _ = tx.send(batch);
        }
        drop(tx);
        recorder.join().map_err(|_| anyhow::anyhow!("the recorder thread panicked"))?
    })
}

/// The session setup and the sorted stage switches the arguments ask for.
fn setup_from(
    a: &SimulateArgs,
    plan: Option<&control_core::config::Plan>,
    out: Option<&std::path::Path>,
) -> Result<(SessionSetup, Vec<(Stage, f64)>)> {
    let (stage, duration) = match (plan, a.stage, a.duration) {
        (Some(p), _, _) => (p.blocks[0].stage, p.duration_secs()),
        (None, Some(s), Some(d)) => (s, d),
        _ => bail!("--stage and --duration are needed without --plan"),
    };
    if let Some(p) = plan {
        // The plan's length is a session's: within the --duration range.
        super::args::option_range("--duration")
            .check(duration)
            .map_err(|why| anyhow::anyhow!("--plan {}: the blocks' total {why}", p.name))?;
    }
    let robot = files::robot_config(a.robot.as_deref())?;
    let mut protocol = files::protocol(a.protocol.as_deref())?;
    let patient = files::patient(&a.patient)?;
    if let Some(k) = a.mech_stiffness {
        protocol.mech_stiffness_n_per_m = k;
    }
    let tr = &mut protocol.trajectory;
    tr.centre_m.x = a.target_x.unwrap_or(tr.centre_m.x);
    tr.centre_m.y = a.target_y.unwrap_or(tr.centre_m.y);
    tr.amplitude_m = a.amplitude.unwrap_or(tr.amplitude_m);
    tr.omega_rad_per_s = a.omega.unwrap_or(tr.omega_rad_per_s);
    tr.direction_rad = a.direction.unwrap_or(tr.direction_rad);
    protocol.no_approach |= a.no_approach;
    protocol.validate()?;
    let mut switches = a.switches.clone();
    switches.sort_by(|x, y| x.1.total_cmp(&y.1));
    if let Some((_, at)) = switches.iter().find(|(_, at)| *at >= duration) {
        bail!("--switch at {at} s is not before the end of the session ({duration} s)");
    }
    if switches.iter().any(|(_, at)| *at <= 0.0) {
        bail!("--switch at 0 s: give the first stage with --stage");
    }
    if let Some(f) = a.faults.iter().find(|f| f.at_secs >= duration) {
        bail!("--fault at {} s is not before the end of the session ({duration} s): it would never happen", f.at_secs);
    }
    let patient_file = std::path::Path::new(&a.patient);
    let inputs = [
        ("--robot", a.robot.as_deref()),
        ("--protocol", a.protocol.as_deref()),
        ("--patient", Some(patient_file).filter(|p| p.is_file())),
        ("--plan", a.plan.as_deref()),
    ];
    crate::disk::output::check_paths(&inputs, &[("--out", out)])?;
    if let Some(out) = out {
        super::output::check_out("--out", out, a.overwrite)?;
    }
    let setup = SessionSetup {
        robot,
        protocol,
        patient,
        stage,
        duration_secs: duration,
        seed: a.seed,
        patient_pseudonym: a.pseudonym.clone(),
        faults: a.faults.clone(),
    };
    Ok((setup, switches))
}
