//! Opening a file to read only when it is a regular file, never waiting on a fifo; and whether
//! a session file's writer still holds it.

use std::path::Path;

/// Whether another process holds the writer's lock on `path` (see `disk::output`).
#[must_use]
pub fn being_written(path: &Path) -> bool {
    open_regular(path).is_ok_and(|f| matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)))
}

/// Opens `path` to read, never waiting (`O_NONBLOCK`: a fifo put at the path since it was
/// looked at does not hold the open until a writer comes), and only when what it opened is a
/// regular file (checked on the open file, not the path).
///
/// # Errors
/// When it cannot be opened, or is not a regular file.
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let file = std::fs::OpenOptions::new().read(true).custom_flags(0o4000).open(path)?;
    if !file.metadata()?.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a device, a fifo or a folder?)",
        ));
    }
    Ok(file)
}
