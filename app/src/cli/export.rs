//! `tonus export FILE --csv OUT`: one row per tick with a header naming every column with its
//! unit, for spreadsheets and analysis tools.

use crate::files;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus export`.
#[derive(Debug, Args)]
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
pub const CSV_HEADER: &str = "t_s,stage,safety,target_x_m,target_y_m,command_x_m,command_y_m,tip_x_m,tip_y_m,\
tip_vx_m_per_s,tip_vy_m_per_s,theta1_rad,theta2_rad,force_x_n,force_y_n,p1_flexor_pa,p1_extensor_pa,\
p2_flexor_pa,p2_extensor_pa,p3_flexor_pa,p3_extensor_pa,alpha";

/// Runs `tonus export`.
///
/// # Errors
/// A bad session file or an output that cannot be written.
pub fn run(a: &ExportArgs) -> Result<ExitCode> {
    if a.csv.is_none() && a.c3d.is_none() {
        anyhow::bail!("nothing to export: give --csv OUT and/or --c3d OUT");
    }
    for out in a.csv.iter().chain(&a.c3d) {
        super::check_out(out, a.overwrite)?;
    }
    let session = files::load_session(&a.file)?;
    if let Some(out) = &a.c3d {
        let file = std::fs::File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
        let mut w = std::io::BufWriter::new(file);
        crate::c3d::write(&mut w, &session)
            .and_then(|()| w.flush())
            .with_context(|| format!("cannot write {}", out.display()))?;
        println!("wrote {} frames to {}", session.samples.len(), out.display());
    }
    let Some(out) = &a.csv else { return Ok(ExitCode::SUCCESS) };
    let file = std::fs::File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let err = || format!("cannot write {}", out.display());
    writeln!(w, "{CSV_HEADER}").with_context(err)?;
    for s in &session.samples {
        let p = s.pressures_pa;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.t_secs,
            s.stage.name(),
            if s.safety == control_core::session::SafetyState::Ok { "ok" } else { "tripped" },
            s.target_m.x,
            s.target_m.y,
            s.command_m.x,
            s.command_m.y,
            s.tip_m.x,
            s.tip_m.y,
            s.tip_velocity_m_per_s.x,
            s.tip_velocity_m_per_s.y,
            s.joints.theta1_rad,
            s.joints.theta2_rad,
            s.force_n.x,
            s.force_n.y,
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            s.alpha
        )
        .with_context(err)?;
    }
    w.flush().with_context(err)?;
    println!("wrote {} rows to {}", session.samples.len(), out.display());
    Ok(ExitCode::SUCCESS)
}
