//! Outputs that never collide and never half-exist.
//!
//! - [`check_paths`] refuses an output that is one of the command's inputs (`export S --csv S`)
//!   or that another output names too (`--csv X --c3d X`), however the two are spelled.
//! - [`WholeFile`] writes a whole-file output (CSV, C3D, RON) beside its path, as
//!   `.NAME.partial` in the same folder, locked while it is written, and renames it over the
//!   path only when all of it is on disk: a reader sees the old file or the new one, never half
//!   of one, and a failed or interrupted write leaves nothing behind. A second writer of the
//!   same path finds the lock taken and is refused while the first runs.
//! - [`lock_session_file`] does the same for a session file, which grows in place (so a cut
//!   keeps what was recorded): the file itself is locked for as long as it is written.
//!
//! The locks are the OS's advisory file locks (`flock`), released when the file is closed, also
//! when the process dies.
//!
//! Every byte Tonus writes to a file goes through [`DiskFile`]. For tests of a full disk, the
//! environment variable `TONUS_FAULT_DISK_FULL_AFTER_BYTES=N` makes the process's writes fail
//! with the OS's own "No space left on device" once `N` bytes were written in all (as
//! `--fault` does for the simulator); unset, nothing changes.

use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable of the full-disk fault (see the module doc).
pub const DISK_FULL_AFTER_ENV: &str = "TONUS_FAULT_DISK_FULL_AFTER_BYTES";

/// Bytes written by this process, for the full-disk fault.
static WRITTEN: AtomicU64 = AtomicU64::new(0);

/// The full-disk fault's budget, read once.
fn disk_budget() -> Option<u64> {
    static BUDGET: OnceLock<Option<u64>> = OnceLock::new();
    *BUDGET.get_or_init(|| std::env::var(DISK_FULL_AFTER_ENV).ok()?.trim().parse().ok())
}

/// A file Tonus writes: a `File` whose writes count against the full-disk fault's budget.
#[derive(Debug)]
pub struct DiskFile(File);

impl DiskFile {
    /// `file`, to write.
    #[must_use]
    pub const fn new(file: File) -> Self {
        Self(file)
    }

    /// The file.
    #[must_use]
    pub const fn file(&self) -> &File {
        &self.0
    }
}

impl Write for DiskFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if let Some(budget) = disk_budget() {
            let before = WRITTEN.fetch_add(buf.len() as u64, Ordering::Relaxed);
            if before + buf.len() as u64 > budget {
                // ENOSPC: what a full disk answers, with the OS's words for it.
                return Err(std::io::Error::from_raw_os_error(28));
            }
        }
        self.0.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

impl std::io::Seek for DiskFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// Refuses an output that is one of `inputs` or that another of `outputs` names too. Each path
/// comes with the option it was given by (`--csv`, `FILE`), so the message names what the user
/// typed; an option not given (`None`) is passed over.
///
/// # Errors
/// Naming both options and the path.
pub fn check_paths(inputs: &[(&str, Option<&Path>)], outputs: &[(&str, Option<&Path>)]) -> Result<()> {
    let (inputs, outputs) = (given(inputs), given(outputs));
    for (i, (out_name, out)) in outputs.iter().enumerate() {
        if let Some((in_name, _)) = inputs.iter().find(|(_, p)| same_file(p, out)) {
            bail!("{out_name} {} is the input {in_name}: write the output to another file", out.display());
        }
        if let Some((other, _)) = outputs[..i].iter().find(|(_, p)| same_file(p, out)) {
            bail!("{other} and {out_name} name one file, {}: give each output its own", out.display());
        }
    }
    Ok(())
}

/// The options of `list` that were given, with their paths.
fn given<'a>(list: &[(&'a str, Option<&'a Path>)]) -> Vec<(&'a str, &'a Path)> {
    list.iter().filter_map(|&(n, p)| Some((n, p?))).collect()
}

/// Whether two paths name one file: the same file on disk when both exist (links and other
/// spellings included), else the same absolute path once `.` and `..` are resolved.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(ma), Ok(mb)) => ma.dev() == mb.dev() && ma.ino() == mb.ino(),
        _ => absolute(a) == absolute(b),
    }
}

/// `p` absolute, with its folder resolved through the file system where it exists.
fn absolute(p: &Path) -> PathBuf {
    let p = std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    match (p.parent().and_then(|d| d.canonicalize().ok()), p.file_name()) {
        (Some(dir), Some(name)) => dir.join(name),
        _ => p,
    }
}

