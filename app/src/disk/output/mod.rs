//! Outputs that never collide and never half-exist.
//!
//! - [`check_paths`] refuses an output that is one of the command's inputs (`export S --csv S`)
//!   or that another output names too (`--csv X --c3d X`), however the two are spelled.
//! - [`check_output`] refuses an output that is a folder, a device, a fifo, a socket or a
//!   symbolic link (an output is only ever written to a regular file: `--overwrite` onto
//!   `/dev/full` must not replace the device), an existing file without `--overwrite`, and a
//!   file of a data folder (a session, a patient file, a plan, the index): those are Tonus's own
//!   record, written by it alone, and never an output.
//! - [`WholeFile`] writes a whole-file output (CSV, C3D, RON, HTML) beside its path, as
//!   `.NAME.RANDOM.partial` in the same folder — created exclusively (`O_EXCL`, so a link or a
//!   file planted at the name is never written through) under an unpredictable name — locked
//!   while it is written, and renames it over the path only when all of it is on disk: a reader
//!   sees the old file or the new one, never half of one, and a failed or interrupted write
//!   leaves nothing behind. A second writer of the same path finds the first one's partial file
//!   locked and is refused while the first runs.
//! - [`lock_session_file`] does the same for a session file, which grows in place (so a cut
//!   keeps what was recorded): the file itself is opened without following a link, must be a
//!   regular file, and is locked for as long as it is written.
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

/// `p` absolute, its folders resolved as the kernel will resolve them once the missing ones
/// are made: component by component, each one that exists through its links, `..` from where
/// that led. So `link/new/../../sessions/S`, `link` a link into a data folder and `new` a
/// folder still to be made, is the data folder's `sessions/S` (looked at lexically, none of
/// its ancestors is the data folder). The last component, the file itself, is not followed.
fn absolute(p: &Path) -> PathBuf {
    use std::path::Component;
    let p = std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    let Some(name) = p.file_name() else { return p };
    let mut at = PathBuf::new();
    for c in p.parent().map(Path::components).into_iter().flatten() {
        match c {
            Component::ParentDir => {
                at.pop();
            }
            Component::CurDir => {}
            c => {
                at.push(c);
                // Where it exists, the folder as the file system has it (links followed).
                if let Ok(real) = at.canonicalize() {
                    at = real;
                }
            }
        }
    }
    at.join(name)
}

/// Refuses the output `out` given with `option` (`--csv`) unless it can be written as a
/// regular file: a folder, a device, a fifo, a socket or a symbolic link is refused (even with
/// `overwrite`), so is a file of a data folder, and an existing file without `overwrite`.
///
/// # Errors
/// Naming the option, the path and what is wrong.
pub fn check_output(option: &str, out: &Path, overwrite: bool) -> Result<()> {
    not_a_special_file(option, out)?;
    if let Some(folder) = data_folder_of(out) {
        bail!(
            "{option} {} is in the data folder {}: its sessions, patients, plans and index are written by Tonus alone; write the output elsewhere",
            out.display(),
            folder.display()
        );
    }
    // As the path will resolve once its missing folders are made, too.
    if (exists(out) || exists(&absolute(out))) && !overwrite {
        bail!("{} exists; pass --overwrite to replace it", out.display());
    }
    Ok(())
}

/// Refuses `out` when something other than a regular file is at it (a dangling link too).
fn not_a_special_file(option: &str, out: &Path) -> Result<()> {
    not_a_special_file_at(option, out, out)
}

/// [`not_a_special_file`] of what is at `at`, named `out` in the message.
fn not_a_special_file_at(option: &str, at: &Path, out: &Path) -> Result<()> {
    let Ok(m) = std::fs::symlink_metadata(at) else { return Ok(()) };
    let kind = special_kind(m.file_type());
    match kind {
        None => Ok(()),
        Some("a folder") => bail!("{option} {} is a folder; give a file name", out.display()),
        Some(kind) => bail!(
            "{option} {} is {kind}: Tonus writes an output only to a regular file, never over anything else (not even with --overwrite)",
            out.display()
        ),
    }
}

