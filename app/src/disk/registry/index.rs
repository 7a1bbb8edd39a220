//! What the index keeps of a session file: who, when, how long, its content hash, its metrics
//! per stage (with the movement-to-movement spread that tells progress from noise) and its
//! impedance assessments.

use anyhow::{Context, Result, bail};
use control_core::model::math::Vec2;
use control_core::model::stage::Stage;
use control_core::session::metrics::{SegmentMetrics, segment_metrics};
use control_core::session::movement::{self, MovementSummary};
use control_core::session::{EventKind, Sample};
use serde::{Deserialize, Serialize};
use sha2::Digest;
use std::path::{Path, PathBuf};

/// One registered session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionEntry {
    /// The file, relative to the data folder (`sessions/…`), `/`-separated.
    pub file: String,
    /// SHA-256 of the file's bytes, hexadecimal.
    pub content_hash: String,
    /// The patient's pseudonym recorded in the file.
    pub pseudonym: String,
    /// When it started, seconds since 1970 (the file's modification time for files from before
    /// the start was recorded).
    pub started_unix_secs: u64,
    /// Length, s.
    pub duration_secs: f64,
    /// Metrics per stage, in the order the stages were first seen.
    pub stages: Vec<StageSummary>,
    /// The impedance assessments recorded in it.
    pub assessments: Vec<AssessmentEntry>,
}

/// A session's metrics over all its segments of one stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    /// The stage's name.
    pub stage: String,
    /// Time in the stage, s (tripped samples left out).
    pub duration_secs: f64,
    /// Samples in the stage.
    pub samples: usize,
    /// Mean |tip − target|, m.
    pub mean_distance_m: f64,
    /// Mean |error along the movement|, m.
    pub mean_abs_error_movement_m: f64,
    /// Mean |error across the movement|, m.
    pub mean_abs_error_cross_m: f64,
    /// Mean |force along the movement|, N.
    pub mean_abs_force_movement_n: f64,
    /// The clinical movement metrics over the stage's whole movements (the target's
    /// half-cycles, or its jumps in the reach stage), with the movement-to-movement spread of
    /// the error that tells progress from noise.
    pub movement: MovementSummary,
    /// Reach stage: trials, mean `t_v` and `E`.
    pub reach: Option<control_core::session::metrics::ReachMetrics>,
    /// The force dead band in force at the end of the stage's last segment (the assistance a
    /// plan's progression reached, or the therapist set: lower is more help), N; active-assistive
    /// and active only.
    #[serde(default)]
    pub dead_band_end_n: Option<f64>,
}

/// An impedance assessment recorded in a session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AssessmentEntry {
    /// When in the session, s.
    pub t_secs: f64,
    /// The posture held, m.
    pub posture_m: [f64; 2],
    /// `M_e`, kg.
    pub mass_kg: [[f64; 2]; 2],
    /// `B_e`, N·s/m.
    pub damping_ns_per_m: [[f64; 2]; 2],
    /// `K_e`, N/m.
    pub stiffness_n_per_m: [[f64; 2]; 2],
    /// The fit's R².
    pub r_squared: f64,
}

/// Most entries a walk of the sessions folder visits: a folder of this many is not a clinic's
/// (a bind mount of the whole disk, a generated maze) and the walk stops there, saying so.
pub const MAX_WALK_ENTRIES: usize = 200_000;
/// Deepest folder a walk of the sessions folder enters (`sessions/` is depth 0).
pub const MAX_WALK_DEPTH: usize = 16;

