//! The Tonus application: the therapist console (`gui`) and the command line (`cli`).
//!
//! Everything lives in this library so it can be driven from tests; `main.rs` only forwards
//! the process arguments to [`cli::main_with_args`].

pub mod c3d;
pub mod cli;
pub mod events;
pub mod files;
pub mod gui;
pub mod recording;
