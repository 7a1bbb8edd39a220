//! [`DiskFile`]: every byte Tonus writes to a file, and the full disk a test may ask for.

use std::fs::File;
use std::io::Write;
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
pub struct DiskFile(pub(super) File);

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