/// The session files under `dir` (its subfolders too, hidden ones left out), sorted, and what
/// the walk left out with why: symbolic links (never followed: a `loop -> .` would count every
/// session again, and `/proc/self` walks the whole file system), folders deeper than
/// [`MAX_WALK_DEPTH`], a folder seen twice (a bind mount onto itself), and everything after
/// [`MAX_WALK_ENTRIES`] entries.
///
/// # Errors
/// When `dir` itself cannot be read (a subfolder that cannot be read is left out, with why).
pub fn session_files(dir: &Path) -> Result<(Vec<PathBuf>, Vec<super::Skipped>)> {
    use std::os::unix::fs::MetadataExt;
    let mut out = Vec::new();
    let mut skipped = Vec::new();
    let mut seen: std::collections::HashSet<(u64, u64)> = std::collections::HashSet::new();
    let mut visited = 0usize;
    let top = std::fs::symlink_metadata(dir).with_context(|| format!("cannot read the folder {}", dir.display()))?;
    if !top.is_dir() {
        bail!("{} is not a folder (a symbolic link is not followed)", dir.display());
    }
    let mut stack = vec![(dir.to_owned(), 0usize)];
    while let Some((d, depth)) = stack.pop() {
        let Ok(meta) = std::fs::symlink_metadata(&d) else { continue };
        if !seen.insert((meta.dev(), meta.ino())) {
            skipped.push(super::Skipped {
                file: d.display().to_string(),
                reason: "a folder seen already in this walk".into(),
            });
            continue;
        }
        let entries = match std::fs::read_dir(&d) {
            Ok(e) => e,
            Err(e) if depth == 0 => return Err(e).with_context(|| format!("cannot read the folder {}", d.display())),
            Err(e) => {
                skipped.push(super::Skipped { file: d.display().to_string(), reason: format!("cannot be read: {e}") });
                continue;
            }
        };
        for e in entries {
            let Ok(e) = e else { continue };
            visited += 1;
            if visited > MAX_WALK_ENTRIES {
                skipped.push(super::Skipped {
                    file: d.display().to_string(),
                    reason: format!("the walk stopped after {MAX_WALK_ENTRIES} entries; the rest is left out"),
                });
                out.sort();
                return Ok((out, skipped));
            }
            let p = e.path();
            // Hidden files are work in progress (a session being rewritten with its
            // assessment, `.NAME.assessed`; an import's copy), never sessions of their own.
            if p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')) {
                continue;
            }
            let Ok(kind) = e.file_type() else { continue };
            match met(p, kind, depth) {
                Met::Session(p) => out.push(p),
                Met::Folder(p) => stack.push((p, depth + 1)),
                Met::LeftOut(s) => skipped.push(s),
                Met::Nothing => {}
            }
        }
    }
    out.sort();
    Ok((out, skipped))
}

/// What the walk of [`session_files`] makes of an entry.
enum Met {
    /// A session file.
    Session(PathBuf),
    /// A folder to walk.
    Folder(PathBuf),
    /// Left out, with why.
    LeftOut(super::Skipped),
    /// Not a session (and not one that could not be read).
    Nothing,
}

/// What the walk makes of the entry `p` of kind `kind` in a folder at `depth`.
fn met(p: PathBuf, kind: std::fs::FileType, depth: usize) -> Met {
    if kind.is_symlink() {
        Met::LeftOut(super::Skipped {
            file: p.display().to_string(),
            reason: "a symbolic link: not followed (copy the file in, or `tonus registry import` it)".into(),
        })
    } else if kind.is_dir() {
        if depth + 1 > MAX_WALK_DEPTH {
            Met::LeftOut(super::Skipped {
                file: p.display().to_string(),
                reason: format!("deeper than {MAX_WALK_DEPTH} folders: not walked"),
            })
        } else {
            Met::Folder(p)
        }
    } else if kind.is_file() && crate::disk::recording::looks_like_mcap(&p) {
        Met::Session(p)
    } else if kind.is_file()
        && let Err(e) = crate::disk::regular::open_regular(&p)
    {
        // A file that cannot be opened may be a session all the same: named, not
        // taken for gone (a rebuild by someone who can read it keeps it).
        Met::LeftOut(super::Skipped { file: p.display().to_string(), reason: format!("cannot be read: {e}") })
    } else {
        Met::Nothing
    }
}

/// The index entry of the session file `path`; `file` is `path` relative to `data_dir` when
/// it lies inside it. A file still being recorded is refused (it is registered when it ends).
///
/// # Errors
/// A file that cannot be read, is not a session, or is being recorded.
pub fn entry_of(data_dir: &Path, path: &Path) -> Result<SessionEntry> {
    if crate::disk::regular::being_written(path) {
        bail!("{} is being recorded by another process; it is registered when it ends", path.display());
    }
    let bytes = read_session_file(path)?;
    let mtime = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_secs());
    let file = path.strip_prefix(data_dir).unwrap_or(path);
    let file = file.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect::<Vec<_>>().join("/");
    entry_of_bytes(file, &bytes, mtime).with_context(|| format!("{}", path.display()))
}

