//! Compiles the session file's protobuf schema (`proto/tonus/sample.proto`) in pure Rust: the
//! descriptor set that every session file carries as its sample schema, and the `prost` types
//! the recorder writes and the reader decodes. No `protoc` is needed.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=proto");
    if let Err(e) = compile() {
        eprintln!("cannot compile proto/tonus/sample.proto: {e}");
        std::process::exit(1);
    }
}

fn compile() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    let fds = protox::compile(["tonus/sample.proto"], ["proto"])?;
    std::fs::write(out.join("tonus_sample.fds"), prost::Message::encode_to_vec(&fds))?;
    prost_build::Config::new().out_dir(&out).compile_fds(fds)?;
    Ok(())
}
