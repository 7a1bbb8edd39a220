//! Files on disk: the session file format (`recording`), the C3D writer, reading configs and
//! sessions with errors that name the file (`files`), the UTC dates of sessions (`dates`),
//! outputs that never collide and never half-exist (`output`), and inputs opened only when they
//! are regular files (`regular`).

pub mod c3d;
pub mod dates;
pub mod files;
pub mod output;
pub mod recording;
pub mod registry;
pub mod regular;