/// The index entry of a session file's `bytes`, named `file`, modified at `mtime_unix_secs`
/// (its start when the file does not record one). A stage whose metrics are not finite numbers
/// (samples holding NaN or ∞) is left out of the entry, with a warning on stderr: the session
/// and the patient's other sessions stay readable.
///
/// # Errors
/// Bytes that are not a session.
pub fn entry_of_bytes(file: String, bytes: &[u8], mtime_unix_secs: u64) -> Result<SessionEntry> {
    let content_hash = content_hash(bytes);
    let recovered = crate::disk::recording::read(bytes)?;
    let session = recovered.session;
    let h = &session.header;
    let u = h.protocol.trajectory.movement_dir();
    let segments = segment_metrics(&session.samples, u, h.dt_secs);
    let assessments = session
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Assessment { posture_m, mass_kg, damping_ns_per_m, stiffness_n_per_m, r_squared, .. } => {
                Some(AssessmentEntry {
                    t_secs: e.t_secs,
                    posture_m: *posture_m,
                    mass_kg: *mass_kg,
                    damping_ns_per_m: *damping_ns_per_m,
                    stiffness_n_per_m: *stiffness_n_per_m,
                    r_squared: *r_squared,
                })
            }
            _ => None,
        })
        .filter(|a: &AssessmentEntry| finite_json(a))
        .collect();
    let stages = stage_summaries(&segments, &session.samples, u, h.dt_secs)
        .into_iter()
        .map(|s| StageSummary { dead_band_end_n: dead_band_at_end(&session.events, &h.protocol, &segments, &s.stage), ..s })
        .filter(|s| {
            let ok = finite_json(s);
            if !ok {
                crate::errln!(
                    "tonus: warning: {file}: the {} stage's metrics are not finite numbers (its samples hold NaN or ∞); left out of the index",
                    s.stage
                );
            }
            ok
        })
        .collect();
    let duration_secs = session.samples.len() as f64 * h.dt_secs;
    Ok(SessionEntry {
        file,
        content_hash,
        pseudonym: h.patient_pseudonym.clone(),
        started_unix_secs: h.started_unix_secs.unwrap_or(mtime_unix_secs),
        duration_secs: if duration_secs.is_finite() { duration_secs } else { 0.0 },
        stages,
        assessments,
    })
}

/// Whether `v` reads back from its JSON: a number that is not finite is written as `null`,
/// which a plain `f64` field cannot read (an `Option<f64>` reads it as "none").
fn finite_json<T: Serialize + serde::de::DeserializeOwned>(v: &T) -> bool {
    serde_json::to_string(v).is_ok_and(|j| serde_json::from_str::<T>(&j).is_ok())
}

/// The force dead band in force at the end of the last segment of the stage named `stage`
/// (active-assistive and active only: elsewhere the patient's force drives nothing): the last
/// edit of it before then, else the protocol's.
fn dead_band_at_end(
    events: &[control_core::session::Event],
    protocol: &control_core::config::Protocol,
    segments: &[SegmentMetrics],
    stage: &str,
) -> Option<f64> {
    let st: Stage = stage.parse().ok()?;
    // The dead band acts only where the patient's force drives the command.
    if !matches!(st, Stage::ActiveAssistive | Stage::Active) {
        return None;
    }
    let end = segments.iter().filter(|s| s.stage == st).map(|s| s.start_secs + s.duration_secs).fold(0.0, f64::max);
    // An edit at the stage's last instant is the next block's (its start).
    let name = control_core::runtime::Param::DeadBand.name();
    control_core::session::plan::last_edit(events, &name, f64::NEG_INFINITY, end - 1e-6)
        .or(Some(protocol.command.dead_band_n))
}

/// The content hash the index keeps of a file's bytes: SHA-256, hexadecimal.
#[must_use]
pub fn content_hash(bytes: &[u8]) -> String {
    hex(&sha2::Sha256::digest(bytes))
}

/// The bytes of the session file at `path`, read as the session reader takes a file from disk
/// ([`crate::disk::recording::source::load`]: a device or fifo refused unopened, a file of a
/// few real records and gigabytes of holes not read whole). The registry takes a file whole or
/// not at all: one with bytes past its records that are not read is refused, naming them.
///
/// # Errors
/// When the file cannot be read, is not a regular file, or holds what is not read.
pub fn read_session_file(path: &Path) -> Result<Vec<u8>> {
    let loaded =
        crate::disk::recording::source::load(path).with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(note) = loaded.unread_note() {
        bail!("{}: {note}; not registered", path.display());
    }
    Ok(loaded.bytes)
}

