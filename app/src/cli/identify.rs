//! `tonus identify --device sim|udp://HOST:PORT --out robot.ron`: sweeps each muscle pair's
//! mean pressure, measures the stiffness with small displacements of the handle, fits eq. 9 and
//! writes a robot config — the base config (`--robot`, default the shipped simulator config)
//! with its `pressure_map` and `stiffness_range` replaced, comments kept.
//!
//! On the simulator the identification probe (a virtual engineer's hand) displaces the handle
//! and the run goes as fast as the machine can step it (a simulated clock); over the device link
//! it runs in real time, and somebody (or `tonus emulate --patient probe`) moves the handle.

use super::progress::Progress;
use crate::disk::files;
use anyhow::{Context, Result, bail};
use clap::Args;
use control_core::config::RobotConfig;
use control_core::device::SimDevice;
use control_core::procedures::identify::{Identification, IdentifyError, IdentifyPlan, identify};
use control_core::runtime::{MonotonicClock, SimClock};
use control_core::sim::Simulator;
use control_core::sim::probe::ProbeConfig;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

/// Arguments of `tonus identify`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct IdentifyArgs {
    /// Device: `sim` (the simulator with its identification probe) or `udp://HOST:PORT`.
    #[arg(long)]
    pub device: String,
    /// Robot config to write (RON).
    #[arg(long)]
    pub out: PathBuf,
    /// Base robot config: everything but the pressure map and stiffness range is copied from
    /// it. Default: the shipped simulator config.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Mean-pressure levels per pair (at least 3).
    #[arg(long, default_value_t = 6, value_parser = super::args::bounded_count::<usize>("--levels"))]
    pub levels: usize,
    /// Seconds at each level.
    #[arg(long, default_value_t = 2.5, value_parser = super::args::bounded("--level-secs"))]
    pub level_secs: f64,
    /// Extra seconds a level may run on when the handle has not yet been held still at enough
    /// points around the rest point (a slow hand, or a loaded PC missing ticks).
    #[arg(long, default_value_t = 10.0, value_parser = super::args::bounded("--max-extra-secs"))]
    pub max_extra_secs: f64,
    /// Simulator seed (sensor noise; default 1). Only with `--device sim`.
    #[arg(long, value_parser = super::args::bounded_count::<u64>("--seed"))]
    pub seed: Option<u64>,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// File holding the device link's pairing key (64 hexadecimal digits), shared with the
    /// device; it replaces the robot config's `pairing_key`.
    #[arg(long)]
    pub pairing_key_file: Option<PathBuf>,
}

