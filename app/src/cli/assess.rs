//! `tonus assess`: a patient's endpoint impedance (seed 002, eq. 2) — from a perturbation
//! recording in a CSV file (`--csv`), or by perturbing the patient's arm at a held posture on
//! the simulator (`--device sim --posture X,Y --out FILE`), recorded as a session.

use super::args::bounded;
use super::output::print_json;
use crate::disk::files;
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use control_core::model::impedance::estimate::{EstimateOptions, ImpedanceFit, Record, estimate};
use control_core::model::math::Mat2;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `tonus assess`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct AssessArgs {
    /// A perturbation recording: a header line, then a row per sample, comma-separated, SI
    /// units: `t,x,f` (1-D) or `t,x,y,fx,fy` (2-D), in any order, other columns ignored. The
    /// force is the one the limb applies to the robot.
    #[arg(long, required_unless_present = "device", conflicts_with_all = ["device", "posture", "out", "patient", "seed"])]
    pub csv: Option<PathBuf>,
    /// Assess on a device: `sim` (the built-in simulator and its virtual patient). The robot
    /// holds `--posture` and perturbs the arm with pulses in eight directions; the session is
    /// recorded to `--out` with the assessment as an event.
    #[arg(long, requires_all = ["posture", "out"])]
    pub device: Option<String>,
    /// The posture to hold, `X,Y` in m (robot frame).
    #[arg(long, value_parser = super::args::bounded_list::<2>("--posture"), allow_hyphen_values = true)]
    pub posture: Option<[f64; 2]>,
    /// The virtual patient (none, healthy, impaired, or a patient RON file). With `--device sim`.
    #[arg(long)]
    pub patient: Option<String>,
    /// Simulator seed.
    #[arg(long, value_parser = super::args::bounded_count::<u64>("--seed"))]
    pub seed: Option<u64>,
    /// Rounds of the eight pulses (8: 40 s; fewer for a quick look).
    #[arg(long, default_value_t = 8, value_parser = super::args::bounded_count::<u32>("--pulse-rounds"))]
    pub pulse_rounds: u32,
    /// The device link's pairing key (`--device udp://…`), else the robot config's.
    #[arg(long)]
    pub pairing_key_file: Option<PathBuf>,
    /// Where to write the assessment's session.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Robot config (RON). Default: the shipped simulator.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Cutoff of the zero-phase low-pass applied to position and force before the position is
    /// differentiated, Hz (default 10). With `--csv` only: an assessment on a device filters
    /// at the default.
    #[arg(long, value_parser = bounded("--cutoff-hz"))]
    pub cutoff_hz: Option<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A number (1-D) or a 2×2 matrix (2-D) in the JSON.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// 1-D.
    Scalar(f64),
    /// 2-D, rows.
    Matrix([[f64; 2]; 2]),
}

impl Value {
    fn of(m: Mat2, dimensions: usize) -> Self {
        if dimensions == 1 {
            Self::Scalar(m[(0, 0)])
        } else {
            Self::Matrix([[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]])
        }
    }
}

/// `assess --json`.
#[derive(Debug, Serialize)]
pub struct AssessJson {
    /// 1 or 2.
    pub dimensions: usize,
    /// `M_e`, kg.
    pub mass_kg: Value,
    /// `B_e`, N·s/m.
    pub damping_ns_per_m: Value,
    /// `K_e`, N/m.
    pub stiffness_n_per_m: Value,
    /// Coefficient of determination.
    pub r_squared: f64,
    /// RMS of the force residual, N.
    pub residual_rms_n: f64,
    /// Start of the perturbation, s.
    pub t0_secs: f64,
    /// Samples fitted.
    pub samples: usize,
    /// The largest displacement from the starting posture, m.
    pub largest_displacement_m: f64,
    /// The filter's cutoff, Hz.
    pub cutoff_hz: f64,
}

impl AssessJson {
    /// The JSON of a fit.
    #[must_use]
    pub fn of(f: &ImpedanceFit, cutoff_hz: f64) -> Self {
        let d = f.dimensions;
        Self {
            dimensions: d,
            mass_kg: Value::of(f.mass_kg, d),
            damping_ns_per_m: Value::of(f.damping_ns_per_m, d),
            stiffness_n_per_m: Value::of(f.stiffness_n_per_m, d),
            r_squared: f.r_squared,
            residual_rms_n: f.residual_rms_n,
            t0_secs: f.t0_secs,
            samples: f.samples,
            largest_displacement_m: f.largest_displacement_m,
            cutoff_hz,
        }
    }
}

