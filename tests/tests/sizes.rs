//! Files a reader can hold in mind (ARCHITECTURE.md, "Invariants"): no production file of
//! control-core or the app is over 500 lines. A file's `#[cfg(test)]` items (its unit tests)
//! do not count; its comments do, as they are read with the code. Functions over 60 lines and
//! over 6 arguments are clippy's (`clippy.toml`), checked in CI as errors.

use tonus_tests::source::{crate_src, production_code, rust_files};

/// Most production lines a file may have.
const MOST_LINES: usize = 500;

/// The production lines of a source text: all of it but its `#[cfg(test)]` items.
fn production_lines(text: &str) -> usize {
    production_code(text).trim_end().lines().count()
}

#[test]
fn no_production_file_is_over_500_lines() {
    let mut over = Vec::new();
    let mut checked = 0;
    for name in ["control-core", "app"] {
        let src = crate_src(name);
        for file in rust_files(&src) {
            let text = std::fs::read_to_string(&file).expect("source");
            let lines = production_lines(&text);
            if lines > MOST_LINES {
                over.push(format!(
                    "{name}/src/{}: {lines} lines",
                    file.strip_prefix(&src).expect("under src").display()
                ));
            }
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} files: the folders moved?");
    assert!(
        over.is_empty(),
        "files over {MOST_LINES} production lines (split them by what their parts do):\n{}",
        over.join("\n")
    );
}

#[test]
fn tests_do_not_count_and_a_long_file_is_seen() {
    let body = "fn f() {}\n".repeat(MOST_LINES);
    let tests = format!("#[cfg(test)]\nmod tests {{\n{}}}\n", "    fn g() {}\n".repeat(900));
    assert_eq!(production_lines(&format!("{body}{tests}")), MOST_LINES);
    assert_eq!(production_lines(&format!("{body}fn one_more() {{}}\n")), MOST_LINES + 1);
}
