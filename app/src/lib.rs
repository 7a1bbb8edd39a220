//! The Tonus application: the command line now, the therapist console later.
//!
//! Everything lives in this library so it can be driven from tests; `main.rs` only forwards
//! the process arguments to [`cli::main_with_args`].

pub mod cli;
pub mod files;