/// The columns of a perturbation CSV.
#[derive(Debug, PartialEq)]
pub struct Columns {
    /// Times, s.
    pub t: Vec<f64>,
    /// Position per axis, m.
    pub position: Vec<Vec<f64>>,
    /// Force per axis, N.
    pub force: Vec<Vec<f64>>,
}

/// Parses a perturbation CSV (see [`AssessArgs::csv`]).
///
/// # Errors
/// No header, a missing or repeated column, a row of the wrong length, a field that is not a
/// number — each naming the row (data rows counted from 1) and column.
pub fn parse_csv(text: &str) -> Result<Columns> {
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else { bail!("empty: no header line (t,x,f or t,x,y,fx,fy)") };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) && !n.is_empty() {
            bail!("column {n} appears twice in the header");
        }
    }
    let two_d = names.iter().any(|n| *n == "y" || *n == "fx" || *n == "fy");
    let wanted: &[&str] = if two_d { &["t", "x", "y", "fx", "fy"] } else { &["t", "x", "f"] };
    let missing: Vec<&str> = wanted.iter().copied().filter(|w| !names.contains(w)).collect();
    if !missing.is_empty() {
        bail!(
            "missing column{} {} in the header '{header}' (1-D takes t,x,f; 2-D takes t,x,y,fx,fy)",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", ")
        );
    }
    let index: Vec<usize> = wanted.iter().map(|w| names.iter().position(|n| n == w).unwrap_or(0)).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); wanted.len()];
    for (row, (_, line)) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            bail!("row {}: {} fields, the header has {}", row + 1, fields.len(), names.len());
        }
        for ((col, &i), name) in cols.iter_mut().zip(&index).zip(wanted) {
            let v: f64 = fields[i]
                .parse()
                .map_err(|_| anyhow!("row {}: column {name} is '{}', not a number", row + 1, fields[i]))?;
            col.push(v);
        }
    }
    let mut cols = cols.into_iter();
    let t = cols.next().unwrap_or_default();
    let rest: Vec<Vec<f64>> = cols.collect();
    let d = if two_d { 2 } else { 1 };
    let (position, force) = rest.split_at(d);
    Ok(Columns { t, position: position.to_vec(), force: force.to_vec() })
}

/// The fit of a perturbation CSV file.
///
/// # Errors
/// An unreadable or malformed file, or a record the estimator refuses (named).
pub fn assess_csv(path: &Path, options: &EstimateOptions) -> Result<ImpedanceFit> {
    let text = files::option_text("--csv", path)?;
    let c = parse_csv(&text).map_err(|e| anyhow!("--csv {}: {e}", path.display()))?;
    let record = Record { t_secs: &c.t, position_m: &c.position, force_n: &c.force, fit_windows: None };
    let fit = estimate(&record, options).map_err(|e| anyhow!("--csv {}: {e}", path.display()))?;
    // A fit whose numbers overflowed (forces of 1e300 N, say) is no measurement.
    let numbers = [fit.mass_kg, fit.damping_ns_per_m, fit.stiffness_n_per_m];
    let finite = numbers.iter().all(|m| m.iter().all(|x| x.is_finite()))
        && fit.r_squared.is_finite()
        && fit.residual_rms_n.is_finite();
    if !finite {
        anyhow::bail!(
            "--csv {}: the fit is not a finite number (R² {}, residual RMS {} N): the forces or positions are \
             out of any physical range",
            path.display(),
            control_core::model::math::compact(fit.r_squared),
            control_core::model::math::compact(fit.residual_rms_n)
        );
    }
    Ok(fit)
}

/// Prints a fit as text.
pub fn print_text(f: &ImpedanceFit) {
    let d = f.dimensions;
    // Three decimals, or a power of ten past what a column of them can show (`1.234e100`,
    // not a hundred digits).
    let n = |x: f64| if x != 0.0 && !(1e-3..1e7).contains(&x.abs()) { format!("{x:.3e}") } else { format!("{x:.3}") };
    let show = |name: &str, unit: &str, m: Mat2| {
        if d == 1 {
            crate::outln!("  {name:<10} {:>10} {unit}", n(m[(0, 0)]));
        } else {
            crate::outln!(
                "  {name:<10} [[{}, {}], [{}, {}]] {unit}",
                n(m[(0, 0)]),
                n(m[(0, 1)]),
                n(m[(1, 0)]),
                n(m[(1, 1)])
            );
        }
    };
    crate::outln!("{d}-D impedance, perturbation from t0 = {:.3} s, {} samples fitted:", f.t0_secs, f.samples);
    show("mass", "kg", f.mass_kg);
    show("damping", "N·s/m", f.damping_ns_per_m);
    show("stiffness", "N/m", f.stiffness_n_per_m);
    crate::outln!("  fit        R² {:.4}, residual RMS {} N", f.r_squared, n(f.residual_rms_n));
}

