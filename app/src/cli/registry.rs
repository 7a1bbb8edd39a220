//! `tonus registry rebuild|import|check`: the data folder's index — made anew from the files,
//! fed with session files from elsewhere, checked.

use super::data::DataArgs;
use super::output::print_json;
use crate::disk::registry::{DataFolder, Indexed};
use crate::text::printable;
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
    /// The index's schema version and `PRAGMA integrity_check`, and the index against the
    /// files (every patient, session and plan file registered, nothing registered that is
    /// gone or changed), and the patients whose pseudonyms look alike. Exit 1 on any finding.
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
            let done = match (folder.import(&i.folder), crate::signals::signal_received()) {
                (Ok(done), _) => done,
                // Stopped by a signal: it ends as the signal would have ended it (130 for
                // SIGINT), as it does when the signal comes while it is not looking.
                (Err(e), Some(sig)) => {
                    crate::errln!("tonus: {e:#}");
                    return Ok(ExitCode::from(u8::try_from(128 + sig).unwrap_or(2)));
                }
                (Err(e), None) => return Err(e),
            };
            say(&done, i.json, &format!("imported {} into {}", i.folder.display(), folder.dir().display()));
            Ok(ExitCode::SUCCESS)
        }
        RegistryAction::Check(r) => {
            let dir = r.data.dir()?;
            let out = crate::disk::registry::check::check(&dir)?;
            if r.json {
                print_json(&out);
            } else {
                say_checked(&out);
            }
            Ok(if out.ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
    }
}

/// What `registry check` without `--json` says: the index's soundness, whether it and the
/// files agree, and each place they do not.
fn say_checked(out: &crate::disk::registry::check::CheckJson) {
    let agree = if out.integrity != "ok" {
        String::new()
    } else if out.drift.is_empty() {
        format!(
            ", index and files agree ({} patient(s), {} session file(s), {} plan(s))",
            out.patients, out.sessions, out.plans
        )
    } else if out.drift.iter().any(|d| d.problem.contains("cannot be read")) {
        // A rebuild by this user would be refused (it would drop what it cannot read).
        format!(
            ", index and files disagree in {} place(s); some files cannot be read by this user: check, \
             and rebuild, as a user who can read every file",
            out.drift.len()
        )
    } else {
        format!(", index and files disagree in {} place(s) (`tonus registry rebuild` mends it)", out.drift.len())
    };
    crate::outln!("{}: schema version {}, integrity {}{agree}", out.index, out.schema_version, out.integrity);
    for d in &out.drift {
        crate::outln!("  {}: {}", printable(&d.file), printable(&d.problem));
    }
    for group in &out.look_alikes {
        let names: Vec<String> = group.iter().map(|p| format!("\"{}\"", printable(p))).collect();
        crate::outln!("  look-alike patients (one person?): {}", names.join(", "));
    }
    for n in &out.notes {
        crate::outln!("  note: {} is not registered: {}", printable(&n.file), printable(&n.reason));
    }
}

fn say(done: &Indexed, json: bool, what: &str) {
    if json {
        print_json(done);
        return;
    }
    crate::outln!("{what}: {} patient(s), {} session(s) registered", done.patients, done.sessions);
    for s in &done.skipped {
        crate::outln!("  left out {}: {}", printable(&s.file), printable(&s.reason));
    }
}
