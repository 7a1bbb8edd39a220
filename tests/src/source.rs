//! Reading the workspace's own Rust sources for the structure tests (`tests/purity.rs`,
//! `tests/layers.rs`): the code with comments and literals blanked, the production code with
//! the `#[cfg(test)]` items left out, and the files of a folder.

use std::path::{Path, PathBuf};

/// The file's code with comments and the contents of string literals blanked out, so a doc
/// comment that mentions `std::time` or `crate::gui` names nothing. Line breaks are kept.
#[must_use]
pub fn code_only(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    let mut block_depth = 0usize;
    while let Some(c) = chars.next() {
        if block_depth > 0 {
            if c == '*' && chars.peek() == Some(&'/') {
                chars.next();
                block_depth -= 1;
            } else if c == '/' && chars.peek() == Some(&'*') {
                chars.next();
                block_depth += 1;
            } else if c == '\n' {
                out.push('\n');
            }
            continue;
        }
        match c {
            '/' if chars.peek() == Some(&'/') => {
                for d in chars.by_ref() {
                    if d == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                block_depth = 1;
            }
            '"' => {
                out.push('"');
                let mut escaped = false;
                for d in chars.by_ref() {
                    if d == '\n' {
                        out.push('\n');
                    }
                    if escaped {
                        escaped = false;
                    } else if d == '\\' {
                        escaped = true;
                    } else if d == '"' {
                        break;
                    }
                }
                out.push('"');
            }
            _ => out.push(c),
        }
    }
    out
}

/// `code` (as [`code_only`] gives it) without the items marked `#[cfg(test)]`: from the
/// attribute to the `;` that ends the item, or to the end of the braces that hold its body.
#[must_use]
pub fn production_only(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = &rest[at + "#[cfg(test)]".len()..];
        rest = &after[item_end(after)..];
    }
    out.push_str(rest);
    out
}

/// Where the item at the start of `code` ends: after its `;` or its closing brace, whichever
/// comes first outside brackets and parentheses (`fn f() -> [u8; 3] { .. }` ends at the brace).
fn item_end(code: &str) -> usize {
    let mut nesting = 0usize;
    let mut braces = 0usize;
    for (i, c) in code.char_indices() {
        match c {
            '(' | '[' if braces == 0 => nesting += 1,
            ')' | ']' if braces == 0 => nesting = nesting.saturating_sub(1),
            ';' if braces == 0 && nesting == 0 => return i + 1,
            '{' => braces += 1,
            '}' => {
                braces = braces.saturating_sub(1);
                if braces == 0 {
                    return i + 1;
                }
            }
            _ => {}
        }
    }
    code.len()
}

/// The production code of a source text: comments, literals and `#[cfg(test)]` items out.
#[must_use]
pub fn production_code(text: &str) -> String {
    production_only(&code_only(text))
}

/// Every `.rs` file under `dir`, sorted.
///
/// # Panics
/// When the folder cannot be read.
#[must_use]
pub fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect(dir, &mut out);
    out.sort();
    out
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            collect(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The `src` folder of one of the workspace's crates (`"control-core"`, `"app"`).
#[must_use]
pub fn crate_src(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(name).join("src")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn production_code_leaves_out_test_items_of_every_shape() {
        let code =
            "fn a() {}\n#[cfg(test)]\nuse x::y;\nfn b() {}\n#[cfg(test)]\nfn c() -> [u8; 3] { [0; 3] }\nfn d() {}";
        let kept = production_only(code);
        assert!(kept.contains("fn a()") && kept.contains("fn b()") && kept.contains("fn d()"), "{kept}");
        assert!(!kept.contains("x::y") && !kept.contains("fn c"), "{kept}");
    }

    #[test]
    fn comments_and_strings_name_nothing() {
        let code = code_only("// crate::gui\nlet s = \"crate::app\"; /* crate::x */ f();");
        assert!(!code.contains("crate::"), "{code}");
        assert!(code.contains("f();"));
    }
}