/// `assess --device … --json`: the estimate, where it was made, and on the simulator the
/// virtual patient's true impedance and the estimate's worst error against it.
#[derive(Debug, Serialize)]
struct DeviceJson {
    #[serde(flatten)]
    estimate: AssessJson,
    posture_m: [f64; 2],
    out: String,
    /// The virtual patient's true endpoint impedance (`null` for `none`).
    truth: Option<TruthJson>,
}

#[derive(Debug, Serialize)]
struct TruthJson {
    mass_kg: [[f64; 2]; 2],
    damping_ns_per_m: [[f64; 2]; 2],
    stiffness_n_per_m: [[f64; 2]; 2],
    /// Per matrix, the largest error of an entry against the true matrix's largest entry.
    relative_error: RelativeError,
}

#[derive(Debug, Serialize)]
struct RelativeError {
    mass: f64,
    damping: f64,
    stiffness: f64,
}

impl TruthJson {
    /// The virtual patient's impedance `t`, and how far the estimate `fit` is from it.
    fn of(fit: &ImpedanceFit, t: &control_core::model::impedance::EndpointImpedance) -> Self {
        use control_core::procedures::assess::{relative_error as relative, rows};
        Self {
            mass_kg: rows(t.mass_kg),
            damping_ns_per_m: rows(t.damping_ns_per_m),
            stiffness_n_per_m: rows(t.stiffness_n_per_m),
            relative_error: RelativeError {
                mass: relative(fit.mass_kg, t.mass_kg),
                damping: relative(fit.damping_ns_per_m, t.damping_ns_per_m),
                stiffness: relative(fit.stiffness_n_per_m, t.stiffness_n_per_m),
            },
        }
    }
}

/// What an assessment on a device prints: the estimate `fit` at `posture_m` recorded to `out`,
/// and the virtual patient's `truth` when there is one (JSON with `json`).
fn say_assessed(
    json: bool,
    fit: &ImpedanceFit,
    posture_m: [f64; 2],
    out: &std::path::Path,
    truth: Option<&control_core::model::impedance::EndpointImpedance>,
) {
    use control_core::procedures::assess::relative_error as relative;
    if json {
        print_json(&DeviceJson {
            estimate: AssessJson::of(fit, EstimateOptions::default().cutoff_hz),
            posture_m,
            out: out.display().to_string(),
            truth: truth.map(|t| TruthJson::of(fit, t)),
        });
    } else {
        print_text(fit);
        if let Some(t) = truth {
            let k = t.stiffness_n_per_m;
            crate::outln!(
                "  true K     [[{:.3}, {:.3}], [{:.3}, {:.3}]] N/m (the virtual patient's; worst error {:.1}%)",
                k[(0, 0)],
                k[(0, 1)],
                k[(1, 0)],
                k[(1, 1)],
                100.0 * relative(fit.stiffness_n_per_m, k)
            );
        }
        crate::outln!("recorded to {}", crate::text::shown(out));
    }
}

