//! The docs a newcomer walks through hold together: every relative link and image in
//! `README.md`, `ARCHITECTURE.md` and the user guide (`docs/guide/src`, an mdBook) names a file
//! that exists, and a heading that exists when it names an anchor (GitHub's slugs); every
//! chapter is in the guide's `SUMMARY.md`; the README stays a front door (at most 200 lines)
//! and `ARCHITECTURE.md` a map (at most 300 lines of at most 100 characters). `mdbook build`
//! (in `.ci/run`) fails on a chapter missing from `SUMMARY.md` but not on a broken link: this
//! test does.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace")
}

fn guide_src() -> PathBuf {
    root().join("docs/guide/src")
}

/// Every `.md` file under `dir`, sorted.
fn markdown_under(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                todo.push(path);
            } else if path.extension().is_some_and(|x| x == "md") {
                found.push(path);
            }
        }
    }
    found.sort();
    found
}

/// The documents checked: the README, `ARCHITECTURE.md` and every chapter of the guide.
fn documents() -> Vec<PathBuf> {
    let mut docs = vec![root().join("README.md"), root().join("ARCHITECTURE.md")];
    docs.extend(markdown_under(&guide_src()));
    docs
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `text` with fenced code blocks and inline code spans blanked: a link inside code is code.
fn prose(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            out.push('\n');
            continue;
        }
        if fenced {
            out.push('\n');
            continue;
        }
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
                out.push(' ');
            } else {
                out.push(if in_code { ' ' } else { c });
            }
        }
        out.push('\n');
    }
    out
}

/// The target of every `[text](target)` and `![alt](target)` in `text`, as written.
fn links(text: &str) -> Vec<String> {
    let text = prose(text);
    let mut found = Vec::new();
    let mut rest = text.as_str();
    while let Some(at) = rest.find("](") {
        rest = &rest[at + 2..];
        let end = rest.find([')', ' ', '\n', '\t']).unwrap_or(rest.len());
        found.push(rest[..end].to_owned());
        rest = &rest[end..];
    }
    found
}

/// GitHub's anchor for a heading: lower case, spaces to hyphens, every character but letters,
/// digits, `-` and `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of every heading in `text` (a repeated one gets `-1`, `-2`, … as on GitHub).
fn anchors(text: &str) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if fenced || hashes == 0 || hashes > 6 || !line[hashes..].starts_with(' ') {
            continue;
        }
        let base = slug(&line[hashes..]);
        let n = seen.entry(base.clone()).or_insert(0);
        out.push(if *n == 0 { base.clone() } else { format!("{base}-{n}") });
        *n += 1;
    }
    out
}

/// Every relative link or image in `text` (the contents of `file`) whose file does not exist,
/// or whose anchor names no heading of its target, as `file: target (why)`.
fn broken_links(file: &Path, text: &str) -> Vec<String> {
    let dir = file.parent().expect("a folder");
    let shown = file.strip_prefix(root()).unwrap_or(file).display().to_string();
    let mut broken = Vec::new();
    for target in links(text) {
        if target.is_empty() {
            broken.push(format!("{shown}: an empty link"));
            continue;
        }
        if target.contains("://") || target.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = target.split_once('#').unwrap_or((target.as_str(), ""));
        let path = if path.is_empty() { file.to_path_buf() } else { dir.join(path) };
        if !path.exists() {
            broken.push(format!("{shown}: {target} (no such file)"));
            continue;
        }
        if !anchor.is_empty() {
            let headings = if path == file { anchors(text) } else { anchors(&read(&path)) };
            if !headings.iter().any(|h| h == anchor) {
                broken.push(format!("{shown}: {target} (no heading #{anchor} there)"));
            }
        }
    }
    broken
}

#[test]
fn every_relative_link_and_image_of_the_docs_resolves() {
    let docs = documents();
    assert!(docs.len() > 20, "only {} documents: did the guide move?", docs.len());
    let broken: Vec<String> = docs.iter().flat_map(|d| broken_links(d, &read(d))).collect();
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn every_chapter_of_the_guide_is_in_its_summary() {
    let src = guide_src();
    let summary = read(&src.join("SUMMARY.md"));
    let listed: Vec<PathBuf> = links(&summary).iter().map(|l| src.join(l)).collect();
    for chapter in markdown_under(&src) {
        if chapter.ends_with("SUMMARY.md") {
            continue;
        }
        assert!(listed.contains(&chapter), "{} is not in docs/guide/src/SUMMARY.md", chapter.display());
    }
}

#[test]
fn the_readme_is_a_front_door_and_the_architecture_a_map() {
    let readme = read(&root().join("README.md"));
    let lines = readme.lines().count();
    assert!(lines <= 200, "README.md has {lines} lines, at most 200: move the detail into docs/guide");
    let architecture = read(&root().join("ARCHITECTURE.md"));
    let lines = architecture.lines().count();
    assert!(
        lines <= 300,
        "ARCHITECTURE.md has {lines} lines, at most 300: move the detail into the engineer's chapter"
    );
    for (i, line) in architecture.lines().enumerate() {
        let n = line.chars().count();
        assert!(n <= 100, "ARCHITECTURE.md:{}: {n} characters, at most 100", i + 1);
    }
}

#[test]
fn a_planted_broken_link_image_or_anchor_fails_and_code_does_not() {
    let readme = root().join("README.md");
    let mut text = read(&readme);
    assert!(broken_links(&readme, &text).is_empty(), "the README itself must be sound first");
    text.push_str(
        "\nSee [a chapter](docs/guide/src/no-such-chapter.md), ![a picture](docs/guide/src/images/none.png),\n\
         [a heading](ARCHITECTURE.md#no-such-heading) and [this one](#nor-here).\n\
         `[in code](nowhere.md)`\n```text\n[in a block](nowhere.md)\n```\n",
    );
    let broken = broken_links(&readme, &text);
    assert_eq!(broken.len(), 4, "{broken:#?}");
    for (b, what) in broken.iter().zip(["no-such-chapter.md", "none.png", "#no-such-heading", "#nor-here"]) {
        assert!(b.starts_with("README.md: ") && b.contains(what), "{b} should name README.md and {what}");
    }
}

#[test]
fn anchors_are_githubs_slugs() {
    assert_eq!(slug("Human impedance (seed 002)"), "human-impedance-seed-002");
    assert_eq!(slug("`runtime/` — the real-time runtime (edge)"), "runtime--the-real-time-runtime-edge");
    assert_eq!(slug("The restructure, side by side (issue 9)"), "the-restructure-side-by-side-issue-9");
    assert_eq!(anchors("# A\n## A\n```\n# not a heading\n```\n#no space\n"), ["a", "a-1"]);
}
