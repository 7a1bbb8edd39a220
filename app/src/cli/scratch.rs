//! A benchmark's scratch file.

/// A scratch file: removed when dropped (an error or the end), and by a signal that ends the
/// process meanwhile.
pub(super) struct Scratch(pub(super) std::path::PathBuf);

impl Scratch {
    pub(super) fn new(path: std::path::PathBuf) -> Self {
        crate::signals::register_partial(&path);
        Self(path)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        crate::signals::unregister_partial(&self.0);
    }
}