/// Runs `tonus identify`.
///
/// # Errors
/// Bad input, an unreachable device, a failed identification, or a file that cannot be written.
pub fn run(a: &IdentifyArgs) -> Result<ExitCode> {
    let stop = super::exit::interrupt_flag();
    let peer = super::args::parse_device(&a.device)?;
    if peer.is_some() && a.seed.is_some() {
        bail!("--seed sets the built-in simulator's noise: on --device {} leave it out", a.device);
    }
    // The base config and the key file are inputs: neither is the output.
    crate::disk::output::check_paths(
        &[("--robot", a.robot.as_deref()), ("--pairing-key-file", a.pairing_key_file.as_deref())],
        &[("--out", Some(&a.out))],
    )?;
    super::output::check_out("--out", &a.out, a.overwrite)?;
    let (base_text, robot) = base_config(a)?;
    let plan = IdentifyPlan {
        levels: a.levels,
        level_secs: a.level_secs,
        max_extra_secs: a.max_extra_secs,
        ..IdentifyPlan::for_robot(&robot)
    };
    plan.validate(&robot)?;
    let bar = Progress::new(1000, "identifying", a.json);
    let progress = |f: f64| {
        bar.set((f * 1000.0) as u64);
        !stop.load(Ordering::Relaxed)
    };
    let result = match peer {
        None => {
            let mut device = probed_simulator(&robot, a.seed.unwrap_or(1))?;
            identify(&mut device, &mut SimClock::default(), &robot, &plan, progress)
        }
        Some(addr) => {
            let mut device = crate::live::connect_device(&robot, addr)?;
            if !a.json {
                crate::errln!(
                    "identifying over udp://{addr}: about {:.0} s. Displace the handle by about 10 mm around the rest \
                     point ({:.0}, {:.0}) mm and hold each point still; the emulator does it with --patient probe.",
                    plan.duration_secs(),
                    robot.rest_tip_m.x * 1000.0,
                    robot.rest_tip_m.y * 1000.0
                );
            }
            identify(&mut device, &mut MonotonicClock::new(), &robot, &plan, progress)
        }
    };
    bar.finish();
    let id = match result {
        Ok(id) => id,
        Err(IdentifyError::Interrupted) => bail!("interrupted: nothing written"),
        Err(e) => return Err(e).context("identification failed, nothing written"),
    };
    let text = identified_config(&base_text, &id, &a.device, &plan)?;
    // What we write must load: the same parser `simulate` and `run` use.
    RobotConfig::from_ron(&text).context("the identified config does not validate")?;
    crate::disk::output::write_whole(&a.out, a.overwrite, &text)?;
    if a.json {
        super::output::print_json(&to_json(&id, &a.out));
    } else {
        print_summary(&id, &a.out);
    }
    Ok(ExitCode::SUCCESS)
}

/// The robot config identified from: `--robot`'s text (or the shipped simulator's) and the
/// config read from it, with `--pairing-key-file`'s key.
///
/// # Errors
/// A file that cannot be read or is not a robot config.
fn base_config(a: &IdentifyArgs) -> Result<(String, RobotConfig)> {
    let (base_text, base_name) = match &a.robot {
        Some(p) => (files::option_text("--robot", p)?, format!("--robot {}", p.display())),
        None => (control_core::config::SIMULATOR_ROBOT_RON.to_owned(), "the shipped simulator config".to_owned()),
    };
    let mut robot = RobotConfig::from_ron(&base_text).with_context(|| base_name.clone())?;
    if let Some(file) = &a.pairing_key_file {
        robot.pairing_key = Some(files::pairing_key(file)?);
    }
    Ok((base_text, robot))
}

/// The built-in simulator of `robot` with no patient and the probe on its handle (it displaces
/// the handle as a person would), seeded with `seed`.
///
/// # Errors
/// When the simulator cannot start.
fn probed_simulator(robot: &RobotConfig, seed: u64) -> Result<SimDevice> {
    let patient = control_core::config::PatientConfig::builtin("none")?;
    let trajectory = files::protocol(None)?.trajectory;
    let mut sim = Simulator::new(robot, patient, trajectory, seed).context("cannot start the simulator")?;
    sim.attach_probe(ProbeConfig::around(robot.rest_tip_m));
    Ok(SimDevice::new(sim, robot, Vec::new()))
}

/// `identify --json`.
#[derive(Debug, serde::Serialize)]
struct IdentifyJson {
    /// The robot config written.
    out: String,
    /// Eq. 9 per pair.
    pressure_map: [CoeffsJson; 3],
    stiffness_range: [RangeJson; 3],
    /// Per pair.
    fit_rms_pa: [f64; 3],
    /// Every level, in run order.
    levels: Vec<LevelJson>,
}

/// `identify --json`: one pair's eq. 9, `P = a k² + b k + c`.
#[derive(Debug, serde::Serialize)]
struct CoeffsJson {
    a: f64,
    b: f64,
    c: f64,
}

/// `identify --json`: one pair's stiffness range.
#[derive(Debug, serde::Serialize)]
struct RangeJson {
    min_nm_per_rad: f64,
    max_nm_per_rad: f64,
}