/// What a file type is when it is not a regular file (`None` for a regular file).
fn special_kind(t: std::fs::FileType) -> Option<&'static str> {
    use std::os::unix::fs::FileTypeExt;
    if t.is_file() {
        None
    } else if t.is_symlink() {
        Some("a symbolic link")
    } else if t.is_dir() {
        Some("a folder")
    } else if t.is_block_device() || t.is_char_device() {
        Some("a device")
    } else if t.is_fifo() {
        Some("a fifo")
    } else if t.is_socket() {
        Some("a socket")
    } else {
        Some("not a regular file")
    }
}

/// The data folder `path` lies in, if any: an enclosing folder with the index
/// (`registry.sqlite`) or with both `patients/` and `sessions/` (a data folder whose index was
/// lost is one still). The path is resolved through its folder, so `..` and links to the
/// folder do not hide it.
#[must_use]
pub fn data_folder_of(path: &Path) -> Option<PathBuf> {
    let abs = absolute(path);
    abs.parent()?.ancestors().find(|d| is_data_folder(d)).map(Path::to_owned)
}

/// Whether `dir` is a data folder (see [`data_folder_of`]).
#[must_use]
pub fn is_data_folder(dir: &Path) -> bool {
    let is = |name: &str, dir_wanted: bool| {
        std::fs::symlink_metadata(dir.join(name)).is_ok_and(|m| if dir_wanted { m.is_dir() } else { m.is_file() })
    };
    is(crate::disk::registry::INDEX_FILE, false) || (is("patients", true) && is("sessions", true))
}

/// The folder of an output, opened once: what was checked is what is written. Every later
/// step (the partial file, the rename, the session file) goes through `/proc/self/fd/N`, the
/// open folder, so a component of the path swapped for a link after the check (into a data
/// folder, say) changes nothing. Where `/proc` is missing the path is used as it is.
#[derive(Debug)]
struct Pinned {
    /// The open folder (kept open while its `/proc/self/fd` path is used).
    _dir: Option<File>,
    /// The folder to write in: `/proc/self/fd/N`, or the folder's path.
    via: PathBuf,
}

