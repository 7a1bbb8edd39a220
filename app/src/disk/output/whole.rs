//! [`WholeFile`]: a whole-file output (CSV, C3D, RON, HTML) written as a partial file beside
//! its path and renamed over it only when all of it is on disk.

use super::check::{exists, not_a_special_file_at};
use super::disk_file::DiskFile;
use super::partial::{Pinned, folder_of, new_partial};
use anyhow::{Context, Result, bail};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A whole-file output being written beside its path; see the [module](super) doc.
#[derive(Debug)]
pub struct WholeFile {
    path: PathBuf,
    /// The partial file and the output, through the pinned folder.
    pub(super) partial: PathBuf,
    target: PathBuf,
    overwrite: bool,
    out: Option<BufWriter<DiskFile>>,
    _folder: Pinned,
}

impl WholeFile {
    /// Starts writing `path` (the file appears at [`WholeFile::finish`]). An existing `path` is
    /// replaced only with `overwrite`.
    ///
    /// # Errors
    /// `path` exists without `overwrite`, another process is writing it, or the partial file
    /// cannot be created.
    pub fn create(path: &Path, overwrite: bool) -> Result<Self> {
        let Some(name) = path.file_name() else { bail!("{} is not a file name", path.display()) };
        let folder = Pinned::open(folder_of(path), "the output", path)?;
        let target = folder.via.join(name);
        let (file, partial) = new_partial(&folder.via, name, path)?;
        if let Err(e) = not_a_special_file_at("the output", &target, path) {
            let _ = std::fs::remove_file(&partial);
            return Err(e);
        }
        if exists(&target) && !overwrite {
            let _ = std::fs::remove_file(&partial);
            bail!("{} exists; pass --overwrite to replace it", path.display());
        }
        // Removed if a signal ends the process before it is whole.
        crate::signals::register_partial(&partial);
        Ok(Self {
            path: path.to_owned(),
            partial,
            target,
            overwrite,
            out: Some(BufWriter::new(DiskFile::new(file))),
            _folder: folder,
        })
    }

    /// Where the bytes go.
    ///
    /// # Panics
    /// Never: the writer is there until `finish` takes it.
    pub fn writer(&mut self) -> &mut BufWriter<DiskFile> {
        self.out.as_mut().expect("a WholeFile is written until finish")
    }

    /// Puts all of it on disk and renames it over the path.
    ///
    /// # Errors
    /// When the bytes cannot be written or the file cannot be renamed (nothing is left behind).
    pub fn finish(mut self) -> Result<()> {
        let Some(out) = self.out.take() else { bail!("{} was already finished", self.path.display()) };
        let done = self.put_in_place(out);
        if done.is_err() {
            // Nothing half-written stays: the partial file goes with the failure.
            let _ = std::fs::remove_file(&self.partial);
        }
        crate::signals::unregister_partial(&self.partial);
        done
    }

    /// Syncs `out` and renames the partial file over the path.
    fn put_in_place(&self, out: BufWriter<DiskFile>) -> Result<()> {
        let file = out.into_inner().map_err(std::io::IntoInnerError::into_error).map(|f| f.0);
        let synced = file.and_then(|f| f.sync_all().map(|()| f));
        let file = synced.with_context(|| format!("cannot write {}", self.path.display()))?;
        if !self.overwrite && exists(&self.target) {
            bail!("{} appeared while it was written; pass --overwrite to replace it", self.path.display());
        }
        // Something put at the path meanwhile (a link, a device) is not replaced either.
        not_a_special_file_at("the output", &self.target, &self.path)?;
        std::fs::rename(&self.partial, &self.target)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        // The lock goes with the file, after the rename: nobody else took the partial name.
        drop(file);
        Ok(())
    }
}

impl Drop for WholeFile {
    /// A write that did not finish leaves nothing behind.
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.partial);
            crate::signals::unregister_partial(&self.partial);
        }
    }
}

/// Writes `text` to `path` whole or not at all (see [`WholeFile`]).
///
/// # Errors
/// As [`WholeFile::create`] and [`WholeFile::finish`].
pub fn write_whole(path: &Path, overwrite: bool, text: &str) -> Result<()> {
    let mut out = WholeFile::create(path, overwrite)?;
    out.writer().write_all(text.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    out.finish()
}
