//! Makes `cargo test` build the `tonus` binary, which the workspace `tests` crate runs as a
//! separate process, and checks that it starts.

#[test]
fn tonus_prints_its_version() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_tonus")).arg("--version").output().expect("run tonus");
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("tonus "));
}
