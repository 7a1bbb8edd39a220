//! Files on disk: the session file format (`recording`), the C3D writer, reading configs and
//! sessions with errors that name the file (`files`), and the UTC dates of sessions (`dates`).

pub mod c3d;
pub mod dates;
pub mod files;
pub mod recording;
