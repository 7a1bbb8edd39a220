//! `tonus registry rebuild|import|check`: the data folder's index — made anew from the files,
//! fed with session files from elsewhere, checked.

use super::data::DataArgs;
use super::print_json;
use crate::disk::registry::{DataFolder, INDEX_FILE, Indexed, sqlite::SqliteRegistry};
use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `tonus registry`.
#[derive(Debug, Args)]
pub struct RegistryArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: RegistryAction,
}

/// `tonus registry …`.
#[derive(Debug, Subcommand)]
pub enum RegistryAction {
    /// Make the index anew from the patient files and every session under DIR/sessions (a
    /// damaged index is kept aside as `registry.sqlite.damaged-N`).
    Rebuild(RebuildArgs),
    /// Copy the session files of FOLDER into DIR/sessions and register them (files already
    /// registered, by content, are left out; their patients are added when new).
    Import(ImportArgs),
    /// The index's schema version and `PRAGMA integrity_check`.
    Check(RebuildArgs),
}

/// `tonus registry rebuild` and `check`.
#[derive(Debug, Args)]
pub struct RebuildArgs {
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `tonus registry import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The folder of session files.
    pub folder: PathBuf,
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `registry check --json`.
#[derive(Debug, serde::Serialize)]
struct CheckJson {
    index: String,
    schema_version: i64,
    integrity: String,
}

/// Runs `tonus registry`.
///
/// # Errors
/// Folders that cannot be read or written, an index that cannot be opened.
pub fn run(a: &RegistryArgs) -> Result<ExitCode> {
    match &a.action {
        RegistryAction::Rebuild(r) => {
            let dir = r.data.dir()?;
            let done = DataFolder::rebuild(&dir)?;
            say(&done, r.json, &format!("rebuilt the index of {}", dir.display()));
            Ok(ExitCode::SUCCESS)
        }
        RegistryAction::Import(i) => {
            crate::disk::output::check_paths(&[("FOLDER", Some(&i.folder))], &[])?;
            if !i.folder.is_dir() {
                anyhow::bail!("FOLDER {} is not a folder", i.folder.display());
            }
            let mut folder = i.data.open()?;
            let done = folder.import(&i.folder)?;
            say(&done, i.json, &format!("imported {} into {}", i.folder.display(), folder.dir().display()));
            Ok(ExitCode::SUCCESS)
        }
        RegistryAction::Check(r) => {
            let dir = r.data.dir()?;
            let index = dir.join(INDEX_FILE);
            if !index.is_file() {
                anyhow::bail!(
                    "no index in {} (`tonus registry rebuild --data {}` makes one)",
                    dir.display(),
                    dir.display()
                );
            }
            let reg = SqliteRegistry::open(&index)?;
            let out = CheckJson {
                index: index.display().to_string(),
                schema_version: reg.version()?,
                integrity: reg.integrity()?,
            };
            if r.json {
                print_json(&out);
            } else {
                println!("{}: schema version {}, integrity {}", out.index, out.schema_version, out.integrity);
            }
            Ok(if out.integrity == "ok" { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
    }
}

fn say(done: &Indexed, json: bool, what: &str) {
    if json {
        print_json(done);
        return;
    }
    println!("{what}: {} patient(s), {} session(s) registered", done.patients, done.sessions);
    for s in &done.skipped {
        println!("  left out {}: {}", s.file, s.reason);
    }
}
