//! Files a data folder gets whole or not at all: made under a hidden temporary name and linked
//! into place, never over another file; session files claimed under a free name.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// The temporary files (`.new-*.tmp`) a writer of the data folder `dir` left in its
/// `sessions/`, `patients/` and `plans/` when it was killed (SIGKILL, a power cut: the other
/// signals remove them): the writers make them only while they hold the folder's lock.
#[must_use]
pub fn stray_temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for sub in ["sessions", "patients", "plans"] {
        let Ok(entries) = std::fs::read_dir(dir.join(sub)) else { continue };
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(".new-") && name.ends_with(".tmp") && e.file_type().is_ok_and(|t| t.is_file()) {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

/// Removes the [`stray_temporaries`] of `dir`. Only with the folder's lock held: then no
/// writer is making one.
pub(super) fn remove_stray_temporaries(dir: &Path) {
    for p in stray_temporaries(dir) {
        if std::fs::remove_file(&p).is_ok() {
            crate::errln!("tonus: removed {}, left by a writer that was killed", p.display());
        }
    }
}

/// `bytes` as a new file `name` in `dir` (or `name-2`… when taken), created whole: written and
/// synced under an unpredictable hidden temporary name made exclusively (never through a link
/// planted there), then hard-linked into place, which never replaces a file. Its modification
/// time is set to `modified` when given. The temporary file is removed on every path, a
/// signal's too.
pub(super) fn write_new_file(
    dir: &Path,
    name: &str,
    bytes: &[u8],
    modified: Option<std::time::SystemTime>,
) -> Result<PathBuf> {
    in_temp_file(dir, bytes, modified, |tmp| first_free(dir, name, |path| std::fs::hard_link(tmp, path)))
}

/// A new session file for `pseudonym` in `dir` (`YYYY-MM-DD_HHMMSS_PSEUDONYM.session`, then
/// `…-2.session` and on when taken), claimed — created empty, exclusively — so that no other
/// process records into the same name.
///
/// # Errors
/// When the folder cannot be written.
pub fn claim_session_path(dir: &Path, pseudonym: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create the folder {}", dir.display()))?;
    let first = crate::disk::dates::session_path(dir, pseudonym);
    let name = first.file_name().map_or_else(|| "session.session".into(), |n| n.to_string_lossy().into_owned());
    claim_in(dir, &name)
}

/// `name` in `dir`, or `name-2`, `name-3`… before its extension when taken, claimed (created
/// empty, exclusively: of two processes claiming one name, one gets the next).
///
/// # Errors
/// When the folder cannot be written.
fn claim_in(dir: &Path, name: &str) -> Result<PathBuf> {
    first_free(dir, name, |path| std::fs::OpenOptions::new().write(true).create_new(true).open(path).map(drop))
}

/// The first of `name`, `name-2`, `name-3`… (before the extension) in `dir` that `make` can
/// create there (it fails with `AlreadyExists` for a name taken); its path.
///
/// # Errors
/// When `make` fails otherwise, or no name up to 9 999 is free.
fn first_free(dir: &Path, name: &str, make: impl Fn(&Path) -> std::io::Result<()>) -> Result<PathBuf> {
    let (stem, ext) = name.rsplit_once('.').map_or((name, ""), |(s, e)| (s, e));
    for n in 1..10_000u32 {
        let file = match (n, ext) {
            (1, _) => name.to_owned(),
            (_, "") => format!("{stem}-{n}"),
            _ => format!("{stem}-{n}.{ext}"),
        };
        let path = dir.join(file);
        match make(&path) {
            Ok(()) => return Ok(path),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
        }
    }
    bail!("no free file name for {} in {}", crate::text::printable(name), dir.display())
}

/// Writes `text` whole into a temporary file in `dir`, hands it to `place` (which links it
/// into place: created whole, or not at all), then removes it. The temporary file has an
/// unpredictable name and is created exclusively (`O_EXCL`, `tempfile`'s safe creation): a
/// link planted at any name never gets written through. A signal removes it too.
pub(super) fn with_temp_file<T>(dir: &Path, text: &str, place: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    in_temp_file(dir, text.as_bytes(), None, place)
}

/// Writes `bytes` whole and synced into a new temporary file in `dir` (its modification time
/// `modified` when given), hands it to `place`, then removes it, on every path and on a signal.
fn in_temp_file<T>(
    dir: &Path,
    bytes: &[u8],
    modified: Option<std::time::SystemTime>,
    place: impl FnOnce(&Path) -> Result<T>,
) -> Result<T> {
    use std::io::Write;
    let mut tmp = tempfile::Builder::new()
        .prefix(".new-")
        .suffix(".tmp")
        .permissions(crate::disk::output::as_created())
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    crate::signals::register_partial(tmp.path());
    let result = tmp
        .write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .with_context(|| format!("cannot write {}", tmp.path().display()))
        .and_then(|()| {
            if let Some(t) = modified {
                let _ = tmp.as_file().set_modified(t);
            }
            place(tmp.path())
        });
    crate::signals::unregister_partial(tmp.path());
    result
}