/// A whole-file output being written beside its path; see the [module](self) doc.
#[derive(Debug)]
pub struct WholeFile {
    path: PathBuf,
    partial: PathBuf,
    overwrite: bool,
    out: Option<BufWriter<DiskFile>>,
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
        let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let mut partial_name = std::ffi::OsString::from(".");
        partial_name.push(name);
        partial_name.push(".partial");
        let partial = dir.join(partial_name);
        let file = lock_new(&partial, path)?;
        if exists(path) && !overwrite {
            let _ = std::fs::remove_file(&partial);
            bail!("{} exists; pass --overwrite to replace it", path.display());
        }
        // Removed if a signal ends the process before it is whole.
        crate::signals::register_partial(&partial);
        Ok(Self { path: path.to_owned(), partial, overwrite, out: Some(BufWriter::new(DiskFile::new(file))) })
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
        if !self.overwrite && exists(&self.path) {
            bail!("{} appeared while it was written; pass --overwrite to replace it", self.path.display());
        }
        std::fs::rename(&self.partial, &self.path).with_context(|| format!("cannot write {}", self.path.display()))?;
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

/// Whether something is at `path`: a file, a folder, or a symbolic link, dangling or not (a
/// dangling link is replaced only with `--overwrite` too).
#[must_use]
pub fn exists(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

/// Opens (or creates) `partial`, takes its lock and empties it. Refused when another process
/// holds the lock, i.e. is writing `path`.
fn lock_new(partial: &Path, path: &Path) -> Result<File> {
    // The partial name is ours: a symbolic link put there would make us write where it points.
    if std::fs::symlink_metadata(partial).is_ok_and(|m| m.file_type().is_symlink()) {
        std::fs::remove_file(partial).with_context(|| format!("cannot remove the link {}", partial.display()))?;
    }
    for _ in 0..3 {
        let file = open_for_writing(partial)?;
        locked(&file, path)?;
        // The name may have been renamed to the output by the writer that held the lock before
        // us: then this lock is on that output, not on a partial file. Open the name afresh.
        if names_file(partial, &file) {
            file.set_len(0).with_context(|| format!("cannot write {}", partial.display()))?;
            return Ok(file);
        }
    }
    bail!("{} is being written by another process; try again when it ends", path.display())
}

/// Opens `path` to write, creating it, without emptying it: it is emptied once its lock is ours
/// (emptying first would cut the file of a writer that holds the lock).
fn open_for_writing(path: &Path) -> Result<File> {
    OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .with_context(|| format!("cannot create {}", path.display()))
}

/// Takes `file`'s lock, or says who has it.
fn locked(file: &File, path: &Path) -> Result<()> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => {
            bail!("{} is being written by another process; try again when it ends", path.display())
        }
        Err(TryLockError::Error(e)) => Err(e).with_context(|| format!("cannot lock {}", path.display())),
    }
}

/// Whether `path` names the open `file` (not another file since put at that name).
fn names_file(path: &Path, file: &File) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(path), file.metadata()) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Opens a session file to record into (creating its folder), locked for as long as the file
/// is open, and empties it. A session file grows at its path, so a cut keeps what was recorded;
/// the lock keeps a second writer out meanwhile.
///
/// # Errors
/// Another process is writing `path`, or it cannot be created.
pub fn lock_session_file(path: &Path) -> Result<File> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let file = open_for_writing(path)?;
    locked(&file, path)?;
    file.set_len(0).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(file)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tonus-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("dir");
        d
    }

    #[test]
    fn an_output_on_an_input_or_on_another_output_is_refused() {
        let d = dir("paths");
        let s = d.join("s.session");
        std::fs::write(&s, b"x").expect("write");
        let again = d.join(".").join("s.session");
        let e = check_paths(&[("FILE", Some(&s))], &[("--csv", Some(&again))]).expect_err("onto the input");
        assert!(e.to_string().starts_with("--csv ") && e.to_string().contains("is the input FILE"), "{e}");
        // A hard link is the same file under another name.
        let link = d.join("link.session");
        std::fs::hard_link(&s, &link).expect("link");
        assert!(check_paths(&[("FILE", Some(&s))], &[("--c3d", Some(&link))]).is_err());
        // Two outputs on one new path, spelled two ways.
        let x = d.join("x.out");
        let x2 = d.join("sub").join("..").join("x.out");
        std::fs::create_dir_all(d.join("sub")).expect("sub");
        let e = check_paths(&[("FILE", Some(&s))], &[("--csv", Some(&x)), ("--c3d", Some(&x2))]).expect_err("one file");
        assert!(e.to_string().starts_with("--csv and --c3d name one file"), "{e}");
        check_paths(
            &[("FILE", Some(&s))],
            &[("--csv", Some(&d.join("a.csv"))), ("--c3d", Some(&d.join("a.c3d"))), ("--json", None)],
        )
        .expect("distinct");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_whole_file_appears_at_finish_and_a_dropped_one_leaves_nothing() {
        let d = dir("whole");
        let p = d.join("out.csv");
        std::fs::write(&p, b"old").expect("old");
        let mut w = WholeFile::create(&p, true).expect("create");
        w.writer().write_all(b"new, half").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"old", "the old file stays until finish");
        drop(w);
        assert_eq!(std::fs::read(&p).expect("read"), b"old", "a dropped write changes nothing");
        assert_eq!(std::fs::read_dir(&d).expect("ls").count(), 1, "and leaves no partial file");
        write_whole(&p, true, "new").expect("whole");
        assert_eq!(std::fs::read(&p).expect("read"), b"new");
        let e = write_whole(&p, false, "newer").expect_err("exists");
        assert!(e.to_string().contains("exists; pass --overwrite"), "{e}");
        assert_eq!(std::fs::read_dir(&d).expect("ls").count(), 1);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_second_writer_of_one_path_is_refused_while_the_first_runs() {
        let d = dir("two");
        let p = d.join("robot.ron");
        let first = WholeFile::create(&p, true).expect("first");
        let e = WholeFile::create(&p, true).expect_err("second");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        first.finish().expect("finish");
        WholeFile::create(&p, true).expect("free again").finish().expect("finish");
        let s = d.join("s.session");
        let held = lock_session_file(&s).expect("session");
        let e = lock_session_file(&s).expect_err("second session writer");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        drop(held);
        lock_session_file(&s).expect("free again");
        let _ = std::fs::remove_dir_all(&d);
    }
}
