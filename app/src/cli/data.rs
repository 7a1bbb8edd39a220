//! `--data DIR`, the data folder of patients and sessions (see `disk::registry`), shared by
//! every command that uses it; and where a session command records: its `--out` file, or a
//! new file in the data folder that is registered when the session ends.

use crate::disk::registry::{DataFolder, default_data_dir};
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// `--data DIR`.
#[derive(Debug, Clone, clap::Args)]
pub struct DataArgs {
    /// The data folder (patients, sessions and their index). Default: the platform's data
    /// folder for Tonus (`~/.local/share/tonus` on Linux).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
}

impl DataArgs {
    /// The folder given, or the platform's.
    ///
    /// # Errors
    /// When there is no platform data folder.
    pub fn dir(&self) -> Result<PathBuf> {
        self.data.clone().map_or_else(default_data_dir, Ok)
    }

    /// The data folder, opened.
    ///
    /// # Errors
    /// As [`DataFolder::open`].
    pub fn open(&self) -> Result<DataFolder> {
        DataFolder::open(&self.dir()?)
    }

    /// The data folder, opened to read: a `--data` folder must be one already (a mistyped
    /// path is an error, not an empty folder made there); the platform's is made when missing.
    ///
    /// # Errors
    /// A `--data` that is not a data folder, or as [`DataFolder::open`].
    pub fn open_existing(&self) -> Result<DataFolder> {
        if let Some(dir) = &self.data {
            match std::fs::metadata(dir) {
                Err(_) => bail!(
                    "no data folder at {} (`tonus patient add PSEUDONYM --data {}` makes one)",
                    dir.display(),
                    dir.display()
                ),
                Ok(m) if !m.is_dir() => bail!("the data folder {} is not a folder", dir.display()),
                Ok(_) if !crate::disk::output::is_data_folder(dir) => bail!(
                    "{} is not a data folder: it holds no registry.sqlite, nor patients/ and sessions/",
                    dir.display()
                ),
                Ok(_) => {}
            }
        }
        self.open()
    }
}

/// Where a session command records.
pub enum Destination {
    /// `--out FILE`: the file, not registered.
    File(PathBuf),
    /// The data folder: a new file for the patient, registered at the end.
    Data {
        /// The folder.
        folder: Box<DataFolder>,
        /// The patient.
        pseudonym: String,
        /// The file, once claimed.
        path: Option<PathBuf>,
    },
}

impl Destination {
    /// `--out` when given (not with `--data`), else the data folder (`--data` or the
    /// platform's), whose patient `pseudonym` must be known.
    ///
    /// # Errors
    /// `--out` with `--data`, an unknown patient, or a data folder that cannot be opened.
    pub fn choose(out: Option<&Path>, data: &DataArgs, pseudonym: &str) -> Result<Self> {
        match (out, &data.data) {
            (Some(_), Some(_)) => {
                bail!(
                    "--out and --data: with --data the session is recorded in the data folder's sessions; leave --out out"
                )
            }
            (Some(out), None) => Ok(Self::File(out.to_owned())),
            (None, _) => {
                let folder = data.open()?;
                folder.known_patient(pseudonym)?;
                Ok(Self::Data { folder: Box::new(folder), pseudonym: pseudonym.to_owned(), path: None })
            }
        }
    }

    /// The `--out` file given, if any (for the checks of inputs against outputs).
    #[must_use]
    pub fn given_file(&self) -> Option<&Path> {
        match self {
            Self::File(p) => Some(p),
            Self::Data { .. } => None,
        }
    }

    /// The file to record into: `--out`, or a new one claimed in the data folder.
    ///
    /// # Errors
    /// When the data folder cannot take a new file.
    pub fn path(&mut self) -> Result<PathBuf> {
        match self {
            Self::File(p) => Ok(p.clone()),
            Self::Data { folder, pseudonym, path } => {
                if let Some(p) = path {
                    return Ok(p.clone());
                }
                let p = folder.claim_session_path(pseudonym)?;
                *path = Some(p.clone());
                Ok(p)
            }
        }
    }

    /// Where each block of `plan` starts: the levels the patient's last session of the plan
    /// (in the data folder) left them at, and that session's file; nothing for `--out`.
    #[must_use]
    pub fn plan_levels(&self, plan: &control_core::config::Plan) -> (Vec<Option<f64>>, Option<String>) {
        let Self::Data { folder, pseudonym, .. } = self else { return (Vec::new(), None) };
        folder.plan_levels(pseudonym, plan)
    }

    /// After the recording is closed: registers it in the data folder (nothing for `--out`).
    /// Returns the index's name of the file.
    ///
    /// # Errors
    /// When it cannot be registered; the file is kept and `tonus registry rebuild` registers it.
    pub fn register(&mut self) -> Result<Option<String>> {
        let Self::Data { folder, path: Some(path), .. } = self else { return Ok(None) };
        match folder.register(path) {
            Ok(e) => Ok(Some(e.file)),
            Err(e) => Err(e.context(format!(
                "the session is saved in {} but not registered; `tonus registry rebuild --data {}` registers it",
                path.display(),
                folder.dir().display()
            ))),
        }
    }
}
