//! Reading the workspace's own Rust sources for the structure tests (`tests/purity.rs`,
//! `tests/layers.rs`): the code with comments and literals blanked, the production code with
//! the `#[cfg(test)]` items left out, and the files of a folder.

use std::path::{Path, PathBuf};

/// The file's code with comments and the contents of string and char literals blanked out
/// (raw strings `r#"…"#` too), so a doc comment that mentions `std::time` or `crate::gui`
/// names nothing. Line breaks are kept.
#[must_use]
pub fn code_only(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        let after_ident = i > 0 && is_ident_char(chars[i - 1]);
        if c == '/' && next == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            i = block_comment_end(&chars, i, &mut out);
        } else if let Some(end) = raw_string_end(&chars, i).filter(|_| !after_ident) {
            out.push_str("\"\"");
            out.extend(chars[i..end].iter().filter(|&&d| d == '\n'));
            i = end;
        } else if c == '"' {
            i = string_end(&chars, i, &mut out);
        } else if let Some(end) = char_literal_end(&chars, i).filter(|_| !after_ident) {
            out.push_str("' '");
            i = end;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// After the block comment (nested ones included) that starts at `i`, its line breaks kept.
fn block_comment_end(chars: &[char], mut i: usize, out: &mut String) -> usize {
    let mut depth = 0usize;
    while i < chars.len() {
        match (chars[i], chars.get(i + 1).copied()) {
            ('/', Some('*')) => {
                depth += 1;
                i += 2;
            }
            ('*', Some('/')) => {
                depth -= 1;
                i += 2;
                if depth == 0 {
                    return i;
                }
            }
            ('\n', _) => {
                out.push('\n');
                i += 1;
            }
            _ => i += 1,
        }
    }
    i
}

/// After the string literal that starts at `i` (a `"`), written as `""`, line breaks kept.
fn string_end(chars: &[char], mut i: usize, out: &mut String) -> usize {
    out.push('"');
    i += 1;
    let mut escaped = false;
    while i < chars.len() {
        let d = chars[i];
        i += 1;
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
    i
}

/// Where the raw string (`r"…"`, `r#"…"#`, `br"…"`) that starts at `i` ends, if one does.
fn raw_string_end(chars: &[char], i: usize) -> Option<usize> {
    let mut j = i;
    if chars.get(j) == Some(&'b') {
        j += 1;
    }
    if chars.get(j) != Some(&'r') {
        return None;
    }
    j += 1;
    let hashes = chars[j..].iter().take_while(|&&c| c == '#').count();
    j += hashes;
    if chars.get(j) != Some(&'"') {
        return None;
    }
    j += 1;
    while j < chars.len() {
        if chars[j] == '"' && chars[j + 1..].iter().take(hashes).filter(|&&c| c == '#').count() == hashes {
            return Some(j + 1 + hashes);
        }
        j += 1;
    }
    Some(chars.len())
}

/// Where the char literal (`'x'`, `'\''`, `'"'`) that starts at `i` ends, if one does (a
/// lifetime `'a` is none).
fn char_literal_end(chars: &[char], i: usize) -> Option<usize> {
    if chars.get(i) != Some(&'\'') {
        return None;
    }
    match chars.get(i + 1) {
        Some('\\') => chars[i + 2..].iter().take(12).position(|&c| c == '\'').map(|p| i + 3 + p),
        Some(_) if chars.get(i + 2) == Some(&'\'') => Some(i + 3),
        _ => None,
    }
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

/// Whether `c` can be part of an identifier.
#[must_use]
pub fn is_ident_char(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Every source file under `src`: its path under `src/` (with `/`) and its text.
///
/// # Panics
/// When a file cannot be read.
#[must_use]
pub fn sources_of(src: &Path) -> Vec<(String, String)> {
    rust_files(src)
        .into_iter()
        .map(|file| {
            let rel = file.strip_prefix(src).expect("under src").to_string_lossy().replace('\\', "/");
            let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            (rel, text)
        })
        .collect()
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
    fn raw_strings_and_char_literals_hide_what_they_hold() {
        let code = code_only("let s = r#\"see https://x \"crate::gui\"\"#; let q = '\"'; f(); // g\nh('\\'');");
        assert!(!code.contains("crate::") && !code.contains("https"), "{code}");
        assert!(code.contains("f();") && code.contains("h("), "{code}");
        assert!(code_only("fn a<'a>(x: &'a str) {}").contains("&'a str"));
    }

    #[test]
    fn comments_and_strings_name_nothing() {
        let code = code_only("// crate::gui\nlet s = \"crate::app\"; /* crate::x */ f();");
        assert!(!code.contains("crate::"), "{code}");
        assert!(code.contains("f();"));
    }
}
