//! `tonus patient add PSEUDONYM [--affected-side left|right] [--notes TEXT]` and
//! `tonus patient list [--json]`: the patients of a data folder.

use super::data::DataArgs;
use super::output::print_json;
use crate::disk::registry::{AffectedSide, Patient};
use crate::text::printable;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::process::ExitCode;

/// Arguments of `tonus patient`.
#[derive(Debug, Args)]
pub struct PatientArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: PatientAction,
}

/// `tonus patient …`.
#[derive(Debug, Subcommand)]
pub enum PatientAction {
    /// Add a patient, known by a pseudonym only. Tonus cannot tell a pseudonym from a real
    /// name and does not try: choosing one that identifies nobody is the clinic's duty.
    Add(AddArgs),
    /// The patients of the data folder, by pseudonym.
    List(ListArgs),
}

/// `tonus patient add`.
#[derive(Debug, Args)]
pub struct AddArgs {
    /// The pseudonym (unique in the data folder; no control characters; never a name).
    #[arg(value_parser = super::args::pseudonym)]
    pub pseudonym: String,
    /// The affected side: left or right.
    #[arg(long, value_parser = parse_side)]
    pub affected_side: Option<AffectedSide>,
    /// Free notes (no names: they are stored beside the pseudonym).
    #[arg(long, default_value = "")]
    pub notes: String,
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print the patient as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `tonus patient list`.
#[derive(Debug, Args)]
pub struct ListArgs {
    /// The data folder.
    #[command(flatten)]
    pub data: DataArgs,
    /// Print `{"patients": [...]}` as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_side(s: &str) -> Result<AffectedSide, String> {
    AffectedSide::parse(s).ok_or_else(|| format!("expected left or right, got '{}'", printable(s)))
}

/// `patient list --json`.
#[derive(Debug, serde::Serialize)]
struct ListJson<'a> {
    data: String,
    patients: &'a [Patient],
}

/// Runs `tonus patient`.
///
/// # Errors
/// A duplicate pseudonym, notes with control characters, or a data folder that cannot be used.
pub fn run(a: &PatientArgs) -> Result<ExitCode> {
    match &a.action {
        PatientAction::Add(a) => add(a),
        PatientAction::List(a) => list(a),
    }
}

fn add(a: &AddArgs) -> Result<ExitCode> {
    if a.notes.chars().any(|c| c.is_control() && c != '\n') {
        anyhow::bail!("--notes holds control characters other than line breaks (in \"{}\")", printable(&a.notes));
    }
    let mut folder = a.data.open()?;
    let p = Patient {
        pseudonym: a.pseudonym.clone(),
        affected_side: a.affected_side,
        notes: a.notes.clone(),
        created_unix_secs: crate::disk::dates::unix_now().unwrap_or(0),
    };
    folder.add_patient(&p)?;
    if a.json {
        print_json(&p);
    } else {
        crate::outln!(
            "added patient \"{}\" to {} (pseudonyms are not checked for looking like real names)",
            printable(&p.pseudonym),
            folder.dir().display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn list(a: &ListArgs) -> Result<ExitCode> {
    let folder = a.data.open_existing()?;
    let patients = folder.registry().patients()?;
    if a.json {
        print_json(&ListJson { data: folder.dir().display().to_string(), patients: &patients });
        return Ok(ExitCode::SUCCESS);
    }
    crate::outln!("{} patient(s) in {}", patients.len(), crate::text::shown(folder.dir()));
    for p in &patients {
        let sessions = folder.registry().sessions_of(&p.pseudonym)?.len();
        crate::outln!(
            "  {:<16} {:<6} {:>4} session(s)  {}",
            printable(&p.pseudonym),
            p.affected_side.map_or("-", AffectedSide::name),
            sessions,
            printable(&p.notes)
        );
    }
    Ok(ExitCode::SUCCESS)
}