/// `identify --json`: one level of the sweep.
#[derive(Debug, serde::Serialize)]
struct LevelJson {
    /// The pair swept, 1 to 3.
    pair: usize,
    mean_pa: [f64; 3],
    pair_stiffness_nm_per_rad: [f64; 3],
    samples: usize,
    excitation_m: f64,
    asymmetry: f64,
}

fn to_json(id: &Identification, out: &Path) -> IdentifyJson {
    IdentifyJson {
        out: out.display().to_string(),
        pressure_map: id.pressure_map.map(|c| CoeffsJson { a: c.a, b: c.b, c: c.c }),
        stiffness_range: id
            .stiffness_range
            .map(|r| RangeJson { min_nm_per_rad: r.min_nm_per_rad, max_nm_per_rad: r.max_nm_per_rad }),
        fit_rms_pa: id.fit_rms_pa,
        levels: id
            .levels
            .iter()
            .map(|l| LevelJson {
                pair: l.pair + 1,
                mean_pa: l.mean_pa,
                pair_stiffness_nm_per_rad: l.pair_stiffness,
                samples: l.samples,
                excitation_m: l.excitation_m,
                asymmetry: l.asymmetry,
            })
            .collect(),
    }
}

fn print_summary(id: &Identification, out: &Path) {
    crate::outln!("pair   a (Pa/(N·m/rad)²)   b (Pa/(N·m/rad))   c (Pa)   range (N·m/rad)   fit RMS (kPa)");
    for j in 0..3 {
        let (c, r) = (id.pressure_map[j], id.stiffness_range[j]);
        crate::outln!(
            "{:>4}   {:>18.3}   {:>16.1}   {:>6.0}   {:>6.3}..{:<7.3}   {:>12.2}",
            j + 1,
            c.a,
            c.b,
            c.c,
            r.min_nm_per_rad,
            r.max_nm_per_rad,
            id.fit_rms_pa[j] / 1000.0
        );
    }
    crate::outln!("wrote {}", crate::text::shown(out));
}

/// The marker comment `identify` puts above `pressure_map`.
const MARKER: &str = "// tonus identify:";

/// The base config text with `pressure_map` and `stiffness_range` replaced by `id`, and a
/// marker comment saying where they came from (replaced on the next run, so re-identifying a
/// file it wrote changes only the numbers).
///
/// # Errors
/// When the base has no top-level `pressure_map` or `stiffness_range` field.
pub fn identified_config(base: &str, id: &Identification, device: &str, plan: &IdentifyPlan) -> Result<String> {
    let mut map = String::from("(\n");
    for c in &id.pressure_map {
        let _ = writeln!(map, "        (a: {:.4}, b: {:.1}, c: {:.1}),", c.a, c.b, c.c);
    }
    map.push_str("    )");
    let mut range = String::from("(\n");
    for r in &id.stiffness_range {
        let _ = writeln!(
            range,
            "        (min_nm_per_rad: {:.4}, max_nm_per_rad: {:.4}),",
            r.min_nm_per_rad, r.max_nm_per_rad
        );
    }
    range.push_str("    )");
    let rms: Vec<String> = id.fit_rms_pa.iter().map(|p| format!("{:.2}", p / 1000.0)).collect();
    let marker = format!(
        "{MARKER} pressure_map and stiffness_range measured by `tonus identify --device {device}` \
         ({} levels per pair, {:.0}-{:.0} kPa; fit RMS {} kPa).",
        plan.levels,
        plan.min_mean_pa / 1000.0,
        plan.max_mean_pa / 1000.0,
        rms.join(" / ")
    );
    let text = replace_field(base, "stiffness_range", &range)?;
    let text = replace_field(&text, "pressure_map", &map)?;
    Ok(set_marker(&text, "pressure_map", &marker))
}