/// The [`content_hash`] of the whole file at `path`, read in pieces (whatever its size, a few
/// kilobytes are held), opened without waiting on a fifo; `None` for what is not a regular
/// file or cannot be read.
#[must_use]
pub fn file_hash(path: &Path) -> Option<String> {
    use std::io::Read as _;
    let file = crate::disk::regular::open_regular(path).ok()?;
    let (mut hasher, mut file, mut buf) = (sha2::Sha256::new(), file, vec![0_u8; 64 << 10]);
    loop {
        match file.read(&mut buf) {
            Ok(0) => return Some(hex(&hasher.finalize())),
            Ok(n) => hasher.update(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => return None,
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::with_capacity(bytes.len() * 2), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// Per stage, in the order first seen: the segments' metrics weighted by their samples, and
/// the movements of the samples in that stage.
#[must_use]
pub fn stage_summaries(segments: &[SegmentMetrics], samples: &[Sample], u: Vec2, dt_secs: f64) -> Vec<StageSummary> {
    let mut order: Vec<Stage> = Vec::new();
    for s in segments {
        if !order.contains(&s.stage) {
            order.push(s.stage);
        }
    }
    let moves = movement::movement_metrics(samples, u, dt_secs);
    order
        .into_iter()
        .map(|stage| {
            let segs: Vec<&SegmentMetrics> = segments.iter().filter(|s| s.stage == stage).collect();
            let n: usize = segs.iter().map(|s| s.samples).sum();
            let w = n.max(1) as f64;
            let mean = |f: fn(&SegmentMetrics) -> f64| segs.iter().map(|s| f(s) * s.samples as f64).sum::<f64>() / w;
            StageSummary {
                stage: stage.name().to_owned(),
                duration_secs: segs.iter().map(|s| s.duration_secs).sum(),
                samples: n,
                mean_distance_m: mean(|s| s.mean_distance_m),
                mean_abs_error_movement_m: mean(|s| s.mean_abs_error_movement_m),
                mean_abs_error_cross_m: mean(|s| s.mean_abs_error_cross_m),
                mean_abs_force_movement_n: mean(|s| s.mean_abs_force_movement_n),
                movement: movement::summary(&moves, stage),
                reach: combined_reach(&segs),
                dead_band_end_n: None,
            }
        })
        .collect()
}

/// The reach metrics of several segments of one stage, pooled by trials.
fn combined_reach(segs: &[&SegmentMetrics]) -> Option<control_core::session::metrics::ReachMetrics> {
    let parts: Vec<_> = segs.iter().filter_map(|s| s.reach).collect();
    if parts.len() <= 1 {
        return parts.first().copied();
    }
    let trials: usize = parts.iter().map(|r| r.trials).sum();
    let pooled = |f: fn(&control_core::session::metrics::ReachMetrics) -> Option<f64>| {
        let (sum, n) = parts
            .iter()
            .filter_map(|r| f(r).map(|v| (v * r.trials as f64, r.trials)))
            .fold((0.0, 0usize), |(s, n), (v, t)| (s + v, n + t));
        (n > 0).then(|| sum / n as f64)
    };
    Some(control_core::session::metrics::ReachMetrics {
        trials,
        t_v_secs_mean: pooled(|r| r.t_v_secs_mean),
        error_m_mean: pooled(|r| r.error_m_mean),
        // The spread of pooled trials is not the mean of spreads; left out.
        t_v_secs_sd: None,
        error_m_sd: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A target moving `0.04 sin(ω t)` along y, 100 samples a second, the tip 2 mm behind along
    /// the movement in the first half-cycles and 4 mm in the later ones.
    fn tracking(secs: f64, omega: f64) -> Vec<Sample> {
        let n = (secs * 100.0) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                let y = 0.04 * (omega * t).sin();
                let lag = if t < 2.0 * std::f64::consts::PI / omega { 0.002 } else { 0.004 };
                Sample {
                    t_secs: t,
                    stage: Stage::Active,
                    target_m: Vec2::new(0.35, y),
                    tip_m: Vec2::new(0.35, y - lag),
                    ..Sample::default()
                }
            })
            .collect()
    }

    #[test]
    fn a_stage_summary_carries_the_movement_spread() {
        let samples = tracking(5.0, std::f64::consts::PI);
        let u = Vec2::new(0.0, 1.0);
        let segs = segment_metrics(&samples, u, 0.01);
        let s = stage_summaries(&segs, &samples, u, 0.01);
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].stage, "active");
        assert_eq!(s[0].movement.movements, 4);
        // Movements of 2, ~3, 4, 4 mm: their sample s.d. (worked with 3.0 for the second:
        // mean 3.25, squares 1.5625 + 0.0625 + 0.5625 + 0.5625 = 2.75, /3, √ = 0.957 mm).
        let sd = s[0].movement.error_movement_m_sd.expect("sd");
        assert!((sd - 0.000_957).abs() < 0.000_05, "{sd}");
        assert!((s[0].duration_secs - 5.0).abs() < 0.02, "{}", s[0].duration_secs);
    }

    #[test]
    fn hashes_are_hexadecimal_sha256() {
        // SHA-256 of "abc" (FIPS 180-2, appendix B.1).
        assert_eq!(
            hex(&sha2::Sha256::digest(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
