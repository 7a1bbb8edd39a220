//! Partial files: made beside their output in its folder (opened once and pinned), under an
//! unpredictable name, exclusively and locked; a dead writer's stale one removed.

use super::check::is_data_folder;
use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::path::{Path, PathBuf};

/// The folder of an output, opened once: what was checked is what is written. Every later
/// step (the partial file, the rename, the session file) goes through `/proc/self/fd/N`, the
/// open folder, so a component of the path swapped for a link after the check (into a data
/// folder, say) changes nothing. Where `/proc` is missing the path is used as it is.
#[derive(Debug)]
pub(super) struct Pinned {
    /// The open folder (kept open while its `/proc/self/fd` path is used).
    _dir: Option<File>,
    /// The folder to write in: `/proc/self/fd/N`, or the folder's path.
    pub(super) via: PathBuf,
}

impl Pinned {
    /// The folder `dir` of the output `out`, opened and checked: not in a data folder, as the
    /// file system has it now that it is open.
    pub(super) fn open(dir: &Path, option: &str, out: &Path) -> Result<Self> {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        const O_DIRECTORY: i32 = 0o200_000;
        let file = OpenOptions::new()
            .read(true)
            .custom_flags(O_DIRECTORY)
            .open(dir)
            .with_context(|| format!("cannot open the folder {}", dir.display()))?;
        let via = PathBuf::from(format!("/proc/self/fd/{}", file.as_raw_fd()));
        let real = match std::fs::read_link(&via) {
            Ok(real) => real,
            // No /proc (another OS, a sandbox): the path as it is.
            Err(_) if !Path::new("/proc/self/fd").is_dir() => return Ok(Self { _dir: None, via: dir.to_owned() }),
            // A folder whose real path cannot be told (over 4 KiB, say) cannot be checked.
            Err(e) => bail!(
                "{option} {}: cannot tell where its folder really is ({e}); write the output elsewhere",
                out.display()
            ),
        };
        if let Some(folder) = real.ancestors().find(|d| is_data_folder(d)) {
            bail!(
                "{option} {} is in the data folder {}: its sessions, patients, plans and index are written by Tonus alone; write the output elsewhere",
                out.display(),
                folder.display()
            );
        }
        Ok(Self { _dir: Some(file), via })
    }
}

/// The folder of `path` (`.` for a bare name).
pub(super) fn folder_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// Creates the partial file of `path` (named `name`) in `dir`: `.NAME.RANDOM.partial`,
/// created exclusively (a link or file planted at the name is never opened) and locked. Refused
/// when another process holds the lock of a partial file of the same path, i.e. is writing it;
/// one left by a process that died (unlocked, over a minute old) is removed.
pub(super) fn new_partial(dir: &Path, name: &std::ffi::OsStr, path: &Path) -> Result<(File, PathBuf)> {
    let prefix = partial_prefix(name);
    let others = || partials_of(dir, &prefix);
    if others().iter().any(|p| held(p)) {
        bail!("{} is being written by another process; try again when it ends", path.display());
    }
    let tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".partial")
        .rand_bytes(12)
        .permissions(as_created())
        .tempfile_in(dir)
        .with_context(|| format!("cannot create a partial file for {} in {}", path.display(), dir.display()))?;
    let (file, partial) =
        tmp.keep().map_err(|e| e.error).with_context(|| format!("cannot write {}", path.display()))?;
    if let Err(e) = locked(&file, path) {
        let _ = std::fs::remove_file(&partial);
        return Err(e);
    }
    // Two writers that started together both see the other's partial file: both are refused,
    // rather than both writing.
    // Told apart by name: `tempfile` gives the path absolute, the folder's listing as `dir`
    // is (a relative `--csv out.csv` found its own partial file "held by another process").
    if others().iter().any(|p| p.file_name() != partial.file_name() && held(p)) {
        let _ = std::fs::remove_file(&partial);
        bail!("{} is being written by another process; try again when it ends", path.display());
    }
    Ok((file, partial))
}

/// The permissions a temporary file is created with: those of a file created plainly
/// (`0o666` less the umask), not `tempfile`'s private `0o600`, so an output renamed into place
/// can be read by whoever could read one written directly.
#[must_use]
pub fn as_created() -> std::fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    std::fs::Permissions::from_mode(0o666)
}

/// The start of the partial files' names of an output named `name`: `.NAME.`.
fn partial_prefix(name: &std::ffi::OsStr) -> String {
    // A file name may have 255 bytes, and the partial's adds 22 (`.`, `.`, 12 random, and
    // `.partial`): of a long name, the partial keeps the first 200 bytes.
    let name = name.to_string_lossy();
    let mut end = name.len().min(200);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!(".{}.", &name[..end])
}

/// The partial files in `dir` of the output whose partial names start with `prefix` (stale ones
/// removed on the way).
fn partials_of(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let n = e.file_name();
        let n = n.to_string_lossy();
        let Some(rest) = n.strip_prefix(prefix).and_then(|r| r.strip_suffix(".partial")) else { continue };
        // Only our own form: the random part and nothing else (another output whose name
        // starts like this one, `a.csv.x`, has a dot in it).
        if rest.len() != 12 || !rest.chars().all(|c| c.is_ascii_alphanumeric()) {
            continue;
        }
        let p = e.path();
        if !held(&p) && stale(&p) {
            let _ = std::fs::remove_file(&p);
            continue;
        }
        out.push(p);
    }
    out
}

/// Whether a writer holds the lock of the partial file `p` (opened without following a link).
fn held(p: &Path) -> bool {
    use std::os::unix::fs::OpenOptionsExt;
    OpenOptions::new()
        .read(true)
        .custom_flags(O_NOFOLLOW | O_NONBLOCK)
        .open(p)
        .is_ok_and(|f| matches!(f.try_lock_shared(), Err(TryLockError::WouldBlock)))
}

/// Whether an unlocked partial file is old enough to be a dead writer's (a live one locks its
/// file right after creating it).
fn stale(p: &Path) -> bool {
    std::fs::symlink_metadata(p)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t.elapsed().is_ok_and(|age| age > std::time::Duration::from_mins(1)))
}

/// `open(2)` flags: do not follow a link at the last component; do not wait on a fifo.
pub(super) const O_NOFOLLOW: i32 = 0o400_000;
pub(super) const O_NONBLOCK: i32 = 0o4_000;

/// Takes `file`'s lock, or says who has it.
pub(super) fn locked(file: &File, path: &Path) -> Result<()> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => {
            bail!("{} is being written by another process; try again when it ends", path.display())
        }
        Err(TryLockError::Error(e)) => Err(e).with_context(|| format!("cannot lock {}", path.display())),
    }
}