/// The assessment on the simulator, recorded to `--out`.
fn run_device(a: &AssessArgs) -> Result<ExitCode> {
    use control_core::procedures::assess::{AssessSetup, assess_on_simulator};
    let (Some(device), Some([x, y]), Some(out)) = (a.device.as_deref(), a.posture, a.out.as_deref()) else {
        bail!("--device needs --posture X,Y and --out FILE");
    };
    if a.cutoff_hz.is_some() {
        bail!(
            "--cutoff-hz is for --csv: an assessment on a device filters at the default {} Hz",
            EstimateOptions::default().cutoff_hz
        );
    }
    let plan = control_core::model::impedance::perturbation::PerturbationPlan {
        rounds: a.pulse_rounds,
        ..control_core::model::impedance::perturbation::PerturbationPlan::standard()
    };
    if let Some(peer) = super::args::parse_device(device)? {
        return run_udp(a, peer, control_core::Vec2::new(x, y), plan, out);
    }
    if a.pairing_key_file.is_some() {
        bail!("--pairing-key-file is for --device udp://…: the simulator needs none");
    }
    let patient_file = a.patient.as_deref().map(std::path::Path::new).filter(|p| p.is_file());
    let inputs = [("--robot", a.robot.as_deref()), ("--patient", patient_file)];
    crate::disk::output::check_paths(&inputs, &[("--out", Some(out))])?;
    super::output::check_out("--out", out, a.overwrite)?;
    let setup = AssessSetup {
        robot: files::robot_config(a.robot.as_deref())?,
        protocol: files::protocol(None)?,
        patient: files::patient(a.patient.as_deref().unwrap_or("healthy"))?,
        posture_m: control_core::Vec2::new(x, y),
        plan,
        seed: a.seed.unwrap_or(1),
        patient_pseudonym: "P-000".into(),
    };
    let assessment = assess_on_simulator(&setup).map_err(|e| anyhow!("--posture {x},{y}: {e}"))?;
    let session = &assessment.session;
    // Written whole beside `out` and renamed into place: an interrupted write leaves nothing.
    files::write_session_whole(out, session, crate::disk::output::Place::Output)
        .with_context(|| format!("--out {}", out.display()))?;
    say_assessed(a.json, &assessment.fit, [x, y], out, assessment.truth.as_ref());
    Ok(ExitCode::SUCCESS)
}

/// Runs `tonus assess`.
///
/// # Errors
/// See [`assess_csv`]; on a device, a posture out of reach, a trip, an output that cannot be
/// written.
pub fn run(a: &AssessArgs) -> Result<ExitCode> {
    let Some(csv) = a.csv.as_deref() else { return run_device(a) };
    let cutoff_hz = a.cutoff_hz.unwrap_or(EstimateOptions::default().cutoff_hz);
    let options = EstimateOptions { cutoff_hz, ..EstimateOptions::default() };
    let fit = assess_csv(csv, &options)?;
    if a.json {
        print_json(&AssessJson::of(&fit, cutoff_hz));
    } else {
        print_text(&fit);
    }
    Ok(ExitCode::SUCCESS)
}

/// The session of an assessment over the device link at `posture_m`: the robot (with
/// `--pairing-key-file`'s key), the passive stage there and the pulses of `plan`; its path
/// checked against the robot.
///
/// # Errors
/// A config that cannot be read, or a posture the robot cannot reach.
fn udp_setup(
    a: &AssessArgs,
    posture_m: control_core::Vec2,
    plan: control_core::model::impedance::perturbation::PerturbationPlan,
) -> Result<control_core::session::runner::SessionSetup> {
    use control_core::procedures::assess::{AssessSetup, session_setup};
    let robot = files::robot_config_with_key(a.robot.as_deref(), a.pairing_key_file.as_deref())?;
    let setup = session_setup(&AssessSetup {
        robot,
        protocol: files::protocol(None)?,
        patient: files::patient("healthy")?,
        posture_m,
        plan,
        seed: 1,
        patient_pseudonym: "P-000".into(),
    });
    control_core::session::runner::check_path(
        &setup.robot,
        &setup.protocol.trajectory,
        setup.protocol.mech_stiffness_n_per_m,
    )
    .map_err(|e| anyhow!("--posture {},{}: {e}", posture_m.x, posture_m.y))?;
    Ok(setup)
}

