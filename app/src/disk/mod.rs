//! Files on disk: the session file format (`recording`), the C3D writer, and reading configs and
//! sessions with errors that name the file (`files`).

pub mod c3d;
pub mod files;
pub mod recording;
