//! The Tonus application: the therapist console (`gui`) and the command line (`cli`), the live
//! session both of them start (`live`), and the files on disk (`disk`).
//!
//! Everything lives in this library so it can be driven from tests; `main.rs` only forwards
//! the process arguments to [`cli::main_with_args`].

/// `eprintln!` that never panics: with standard error a closed pipe the message is lost, not
/// the process (std's `eprintln!` panics there, so an error path ended in exit 101).
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        // Whatever a message holds (a file name with an escape sequence), the terminal shows it.
        let line = format!($($t)*);
        let _ = writeln!(std::io::stderr(), "{}", $crate::text::terminal_safe(&line));
    }};
}

/// `println!` for what the commands print: the line with its control characters escaped (a
/// file or folder name holding an escape sequence is shown, never obeyed by the terminal),
/// line breaks kept. A closed or full standard output panics as `println!` does (the command's
/// edge says so as an error).
#[macro_export]
macro_rules! outln {
    () => {
        println!()
    };
    ($($t:tt)*) => {{
        let line = format!($($t)*);
        println!("{}", $crate::text::terminal_safe(&line));
    }};
}

pub mod cli;
pub mod disk;
pub mod gui;
pub mod live;
pub mod signals;
pub mod text;