/// Waits for the live assessment `session` to end by itself, or asks it to stop when a signal
/// sets `interrupted`; why it ended.
fn assess_to_its_end(
    session: &mut crate::live::LiveSession,
    interrupted: &std::sync::atomic::AtomicBool,
) -> crate::live::StopReason {
    use crate::live::StopReason;
    use control_core::runtime::RuntimeCommand;
    use std::sync::atomic::Ordering;
    while !session.finished() {
        if interrupted.load(Ordering::Relaxed) {
            session.send(RuntimeCommand::Stop);
        }
        let _ = session.drain(std::time::Duration::ZERO, |_| {});
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if interrupted.load(Ordering::Relaxed) { StopReason::Interrupted } else { StopReason::DurationReached }
}

/// The assessment over the device link: the same setup (the passive stage at the posture, the
/// pulses sent to the control loop as it starts), run in real time by the control thread and
/// recorded; then the recording is fitted and written again with the assessment event. A
/// person (or `tonus emulate --hold X,Y`) holds the handle at the posture. What was recorded
/// is kept whatever happens after: a trip or a recording the fit refuses leaves the recording
/// at `--out` and exits with the reason.
fn run_udp(
    a: &AssessArgs,
    peer: std::net::SocketAddr,
    posture_m: control_core::Vec2,
    plan: control_core::model::impedance::perturbation::PerturbationPlan,
    out: &std::path::Path,
) -> Result<ExitCode> {
    use crate::live::{DeviceChoice, Driver, LiveSession, LiveStart, StopReason};
    use control_core::procedures::assess::add_assessment;
    use control_core::runtime::RuntimeCommand;
    if a.patient.is_some() || a.seed.is_some() {
        bail!(
            "--patient and --seed set the built-in simulator's virtual patient: on --device udp://{peer} a person \
             holds the handle; leave them out"
        );
    }
    let inputs = [("--robot", a.robot.as_deref()), ("--pairing-key-file", a.pairing_key_file.as_deref())];
    crate::disk::output::check_paths(&inputs, &[("--out", Some(out))])?;
    super::output::check_out("--out", out, a.overwrite)?;
    let setup = udp_setup(a, posture_m, plan)?;
    // Recorded beside --out first; --out gets the recording with the assessment in it.
    // (A new file of an unpredictable name, made exclusively: nothing planted there is written
    // through. It is what was recorded, so a signal does not remove it: it is kept at --out.)
    let raw = crate::disk::output::partial_beside(out, crate::disk::output::Place::Output)?;
    crate::signals::unregister_partial(&raw);
    let interrupted = super::exit::interrupt_flag();
    let device = DeviceChoice::Udp(peer);
    let device_name = format!("udp://{peer}");
    let start = LiveStart { device: &device, out: &raw, driver: Driver::Command, device_name: Some(&device_name) };
    let mut session = LiveSession::start(&setup, &start)?;
    session.send(RuntimeCommand::SetPerturbation(Some(plan)));
    let reason = assess_to_its_end(&mut session, interrupted);
    let ended = session.stop(reason)?;
    let keep = |why: String| -> Result<ExitCode> {
        crate::disk::output::put_in_place(&raw, out)
            .with_context(|| format!("keeping the recording at {}", out.display()))?;
        bail!("{why}; the recording is kept at {}", out.display())
    };
    if let Some(e) = &ended.recording_error {
        return keep(format!("the recording failed: {e}"));
    }
    if let Some(trip) = &ended.report.trip {
        return keep(format!(
            "the assessment was stopped by a safety trip: {}: {}",
            trip.cause().name(),
            trip.detail()
        ));
    }
    if reason == StopReason::Interrupted {
        return keep("the assessment was interrupted".into());
    }
    let mut recorded = files::load_session(&raw)?;
    let fit = match add_assessment(&mut recorded, &plan, posture_m) {
        Ok(f) => f,
        Err(e) => return keep(format!("no estimate: {e}")),
    };
    if let Err(e) = files::write_session_whole(out, &recorded, crate::disk::output::Place::Output) {
        return keep(format!("the assessment could not be written: {e:#}"));
    }
    crate::disk::output::discard_partial(&raw);
    say_assessed(a.json, &fit, [posture_m.x, posture_m.y], out, None);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_in_any_order_and_their_refusals() {
        let c = parse_csv("f, t ,x,extra\n1,0,0.1,z\n2,0.001,0.2,z\n").expect("1-D");
        assert_eq!(c, Columns { t: vec![0.0, 0.001], position: vec![vec![0.1, 0.2]], force: vec![vec![1.0, 2.0]] });
        let c = parse_csv("t,x,y,fx,fy\n0,1,2,3,4\n").expect("2-D");
        assert_eq!((c.position.len(), c.force[1][0]), (2, 4.0));
        let e = |text: &str| parse_csv(text).expect_err("refused").to_string();
        assert!(e("t,x\n0,1\n").contains("missing column f"), "{}", e("t,x\n0,1\n"));
        assert!(e("t,x,y,fx\n0,1,2,3\n").contains("missing column fy"));
        assert!(e("t,x,x,f\n").contains("twice"));
        assert!(e("").contains("no header"));
        assert!(e("t,x,f\n0,1,2\n0.001,1\n").contains("row 2: 2 fields"));
        assert!(e("t,x,f\n0,1,abc\n").contains("row 1: column f is 'abc'"));
    }
}
