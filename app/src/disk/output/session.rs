//! Session files: one recorded in place (locked, never through a link, into a data folder only
//! when claimed), or written whole beside its path and put in place.

use super::check::{data_folder_of, not_a_special_file_at, special_kind};
use super::partial::{O_NOFOLLOW, O_NONBLOCK, Pinned, folder_of, locked, new_partial};
use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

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
