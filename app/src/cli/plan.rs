//! `tonus plan add FILE [--patient P]` and `tonus plan list [--patient P] [--json]`: the
//! therapy plans a data folder keeps, for every patient or for one (the console's plan chooser
//! offers them).

use super::data::DataArgs;
use super::output::print_json;
use crate::disk::registry::PlanEntry;
use crate::text::printable;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::process::ExitCode;

/// Arguments of `tonus plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: PlanAction,
}

/// `tonus plan …`.
#[derive(Debug, Subcommand)]
pub enum PlanAction {
    /// Keep a therapy plan (RON, checked first) in the data folder: for every patient, or with
    /// `--patient` for one. A plan file of the same name is never replaced.
    Add(AddArgs),
    /// The plans for every patient, and with `--patient` that patient's own.
    List(ListArgs),
}

/// `tonus plan add`.
#[derive(Debug, Args)]
pub struct AddArgs {
    /// The plan file (RON).
    pub file: std::path::PathBuf,
    /// Keep it for this patient only (who must have been added).
    #[arg(long, value_parser = super::args::pseudonym)]
    pub patient: Option<String>,
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print the plan's entry as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `tonus plan list`.
#[derive(Debug, Args)]
pub struct ListArgs {
    /// Also this patient's own plans.
    #[arg(long, value_parser = super::args::pseudonym)]
    pub patient: Option<String>,
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print `{"plans": [...]}` as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `plan list --json`.
#[derive(Debug, serde::Serialize)]
struct ListJson<'a> {
    data: String,
    plans: &'a [PlanEntry],
}

/// Runs `tonus plan`.
///
/// # Errors
/// A bad plan, an unknown patient, a plan file of that name there already, or a data folder
/// that cannot be used.
pub fn run(a: &PlanArgs) -> Result<ExitCode> {
    match &a.action {
        PlanAction::Add(a) => add(a),
        PlanAction::List(a) => list(a),
    }
}

fn add(a: &AddArgs) -> Result<ExitCode> {
    let mut folder = a.data.open()?;
    let entry = folder.add_plan(&a.file, a.patient.as_deref())?;
    if a.json {
        print_json(&entry);
    } else {
        let whose =
            entry.pseudonym.as_deref().map_or_else(|| "every patient".to_owned(), |p| format!("\"{}\"", printable(p)));
        crate::outln!("kept the plan \"{}\" for {whose} as {}", printable(&entry.name), entry.file);
    }
    Ok(ExitCode::SUCCESS)
}

fn list(a: &ListArgs) -> Result<ExitCode> {
    let folder = a.data.open_existing()?;
    if let Some(p) = &a.patient {
        folder.known_patient(p)?;
    }
    // The files are the truth: listed from them, whatever the index holds.
    let plans = folder.plan_entries(a.patient.as_deref())?;
    if a.json {
        print_json(&ListJson { data: folder.dir().display().to_string(), plans: &plans });
        return Ok(ExitCode::SUCCESS);
    }
    crate::outln!("{} plan(s) in {}", plans.len(), crate::text::shown(folder.dir()));
    for p in &plans {
        crate::outln!(
            "  {:<40} {:<28} {:>3} block(s) {:>6.0} s  {}",
            printable(&p.file),
            printable(&p.name),
            p.blocks,
            p.duration_secs,
            p.pseudonym.as_deref().map_or_else(|| "every patient".into(), printable)
        );
    }
    Ok(ExitCode::SUCCESS)
}
