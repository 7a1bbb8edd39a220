//! `tonus export FILE --csv OUT`: one row per tick with a header naming every column with its
//! unit, for spreadsheets and analysis tools.

use crate::disk::files;
use crate::disk::output::WholeFile;
use anyhow::{Context, Result};
use clap::Args;
use control_core::session::Sample;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus export`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct ExportArgs {
    /// Session file.
    pub file: PathBuf,
    /// Write a CSV file here (one row per tick).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write a C3D file here (hand, target, command as points; forces, pressures as analog).
    #[arg(long)]
    pub c3d: Option<PathBuf>,
    /// Replace an existing output file.
    #[arg(long)]
    pub overwrite: bool,
}

/// The CSV header: every column with its unit.
#[must_use]
pub fn csv_header() -> String {
    let mut h = String::from("t_s,stage,safety");
    for name in Sample::VALUE_NAMES {
        h.push(',');
        h.push_str(name);
    }
    h
}

/// Runs `tonus export`.
///
/// # Errors
/// A bad session file or an output that cannot be written.
pub fn run(a: &ExportArgs) -> Result<ExitCode> {
    if a.csv.is_none() && a.c3d.is_none() {
        anyhow::bail!("nothing to export: give --csv OUT and/or --c3d OUT");
    }
    let outputs = [("--csv", a.csv.as_deref()), ("--c3d", a.c3d.as_deref())];
    crate::disk::output::check_paths(&[("FILE", Some(&a.file))], &outputs)?;
    for (option, out) in outputs {
        if let Some(out) = out {
            super::output::check_out(option, out, a.overwrite)?;
        }
    }
    let session = files::load_session(&a.file)?;
    // Each output appears whole, at the end of its writing, or not at all.
    if let Some(out) = &a.c3d {
        let mut file = WholeFile::create(out, a.overwrite).with_context(|| format!("--c3d {}", out.display()))?;
        crate::disk::c3d::write(file.writer(), &session).with_context(|| format!("cannot write {}", out.display()))?;
        file.finish()?;
        let frames = crate::disk::c3d::frames(&session);
        let missing = frames.iter().filter(|f| f.is_none()).count();
        let filled =
            if missing == 0 { String::new() } else { format!(" ({missing} lost to damage, written as invalid)") };
        crate::outln!("wrote {} frames{filled} to {}", frames.len(), crate::text::shown(out));
    }
    let Some(out) = &a.csv else { return Ok(ExitCode::SUCCESS) };
    let mut file = WholeFile::create(out, a.overwrite).with_context(|| format!("--csv {}", out.display()))?;
    write_csv(file.writer(), &session.samples).with_context(|| format!("cannot write {}", out.display()))?;
    file.finish()?;
    crate::outln!("wrote {} rows to {}", session.samples.len(), crate::text::shown(out));
    Ok(ExitCode::SUCCESS)
}

/// The CSV: the header, then a row per sample.
fn write_csv(w: &mut impl Write, samples: &[Sample]) -> std::io::Result<()> {
    writeln!(w, "{}", csv_header())?;
    let mut line = String::with_capacity(400);
    for s in samples {
        use std::fmt::Write as _;
        line.clear();
        let safety = if s.safety == control_core::session::SafetyState::Ok { "ok" } else { "tripped" };
        let _ = write!(line, "{},{},{safety}", s.t_secs, s.stage.name());
        for v in s.values() {
            let _ = write!(line, ",{v}");
        }
        writeln!(w, "{line}")?;
    }
    Ok(())
}