/// Byte ranges of RON code outside comments and strings, scanned once.
fn code_mask(text: &str) -> Vec<bool> {
    let b = text.as_bytes();
    let mut mask = vec![true; b.len()];
    let mut i = 0;
    while i < b.len() {
        let start = i;
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i < b.len() && !(b[i] == b'*' && b.get(i + 1) == Some(&b'/')) {
                i += 1;
            }
            i = (i + 2).min(b.len());
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i = (i + 1).min(b.len());
        } else {
            i += 1;
            continue;
        }
        mask[start..i].iter_mut().for_each(|m| *m = false);
    }
    mask
}

/// Where the value of the top-level field `key` starts and ends (its balanced parentheses).
fn field_value(text: &str, key: &str) -> Option<(usize, usize, usize)> {
    let b = text.as_bytes();
    let mask = code_mask(text);
    let mut depth = 0_i32;
    let mut i = 0;
    while i < b.len() {
        if !mask[i] {
            i += 1;
            continue;
        }
        match b[i] {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth -= 1,
            _ if depth == 1
                && text[i..].starts_with(key)
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) =>
            {
                let after = i + key.len();
                let rest = text[after..].trim_start();
                if let Some(colon) = rest.strip_prefix(':') {
                    let value_start = b.len() - colon.trim_start().len();
                    if b.get(value_start) != Some(&b'(') {
                        return None;
                    }
                    let mut d = 0_i32;
                    for (j, &c) in b.iter().enumerate().skip(value_start) {
                        if !mask[j] {
                            continue;
                        }
                        match c {
                            b'(' | b'[' | b'{' => d += 1,
                            b')' | b']' | b'}' => {
                                d -= 1;
                                if d == 0 {
                                    return Some((i, value_start, j + 1));
                                }
                            }
                            _ => {}
                        }
                    }
                    return None;
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

fn replace_field(text: &str, key: &str, value: &str) -> Result<String> {
    let Some((_, start, end)) = field_value(text, key) else {
        bail!("the base robot config has no `{key}: (...)` field to replace");
    };
    Ok(format!("{}{value}{}", &text[..start], &text[end..]))
}

/// Puts `marker` on the line above the field `key`, replacing an earlier marker there.
fn set_marker(text: &str, key: &str, marker: &str) -> String {
    let Some((key_at, _, _)) = field_value(text, key) else { return text.to_owned() };
    let line_start = text[..key_at].rfind('\n').map_or(0, |p| p + 1);
    let indent = &text[line_start..key_at];
    let before = &text[..line_start];
    let prev_start = before.trim_end_matches('\n').rfind('\n').map_or(0, |p| p + 1);
    let prev = &text[prev_start..line_start];
    let keep = if prev.trim_start().starts_with(MARKER) { prev_start } else { line_start };
    format!("{}{indent}{marker}\n{}", &text[..keep], &text[line_start..])
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "// a comment with pressure_map: (x) in it\nRobotConfig(\n    name: \"pressure_map: (\",\n    \
                        // the map\n    pressure_map: (\n        (a: 0.0, b: 1.0, c: 0.0), // first ) pair\n    ),\n    \
                        other: (pressure_map: (1)),\n)\n";

    #[test]
    fn replaces_only_the_top_level_field_and_keeps_comments() {
        let out = replace_field(BASE, "pressure_map", "(NEW)").expect("found");
        assert!(out.contains("    pressure_map: (NEW),\n"), "{out}");
        assert!(out.contains("// a comment with pressure_map: (x) in it"));
        assert!(out.contains("name: \"pressure_map: (\""));
        assert!(out.contains("other: (pressure_map: (1))"));
        assert!(replace_field(BASE, "stiffness_range", "()").is_err());
    }

    #[test]
    fn the_marker_is_set_once_and_replaced_after() {
        let once = set_marker(BASE, "pressure_map", "// tonus identify: one");
        assert!(once.contains("    // the map\n    // tonus identify: one\n    pressure_map: ("), "{once}");
        let twice = set_marker(&once, "pressure_map", "// tonus identify: two");
        assert!(!twice.contains("one") && twice.contains("// the map\n    // tonus identify: two\n    pressure_map"));
    }
}
