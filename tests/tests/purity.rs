//! The purity rule of control-core, checked on the source tree (ARCHITECTURE.md, "Invariants").
//!
//! The pure layers — `model`, `control`, `config`, `sim`, `session`, `procedures` — never touch a
//! clock, a file, a socket, a thread, a process, the environment or the OS: every file under
//! their folders is read here and refused if its code (comments and string literals left out)
//! names one. The edge layers — `device` (the UDP link) and `runtime` (clocks, sleeping, the
//! control thread, real-time priority) — may, and say so in ARCHITECTURE.md. Every layer in
//! `lib.rs` must be in one of the two lists, so a new layer is classified when it is added.

use std::path::PathBuf;

use tonus_tests::source::{code_only, is_ident_char, production_only, rust_files};

fn src() -> PathBuf {
    tonus_tests::source::crate_src("control-core")
}

/// Layers that must stay pure.
const PURE: [&str; 6] = ["model", "control", "config", "sim", "session", "procedures"];
/// Layers that may do IO, read clocks and start threads.
const EDGE: [&str; 2] = ["device", "runtime"];

/// What a pure layer must not name, and why.
const FORBIDDEN: [(&str, &str); 21] = [
    ("std::time", "a clock"),
    ("std::net", "a socket"),
    ("std::thread", "a thread or sleeping"),
    ("std::fs", "a file"),
    ("std::io", "IO"),
    ("std::process", "a process"),
    ("std::env", "the environment"),
    ("std::os", "an OS call"),
    ("std::sync::mpsc", "a channel between threads"),
    ("Instant", "a clock"),
    ("SystemTime", "a clock"),
    ("UdpSocket", "a socket"),
    ("libc", "an OS call"),
    ("thread_priority", "an OS call"),
    ("crossbeam_channel", "a channel between threads"),
    ("signal_hook", "an OS call"),
    // The edge layers' own ways to the outside, so a pure file cannot reach them through the
    // crate either: the wall clock, real-time priority, the socket and the loop's channels.
    ("MonotonicClock", "the wall clock"),
    ("request_realtime_priority", "an OS call"),
    ("UdpDevice", "a socket"),
    ("device::link", "the network link"),
    ("LoopChannels", "channels between threads"),
];

/// What a pure layer's production code (its tests left out) must not name either: output to
/// the terminal (a library says what it found through its return values, the binary prints)
/// and randomness from the OS (the simulator's noise is seeded, so a run repeats).
const FORBIDDEN_IN_PRODUCTION: [(&str, &str); 9] = [
    ("println!", "printing"),
    ("eprintln!", "printing"),
    ("print!", "printing"),
    ("eprint!", "printing"),
    ("dbg!", "printing"),
    ("getrandom", "randomness from the OS"),
    ("rand::", "randomness from the OS"),
    ("thread_rng", "randomness from the OS"),
    ("OsRng", "randomness from the OS"),
];

/// Splits `use std::{time::Instant, fmt}`-style groups so `std::time` is found in them too:
/// every path inside a `std::{…}` group is written out as `std::…`.
fn expand_groups(code: &str) -> String {
    let squeezed: String = code.split_whitespace().collect::<Vec<_>>().join(" ");
    let squeezed = squeezed.replace(" :: ", "::").replace(":: ", "::").replace(" ::", "::");
    let mut out = squeezed.clone();
    let mut rest = squeezed.as_str();
    while let Some(at) = rest.find("std::{") {
        let inner = &rest[at + "std::{".len()..];
        let end = inner.find('}').unwrap_or(inner.len());
        for part in inner[..end].split(',') {
            out.push_str(" std::");
            out.push_str(part.trim());
        }
        rest = &inner[end..];
    }
    out
}

/// The forbidden names a source text uses: `(name, what it is)` per hit, in order.
fn violations(text: &str) -> Vec<(&'static str, &'static str)> {
    let code = code_only(text);
    let production = production_only(&code);
    let code = expand_groups(&code);
    let mut found = Vec::new();
    let checks =
        FORBIDDEN.iter().map(|&(n, w)| (n, w, false)).chain(FORBIDDEN_IN_PRODUCTION.iter().map(|&(n, w)| (n, w, true)));
    for (name, what, production_only) in checks {
        let code = if production_only { production.as_str() } else { code.as_str() };
        let mut from = 0;
        while let Some(at) = code[from..].find(name) {
            let start = from + at;
            let end = start + name.len();
            let before = code[..start].chars().next_back();
            let after = code[end..].chars().next();
            if !before.is_some_and(is_ident_char) && !after.is_some_and(is_ident_char) {
                found.push((name, what));
                break;
            }
            from = end;
        }
    }
    if code.contains("use std as") || code.contains("extern crate std as") {
        found.push(("std as …", "an alias that would hide the paths above"));
    }
    found
}