impl Pinned {
    /// The folder `dir` of the output `out`, opened and checked: not in a data folder, as the
    /// file system has it now that it is open.
    fn open(dir: &Path, option: &str, out: &Path) -> Result<Self> {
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
fn folder_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// A whole-file output being written beside its path; see the [module](self) doc.
#[derive(Debug)]
pub struct WholeFile {
    path: PathBuf,
    /// The partial file and the output, through the pinned folder.
    partial: PathBuf,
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

/// Whether something is at `path`: a file, a folder, or a symbolic link, dangling or not (a
/// dangling link is replaced only with `--overwrite` too).
#[must_use]
pub fn exists(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok()
}

/// Creates the partial file of `path` (named `name`) in `dir`: `.NAME.RANDOM.partial`,
/// created exclusively (a link or file planted at the name is never opened) and locked. Refused
/// when another process holds the lock of a partial file of the same path, i.e. is writing it;
/// one left by a process that died (unlocked, over a minute old) is removed.
fn new_partial(dir: &Path, name: &std::ffi::OsStr, path: &Path) -> Result<(File, PathBuf)> {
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
const O_NOFOLLOW: i32 = 0o400_000;
const O_NONBLOCK: i32 = 0o4_000;

/// Opens `path` to write, creating it, without emptying it: it is emptied once its lock is ours
/// (emptying first would cut the file of a writer that holds the lock).
/// The path is opened without following a link there and without waiting on a fifo, and must
/// be a regular file: Tonus never writes into a device, a fifo or through a link.
fn open_for_writing(path: &Path, shown: &Path, make: Make) -> Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    not_a_special_file_at("the output", path, shown)?;
    let file = OpenOptions::new()
        .write(true)
        .create(make == Make::New)
        .truncate(false)
        .custom_flags(O_NOFOLLOW | O_NONBLOCK)
        .open(path)
        .with_context(|| format!("cannot create {}", shown.display()))?;
    let m = file.metadata().with_context(|| format!("cannot create {}", shown.display()))?;
    if let Some(kind) = special_kind(m.file_type()) {
        bail!("{} is {kind}: Tonus writes an output only to a regular file", shown.display());
    }
    // A session grows in place: through a hard link it would rewrite the file's other names
    // too (a session of a data folder, say), which a path check cannot see.
    if std::os::unix::fs::MetadataExt::nlink(&m) > 1 {
        bail!(
            "{} has {} names (hard links): recording into it would change the file under its other names too; \
             give a new file name",
            shown.display(),
            std::os::unix::fs::MetadataExt::nlink(&m)
        );
    }
    Ok(file)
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

/// How soon after it was claimed a data folder's session file is recorded into.
const CLAIM_FRESH: std::time::Duration = std::time::Duration::from_mins(1);

/// Whether a file to write may be made, or must be there already (claimed).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Make {
    New,
    Claimed,
}

/// Where a file written beside its output goes: an output of the user's (never into a data
/// folder, however the path leads there), or a data folder's own session (the console
/// rewriting a session it recorded there with its assessment).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Place {
    /// An output: its folder is opened once and checked.
    Output,
    /// A file of a data folder, by its path.
    DataFolder,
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
    // Opened through the folder as it was checked (a session of a data folder is recorded by
    // Tonus itself: its folder is the one data folder allowed, checked by the caller).
    let file = if let Some(data) = data_folder_of(path) {
        // Into a data folder Tonus records only a file it claimed (created empty) for the
        // session: never over one recorded before, and never into one it would make here,
        // whatever path leads there.
        let file = open_for_writing(path, path, Make::Claimed).map_err(|e| {
            e.context(format!(
                "{} is in the data folder {} but was not claimed for a session",
                path.display(),
                data.display()
            ))
        })?;
        let meta = file.metadata().with_context(|| format!("cannot write {}", path.display()))?;
        if meta.len() > 0 {
            bail!(
                "{} holds a recording of the data folder {} already: a session is recorded only into a new file",
                path.display(),
                data.display()
            );
        }
        // A claim is recorded into at once: an empty file older than that is an interrupted
        // recording's, not this one's.
        let fresh = meta.modified().ok().and_then(|t| t.elapsed().ok()).is_some_and(|age| age < CLAIM_FRESH);
        if !fresh {
            bail!(
                "{} is an empty session of the data folder {} left by a recording that did not start: a session is \
                 recorded only into the file claimed for it",
                path.display(),
                data.display()
            );
        }
        file
    } else {
        let Some(name) = path.file_name() else { bail!("{} is not a file name", path.display()) };
        let folder = Pinned::open(folder_of(path), "--out", path)?;
        open_for_writing(&folder.via.join(name), path, Make::New)?
    };
    locked(&file, path)?;
    file.set_len(0).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(file)
}

/// A new, empty partial file beside `path` (`.NAME.RANDOM.partial`, created exclusively under
/// an unpredictable name, see [`WholeFile`]) for a session file written whole before it is put
/// at `path` with [`put_in_place`]; it is removed if a signal ends the process meanwhile.
///
/// # Errors
/// When `path` has no file name, another process is writing it, or the file cannot be created.
pub fn partial_beside(path: &Path, place: Place) -> Result<PathBuf> {
    let Some(name) = path.file_name() else { bail!("{} is not a file name", path.display()) };
    if place == Place::DataFolder {
        let (file, partial) = new_partial(folder_of(path), name, path)?;
        crate::signals::register_partial(&partial);
        drop(file);
        return Ok(partial);
    }
    let folder = Pinned::open(folder_of(path), "--out", path)?;
    let (file, partial) = new_partial(&folder.via, name, path)?;
    crate::signals::register_partial(&partial);
    // The session writer opens it again (and locks it) to record into it; the folder stays
    // open until the partial file is put in place or discarded.
    drop(file);
    let target = folder.via.join(name);
    if let Ok(mut held) = BESIDE.lock() {
        held.push(Beside { partial: partial.clone(), target, _folder: folder });
    }
    Ok(partial)
}

/// A partial file of [`partial_beside`], its folder held open.
struct Beside {
    partial: PathBuf,
    /// The output, through the open folder.
    target: PathBuf,
    _folder: Pinned,
}

/// The partial files made beside their outputs and not yet put in place or discarded.
static BESIDE: std::sync::Mutex<Vec<Beside>> = std::sync::Mutex::new(Vec::new());

/// The output `partial` (from [`partial_beside`]) is to be renamed over, through its open
/// folder; its entry is taken out (the folder closes when it is dropped).
fn take_beside(partial: &Path) -> Option<Beside> {
    let mut held = BESIDE.lock().ok()?;
    let at = held.iter().position(|b| b.partial == partial)?;
    Some(held.remove(at))
}

/// Removes the partial file `partial` (from [`partial_beside`]) and lets its folder go.
pub fn discard_partial(partial: &Path) {
    let _ = std::fs::remove_file(partial);
    crate::signals::unregister_partial(partial);
    drop(take_beside(partial));
}

/// Renames the whole `partial` (from [`partial_beside`]) over `path`, refusing to replace
/// anything but a regular file.
///
/// # Errors
/// When something other than a regular file is at `path` or the rename fails (the partial file
/// is removed then).
pub fn put_in_place(partial: &Path, path: &Path) -> Result<()> {
    // Through the folder as it was opened and checked (a partial of another kind: by path).
    let beside = take_beside(partial);
    let target = beside.as_ref().map_or(path, |b| b.target.as_path());
    let done = not_a_special_file_at("the output", target, path)
        .and_then(|()| std::fs::rename(partial, target).with_context(|| format!("cannot write {}", path.display())));
    if done.is_err() {
        let _ = std::fs::remove_file(partial);
    }
    crate::signals::unregister_partial(partial);
    drop(beside);
    done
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

    #[test]
    fn only_a_regular_file_or_nothing_is_an_output() {
        let d = dir("special");
        let file = d.join("f.csv");
        std::fs::write(&file, b"x").expect("file");
        let link = d.join("l.csv");
        std::os::unix::fs::symlink(&file, &link).expect("link");
        let dangling = d.join("dangling.csv");
        std::os::unix::fs::symlink(d.join("nowhere"), &dangling).expect("link");
        check_output("--csv", &d.join("new.csv"), false).expect("a new file");
        check_output("--csv", &file, true).expect("a regular file with --overwrite");
        let e = check_output("--csv", &file, false).expect_err("exists");
        assert!(e.to_string().contains("exists; pass --overwrite"), "{e}");
        for (p, kind) in [(&link, "a symbolic link"), (&dangling, "a symbolic link"), (&d, "a folder")] {
            let e = check_output("--csv", p, true).expect_err("refused");
            assert!(e.to_string().contains(&format!("is {kind}")), "{e}");
        }
        let e = check_output("--html", Path::new("/dev/null"), true).expect_err("a device");
        assert!(
            e.to_string()
                == "--html /dev/null is a device: Tonus writes an output only to a regular file, never over anything else (not even with --overwrite)",
            "{e}"
        );
        // The writers check again where they write: a link put at the path meanwhile is not
        // replaced, and a session file is not opened through one.
        let e = WholeFile::create(&link, true).expect_err("a link");
        assert!(e.to_string().contains("is a symbolic link"), "{e}");
        let e = lock_session_file(&link).expect_err("a link");
        assert!(e.to_string().contains("is a symbolic link"), "{e}");
        assert_eq!(std::fs::read(&file).expect("read"), b"x");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_of_a_data_folder_is_no_output() {
        let d = dir("datafolder");
        let data = d.join("data");
        for sub in ["patients", "sessions"] {
            std::fs::create_dir_all(data.join(sub)).expect("folder");
        }
        let inside = data.join("sessions").join("x.session");
        assert_eq!(data_folder_of(&inside).as_deref(), Some(data.as_path()));
        // However it is spelled.
        let spelled = d.join("data").join("patients").join("..").join("sessions").join("x.session");
        assert_eq!(data_folder_of(&spelled).as_deref(), Some(data.as_path()));
        let e = check_output("--out", &inside, true).expect_err("in the data folder");
        assert!(e.to_string().contains("is in the data folder"), "{e}");
        // The index alone marks one too (its folders may be missing).
        let other = d.join("other");
        std::fs::create_dir_all(&other).expect("other");
        assert_eq!(data_folder_of(&other.join("registry.sqlite")), None);
        std::fs::write(other.join("registry.sqlite"), b"").expect("index");
        assert_eq!(data_folder_of(&other.join("registry.sqlite")).as_deref(), Some(other.as_path()));
        assert_eq!(data_folder_of(&d.join("free.csv")), None);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn partial_files_have_unpredictable_names_and_are_never_opened_through_a_link() {
        let d = dir("partials");
        let victim = d.join("victim");
        std::fs::write(&victim, b"keep").expect("victim");
        std::os::unix::fs::symlink(&victim, d.join(".out.csv.partial")).expect("plant");
        let out = d.join("out.csv");
        let mut a = WholeFile::create(&out, false).expect("create");
        let mut b_out = WholeFile::create(&d.join("b.csv"), false).expect("another output");
        assert_ne!(a.partial, d.join(".out.csv.partial"));
        let name = a.partial.file_name().expect("name").to_string_lossy().into_owned();
        assert!(
            name.starts_with(".out.csv.") && name.ends_with(".partial") && name.len() == ".out.csv.".len() + 12 + 8
        );
        a.writer().write_all(b"new").expect("write");
        b_out.writer().write_all(b"b").expect("write");
        a.finish().expect("finish");
        b_out.finish().expect("finish");
        assert_eq!(std::fs::read(&out).expect("out"), b"new");
        assert_eq!(std::fs::read(&victim).expect("victim"), b"keep");
        let p = partial_beside(&d.join("s.session"), Place::Output).expect("partial");
        assert!(p.file_name().expect("n").to_string_lossy().starts_with(".s.session."));
        let held = lock_session_file(&p).expect("record into it");
        let e = WholeFile::create(&d.join("s.session"), true).expect_err("being written");
        assert!(e.to_string().contains("is being written by another process"), "{e}");
        drop(held);
        put_in_place(&p, &d.join("s.session")).expect("in place");
        assert!(d.join("s.session").is_file() && !p.exists());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_folder_swapped_for_a_link_after_the_check_changes_nothing() {
        // The second adversarial pass: a link `r` flipped between a folder of the user's and a
        // data folder's `sessions/` while an output was written won the race within 20 runs.
        // The output's folder is opened once; the swap comes after that here, deterministically.
        let d = dir("swap");
        let real = d.join("real");
        let data = d.join("data");
        std::fs::create_dir_all(&real).expect("real");
        std::fs::create_dir_all(data.join("sessions")).expect("sessions");
        std::fs::create_dir_all(data.join("patients")).expect("patients");
        let registered = data.join("sessions/s.session");
        std::fs::write(&registered, b"registered").expect("session");
        let r = d.join("r");
        std::os::unix::fs::symlink(&real, &r).expect("link");
        let out = r.join("s.session");
        let mut w = WholeFile::create(&out, true).expect("create");
        w.writer().write_all(b"an export").expect("write");
        std::fs::remove_file(&r).expect("unlink");
        std::os::unix::fs::symlink(data.join("sessions"), &r).expect("swap");
        w.finish().expect("finish");
        assert_eq!(std::fs::read(&registered).expect("session"), b"registered", "the data folder is untouched");
        assert_eq!(std::fs::read(real.join("s.session")).expect("export"), b"an export");
        // A session file opened through the link while it points into the data folder: the
        // recording there is never written over.
        let e = lock_session_file(&out).expect_err("in the data folder");
        assert!(e.to_string().contains("holds a recording of the data folder"), "{e}");
        assert_eq!(std::fs::read(&registered).expect("session"), b"registered");
        let _ = std::fs::remove_dir_all(&d);
    }
}
