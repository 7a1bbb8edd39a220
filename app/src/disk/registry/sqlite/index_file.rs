//! The index file itself: a damaged one moved aside, a busy one told apart, its folder's real
//! path.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// Moves a damaged index (and its WAL and shared-memory files) aside, `registry.sqlite.damaged-N`;
/// the new name.
///
/// # Errors
/// When it cannot be renamed.
pub fn move_aside(path: &Path) -> Result<PathBuf> {
    for n in 1..1000u32 {
        let aside = PathBuf::from(format!("{}.damaged-{n}", path.display()));
        if aside.exists() {
            continue;
        }
        std::fs::rename(path, &aside)
            .with_context(|| format!("cannot move the damaged index {} aside", path.display()))?;
        for ext in ["-wal", "-shm"] {
            let side = PathBuf::from(format!("{}{ext}", path.display()));
            if side.exists() {
                let _ = std::fs::rename(&side, format!("{}{ext}", aside.display()));
            }
        }
        return Ok(aside);
    }
    bail!("too many damaged indexes beside {}", path.display())
}

/// Whether `e` is `SQLite`'s "busy" or "locked".
pub(super) fn busy(e: &anyhow::Error) -> bool {
    use rusqlite::ErrorCode::{DatabaseBusy, DatabaseLocked};
    e.chain()
        .filter_map(|c| c.downcast_ref::<rusqlite::Error>())
        .any(|r| matches!(r.sqlite_error_code(), Some(DatabaseBusy | DatabaseLocked)))
}

/// `path` with its folder resolved through any links (a data folder under a linked home or
/// mount): `SQLITE_OPEN_NOFOLLOW` refuses a link in any component of the path, and only the
/// index's own name is to be refused as a link. Unchanged when the folder cannot be resolved.
pub(super) fn real_folder(path: &Path) -> std::path::PathBuf {
    match (path.parent().and_then(|d| d.canonicalize().ok()), path.file_name()) {
        (Some(dir), Some(name)) => dir.join(name),
        _ => path.to_owned(),
    }
}
