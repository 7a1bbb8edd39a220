//! The Tonus application: the therapist console (`gui`) and the command line (`cli`), the live
//! session both of them start (`live`), and the files on disk (`disk`).
//!
//! Everything lives in this library so it can be driven from tests; `main.rs` only forwards
//! the process arguments to [`cli::main_with_args`].

pub mod cli;
pub mod disk;
pub mod gui;
pub mod live;
pub mod signals;
pub mod text;
