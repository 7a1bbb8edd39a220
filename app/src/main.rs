//! The `tonus` binary: a thin wrapper around [`tonus_app::cli`].

fn main() -> std::process::ExitCode {
    tonus_app::cli::main_with_args(std::env::args_os())
}