#[test]
fn the_pure_layers_name_no_clock_file_socket_thread_or_os_call() {
    let mut report = Vec::new();
    let mut checked = 0;
    for layer in PURE {
        let dir = src().join(layer);
        assert!(dir.is_dir(), "pure layer {layer} is not a folder under control-core/src");
        for file in rust_files(&dir) {
            let text = std::fs::read_to_string(&file).expect("source file");
            for (name, what) in violations(&text) {
                report.push(format!("{} names {name} ({what})", file.display()));
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} files checked: the layers moved?");
    assert!(report.is_empty(), "pure layers must not do IO:\n{}", report.join("\n"));
}

#[test]
fn every_layer_is_classified_as_pure_or_edge() {
    let lib = std::fs::read_to_string(src().join("lib.rs")).expect("lib.rs");
    let layers: Vec<&str> =
        lib.lines().filter_map(|l| l.strip_prefix("pub mod ").and_then(|m| m.strip_suffix(';'))).collect();
    assert!(!layers.is_empty());
    for layer in &layers {
        assert!(
            PURE.contains(layer) || EDGE.contains(layer),
            "layer `{layer}` is neither pure nor edge: add it to PURE or EDGE in tests/tests/purity.rs"
        );
    }
    for layer in PURE.iter().chain(EDGE.iter()) {
        assert!(layers.contains(layer), "lib.rs has no layer `{layer}`");
    }
    // Nothing of the crate lives outside a layer but lib.rs itself.
    for entry in std::fs::read_dir(src()).expect("src") {
        let path = entry.expect("entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
        assert!(path.is_dir() || name == "lib.rs", "{name} sits outside the layers");
    }
}

#[test]
fn the_check_fails_when_a_model_file_names_a_clock() {
    // The real math.rs with one line added, as a careless change would add it.
    let math = std::fs::read_to_string(src().join("model/math.rs")).expect("math.rs");
    assert!(violations(&math).is_empty());
    let tainted = format!("use std::time::Instant;\n{math}");
    let found: Vec<&str> = violations(&tainted).into_iter().map(|(n, _)| n).collect();
    assert_eq!(found, ["std::time", "Instant"]);
}

#[test]
fn the_check_sees_through_groups_and_spacing_but_not_comments() {
    assert_eq!(violations("use std::{fmt, thread};").len(), 1);
    assert_eq!(violations("use std :: {\n  fs::File,\n};").len(), 1);
    assert_eq!(violations("let t = std::time::Duration::ZERO;").len(), 1);
    assert_eq!(violations("use std as s; s::fs::read(p);").len(), 1);
    assert!(violations("// reads no clock: std::time is the caller's\nfn f() {}").is_empty());
    assert!(violations("/* std::net */ fn f() {}").is_empty());
    assert!(violations(r#"let s = "std::process";"#).is_empty());
    assert!(violations("struct InstantRate; fn stdio() {}").is_empty());
    assert!(violations("use std::fmt::Write;").is_empty());
    // Reaching the edge through the crate is caught too.
    assert_eq!(violations("let c = crate::runtime::MonotonicClock::new();").len(), 1);
    assert_eq!(violations("use crate::device::link::UdpDevice;").len(), 2);
    // Printing and the OS's randomness, in production code only (tests may print).
    assert_eq!(violations("fn f() { println!(\"x\"); }"), [("println!", "printing")]);
    assert_eq!(violations("fn f() { dbg!(1); }").len(), 1);
    assert_eq!(violations("fn n() -> u64 { getrandom::u64().unwrap_or(0) }").len(), 1);
    assert!(violations("fn f() {}\n#[cfg(test)]\nmod tests { fn g() { eprintln!(\"{}\", 1); } }").is_empty());
    assert_eq!(violations("#[cfg(test)]\nmod tests { fn g() {} }\nfn f() { eprint!(\"late\"); }").len(), 1);
}

#[test]
fn the_check_fails_when_a_simulator_file_prints() {
    // The real patient.rs with a debugging line left in, as a careless change would leave it.
    let patient = std::fs::read_to_string(src().join("sim/patient.rs")).expect("patient.rs");
    assert!(violations(&patient).is_empty());
    let tainted =
        patient.replacen("pub fn step(", "pub fn step_traced() { eprintln!(\"stepped\"); }\n    pub fn step(", 1);
    assert_ne!(tainted, patient, "the planted line went in");
    assert_eq!(violations(&tainted), [("eprintln!", "printing")]);
}
