//! The import graph of a crate's production code, for the one-way layer test
//! (`tests/layers.rs`, ARCHITECTURE.md "Layers").
//!
//! Every `use` and every path that starts at `crate::`, `super::`, `self::`, a child module or a
//! name a `use` bound is resolved to the file that defines what it names, following re-exports
//! and glob imports. A module's own face, the `pub use` of something inside it, is no
//! dependency of that file: who uses the name through it depends on the file that defines it.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use crate::source::{is_ident_char, production_code, sources_of};

/// One leaf of a `use` tree.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UseLeaf {
    /// The path as written, `self`/`super`/`crate` included; for a glob, the module's path.
    pub path: Vec<String>,
    /// The name it binds (`None` for a glob `*`, `_` for `as _`).
    pub alias: Option<String>,
    /// `pub use` (any visibility): a re-export.
    pub public: bool,
}

/// One source file of the crate, as the graph sees it.
#[derive(Debug)]
struct File {
    /// Path relative to `src/`, with `/`.
    path: String,
    /// Its module path (`session/runner.rs` is `["session", "runner"]`, `lib.rs` is `[]`).
    module: Vec<String>,
    /// Items it defines: types, functions, constants, statics, traits, exported macros.
    items: BTreeSet<String>,
    uses: Vec<UseLeaf>,
    /// Paths in its code outside `use` statements, split at `::`.
    paths: Vec<Vec<String>>,
}

/// An import of one file by another: `from` names `what`, which `to` defines.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Edge {
    pub from: String,
    pub to: String,
    pub what: String,
}

/// A crate's files and the imports between them.
#[derive(Debug)]
pub struct Graph {
    files: Vec<File>,
    by_module: HashMap<Vec<String>, usize>,
    /// `#[macro_export]` macros live at the crate's root, wherever they are written.
    macros: HashMap<String, usize>,
}

/// `session/runner.rs` → `["session", "runner"]`; `lib.rs`, `main.rs` → `[]`.
fn module_of(path: &str) -> Vec<String> {
    let mut parts: Vec<String> = path.trim_end_matches(".rs").split('/').map(str::to_owned).collect();
    if matches!(parts.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        parts.pop();
    }
    parts
}

/// Whitespace squeezed to single spaces and taken out around `::`, braces and commas.
fn squeeze(code: &str) -> String {
    let squeezed = code.split_whitespace().collect::<Vec<_>>().join(" ");
    let mut out = squeezed;
    for tight in ["::", "{", "}", ",", ";"] {
        out = out.replace(&format!(" {tight}"), tight).replace(&format!("{tight} "), tight);
    }
    out
}

/// The leaves of one `use` tree (the text between `use` and `;`, squeezed).
#[must_use]
pub fn use_leaves(tree: &str, public: bool) -> Vec<UseLeaf> {
    let mut out = Vec::new();
    leaves_into(tree.trim().trim_start_matches("::"), &[], public, &mut out);
    out
}

fn leaves_into(tree: &str, prefix: &[String], public: bool, out: &mut Vec<UseLeaf>) {
    let tree = tree.trim();
    if tree.is_empty() {
        return;
    }
    if let (Some(open), true) = (tree.find('{'), tree.ends_with('}')) {
        let mut path = prefix.to_vec();
        path.extend(segments(tree[..open].trim_end_matches("::")));
        for part in split_top_level(&tree[open + 1..tree.len() - 1]) {
            leaves_into(part, &path, public, out);
        }
        return;
    }
    let (written, alias) = match tree.split_once(" as ") {
        Some((p, a)) => (p.trim(), Some(a.trim().to_owned())),
        None => (tree, None),
    };
    let mut path = prefix.to_vec();
    path.extend(segments(written));
    match path.last().map(String::as_str) {
        Some("*") => {
            path.pop();
            out.push(UseLeaf { path, alias: None, public });
        }
        Some("self") => {
            path.pop();
            let alias = alias.or_else(|| path.last().cloned());
            out.push(UseLeaf { path, alias, public });
        }
        Some(last) => {
            let alias = alias.or_else(|| Some(last.to_owned()));
            out.push(UseLeaf { path, alias, public });
        }
        None => {}
    }
}

fn segments(path: &str) -> impl Iterator<Item = String> + '_ {
    path.split("::").filter(|s| !s.is_empty()).map(str::to_owned)
}

/// `a, b::{c, d}, e` split at the commas outside braces.
fn split_top_level(list: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let mut depth = 0usize;
    let mut start = 0;
    for (i, c) in list.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth = depth.saturating_sub(1),
            ',' if depth == 0 => {
                parts.push(&list[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&list[start..]);
    parts
}

/// Whether the word at `at` in `code` stands alone (not part of a longer identifier).
fn word_at(code: &str, at: usize, word: &str) -> bool {
    code[at..].starts_with(word)
        && !code[..at].chars().next_back().is_some_and(is_ident_char)
        && !code[at + word.len()..].chars().next().is_some_and(is_ident_char)
}

/// The `use` statements of squeezed code, each as (tree, public), and the code without them.
fn split_uses(code: &str) -> (Vec<(String, bool)>, String) {
    let mut uses = Vec::new();
    let mut rest = String::with_capacity(code.len());
    let mut from = 0;
    let mut search = 0;
    while let Some(found) = code[search..].find("use ") {
        let at = search + found;
        if !word_at(code, at, "use") {
            search = at + 1;
            continue;
        }
        let Some(end) = code[at..].find(';').map(|e| at + e) else { break };
        let before = code[..at].trim_end();
        let public = before.ends_with("pub")
            || (before.ends_with(')') && before.rfind("pub(").is_some_and(|p| !before[p..].contains(';')));
        rest.push_str(&code[from..at]);
        uses.push((code[at + "use ".len()..end].to_owned(), public));
        from = end + 1;
        search = from;
    }
    rest.push_str(&code[from..]);
    (uses, rest)
}

/// Every `a::b::c` path in code (generic arguments end a path).
fn paths_in(code: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes: Vec<char> = code.chars().collect();
    let mut i = 0;
    while i < bytes.len() {
        let starts = is_ident_char(bytes[i]) && (i == 0 || !(is_ident_char(bytes[i - 1]) || bytes[i - 1] == ':'));
        if !starts {
            i += 1;
            continue;
        }
        let mut path = Vec::new();
        let mut j = i;
        loop {
            let start = j;
            while j < bytes.len() && is_ident_char(bytes[j]) {
                j += 1;
            }
            path.push(bytes[start..j].iter().collect::<String>());
            if j + 2 < bytes.len() && bytes[j] == ':' && bytes[j + 1] == ':' && is_ident_char(bytes[j + 2]) {
                j += 2;
            } else {
                break;
            }
        }
        if path.len() > 1 {
            out.push(path);
        }
        i = j.max(i + 1);
    }
    out
}

/// The items a file defines at any depth (a name is enough to find its file).
fn items_in(code: &str) -> BTreeSet<String> {
    const KINDS: [&str; 9] = ["struct", "enum", "fn", "const", "static", "type", "trait", "union", "macro_rules!"];
    let mut out = BTreeSet::new();
    for kind in KINDS {
        let mut search = 0;
        while let Some(found) = code[search..].find(kind) {
            let at = search + found;
            search = at + kind.len();
            if !word_at(code, at, kind.trim_end_matches('!')) && kind != "macro_rules!" {
                continue;
            }
            let name: String = code[search..].trim_start().chars().take_while(|&c| is_ident_char(c)).collect();
            if !name.is_empty() && !matches!(name.as_str(), "_" | "fn" | "str" | "mut" | "self") {
                out.insert(name);
            }
        }
    }
    out
}

/// Names of the `#[macro_export]` macros of a file.
fn exported_macros(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut search = 0;
    while let Some(found) = code[search..].find("#[macro_export]") {
        let at = search + found + "#[macro_export]".len();
        search = at;
        if let Some(rest) = code[at..].trim_start().strip_prefix("macro_rules!") {
            out.push(rest.trim_start().chars().take_while(|&c| is_ident_char(c)).collect());
        }
    }
    out
}

impl Graph {
    /// The graph of a crate from its sources: `(path under src/, text)`. `main.rs` is a crate
    /// of its own (the binary) and is left out when a `lib.rs` is there.
    #[must_use]
    pub fn from_sources(sources: &[(String, String)]) -> Self {
        let has_lib = sources.iter().any(|(p, _)| p == "lib.rs");
        let mut files = Vec::new();
        let mut macros = HashMap::new();
        for (path, text) in sources {
            if has_lib && path == "main.rs" {
                continue;
            }
            let code = squeeze(&production_code(text));
            let (use_trees, rest) = split_uses(&code);
            let uses = use_trees.iter().flat_map(|(tree, public)| use_leaves(tree, *public)).collect();
            for name in exported_macros(&code) {
                macros.insert(name, files.len());
            }
            files.push(File {
                path: path.clone(),
                module: module_of(path),
                items: items_in(&code),
                uses,
                paths: paths_in(&rest),
            });
        }
        let by_module = files.iter().enumerate().map(|(i, f)| (f.module.clone(), i)).collect();
        Self { files, by_module, macros }
    }

    /// The graph of the crate whose `src/` folder is `src`.
    ///
    /// # Panics
    /// When a file cannot be read.
    #[must_use]
    pub fn of_folder(src: &std::path::Path) -> Self {
        Self::from_sources(&sources_of(src))
    }

    /// How many files the graph holds.
    #[must_use]
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the graph holds no file.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The path under `src/` of every file, in order.
    #[must_use]
    pub fn paths(&self) -> Vec<&str> {
        self.files.iter().map(|f| f.path.as_str()).collect()
    }

    /// `path` as written in `file`, made absolute from the crate root; `None` when it leaves
    /// the crate (another crate, `std`, a local variable's method).
    fn absolute(&self, file: usize, path: &[String]) -> Option<Vec<String>> {
        self.absolute_within(file, path, 0)
    }

    fn absolute_within(&self, file: usize, path: &[String], depth: usize) -> Option<Vec<String>> {
        if depth > 8 {
            return None;
        }
        let here = &self.files[file];
        let first = path.first()?;
        let mut module = here.module.clone();
        match first.as_str() {
            "crate" => return Some(path[1..].to_vec()),
            "self" => {}
            "super" => {
                let mut rest = path;
                while rest.first().is_some_and(|s| s == "super") {
                    module.pop()?;
                    rest = &rest[1..];
                }
                module.extend(rest.iter().cloned());
                return Some(module);
            }
            _ => {
                let mut child = module.clone();
                child.push(first.clone());
                if self.by_module.contains_key(&child) {
                    module.extend(path.iter().cloned());
                    return Some(module);
                }
                let bound = here.uses.iter().find(|u| u.alias.as_deref() == Some(first.as_str()))?;
                let mut target = self.absolute_within(file, &bound.path, depth + 1)?;
                target.extend(path[1..].iter().cloned());
                return Some(target);
            }
        }
        module.extend(path[1..].iter().cloned());
        Some(module)
    }

    /// The file that defines what the absolute `path` names.
    fn resolve(&self, path: &[String], depth: usize) -> Option<usize> {
        let mut module: Vec<String> = Vec::new();
        for (i, seg) in path.iter().enumerate() {
            let here = *self.by_module.get(&module)?;
            let mut child = module.clone();
            child.push(seg.clone());
            if self.by_module.contains_key(&child) {
                module = child;
                continue;
            }
            if module.is_empty()
                && let Some(&file) = self.macros.get(seg)
            {
                return Some(file);
            }
            let file = &self.files[here];
            if file.items.contains(seg) || depth > 16 {
                return Some(here);
            }
            if let Some(bound) = file.uses.iter().find(|u| u.alias.as_deref() == Some(seg.as_str())) {
                let Some(mut target) = self.absolute(here, &bound.path) else { return Some(here) };
                target.extend(path[i + 1..].iter().cloned());
                return self.resolve(&target, depth + 1).or(Some(here));
            }
            for glob in file.uses.iter().filter(|u| u.alias.is_none()) {
                let Some(mut target) = self.absolute(here, &glob.path) else { continue };
                if self.names(&target, seg) {
                    target.extend(path[i..].iter().cloned());
                    return self.resolve(&target, depth + 1).or(Some(here));
                }
            }
            return Some(here);
        }
        self.by_module.get(&module).copied()
    }

    /// Whether the module `module` has a child, an item or a binding called `name`.
    fn names(&self, module: &[String], name: &str) -> bool {
        let Some(&file) = self.by_module.get(module) else { return false };
        let mut child = module.to_vec();
        child.push(name.to_owned());
        self.by_module.contains_key(&child)
            || self.files[file].items.contains(name)
            || self.files[file].uses.iter().any(|u| u.alias.as_deref() == Some(name))
    }

    /// Every import between two files of the crate, each once per (from, to) with the first
    /// name seen.
    #[must_use]
    pub fn edges(&self) -> Vec<Edge> {
        let mut found: BTreeMap<(usize, usize), String> = BTreeMap::new();
        for (i, file) in self.files.iter().enumerate() {
            let written = file
                .uses
                .iter()
                .map(|u| (u.path.clone(), u.public))
                .chain(file.paths.iter().map(|p| (p.clone(), false)));
            for (path, public) in written {
                let Some(absolute) = self.absolute(i, &path) else { continue };
                let Some(to) = self.resolve(&absolute, 0) else { continue };
                if to == i || (public && self.files[to].module.starts_with(&file.module)) {
                    continue;
                }
                found.entry((i, to)).or_insert_with(|| path.join("::"));
            }
        }
        found
            .into_iter()
            .map(|((from, to), what)| Edge {
                from: self.files[from].path.clone(),
                to: self.files[to].path.clone(),
                what,
            })
            .collect()
    }

    /// The top-level module (layer) of a file: `session/runner.rs` is `session`; `lib.rs` is "".
    #[must_use]
    pub fn layer_of(path: &str) -> String {
        module_of(path).first().cloned().unwrap_or_default()
    }

    /// The top-level modules of the crate.
    #[must_use]
    pub fn layers(&self) -> BTreeSet<String> {
        self.files.iter().filter_map(|f| f.module.first().cloned()).collect()
    }
}

/// The imports that run against `order` (lowest layer first; the layers of one entry are
/// siblings that may not import each other): `(edge, why)`. The crate root is outside it.
#[must_use]
pub fn against_order(edges: &[Edge], order: &[&[&str]]) -> Vec<(Edge, String)> {
    let rank = |layer: &str| order.iter().position(|group| group.contains(&layer));
    let mut out = Vec::new();
    for edge in edges {
        let (from, to) = (Graph::layer_of(&edge.from), Graph::layer_of(&edge.to));
        if from.is_empty() || from == to {
            continue;
        }
        let why = match (rank(&from), rank(&to)) {
            (Some(a), Some(b)) if b > a => format!("`{from}` is below `{to}`"),
            (Some(a), Some(b)) if a == b => format!("`{from}` and `{to}` are siblings"),
            (None, _) => format!("`{from}` has no place in the order"),
            (_, None) => format!("`{to}` has no place in the order"),
            _ => continue,
        };
        out.push((edge.clone(), why));
    }
    out
}

/// The groups of files that import each other round a loop (strongly connected components of
/// more than one file), each sorted.
#[must_use]
pub fn cycles(edges: &[Edge]) -> Vec<Vec<String>> {
    let mut nodes: Vec<&str> = edges.iter().flat_map(|e| [e.from.as_str(), e.to.as_str()]).collect();
    nodes.sort_unstable();
    nodes.dedup();
    let index: HashMap<&str, usize> = nodes.iter().enumerate().map(|(i, n)| (*n, i)).collect();
    let mut next = vec![Vec::new(); nodes.len()];
    for e in edges {
        next[index[e.from.as_str()]].push(index[e.to.as_str()]);
    }
    let mut tarjan = Tarjan {
        next: &next,
        index: vec![None; nodes.len()],
        low: vec![0; nodes.len()],
        stack: Vec::new(),
        on_stack: vec![false; nodes.len()],
        counter: 0,
        found: Vec::new(),
    };
    for v in 0..nodes.len() {
        if tarjan.index[v].is_none() {
            tarjan.visit(v);
        }
    }
    let mut out: Vec<Vec<String>> = tarjan
        .found
        .into_iter()
        .filter(|c| c.len() > 1)
        .map(|c| {
            let mut names: Vec<String> = c.into_iter().map(|v| nodes[v].to_owned()).collect();
            names.sort();
            names
        })
        .collect();
    out.sort();
    out
}

struct Tarjan<'a> {
    next: &'a [Vec<usize>],
    index: Vec<Option<usize>>,
    low: Vec<usize>,
    stack: Vec<usize>,
    on_stack: Vec<bool>,
    counter: usize,
    found: Vec<Vec<usize>>,
}

impl Tarjan<'_> {
    fn visit(&mut self, v: usize) {
        self.index[v] = Some(self.counter);
        self.low[v] = self.counter;
        self.counter += 1;
        self.stack.push(v);
        self.on_stack[v] = true;
        for &w in &self.next[v] {
            match self.index[w] {
                None => {
                    self.visit(w);
                    self.low[v] = self.low[v].min(self.low[w]);
                }
                Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                Some(_) => {}
            }
        }
        if Some(self.low[v]) == self.index[v] {
            let mut component = Vec::new();
            while let Some(w) = self.stack.pop() {
                self.on_stack[w] = false;
                component.push(w);
                if w == v {
                    break;
                }
            }
            self.found.push(component);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(files: &[(&str, &str)]) -> Graph {
        let sources: Vec<(String, String)> = files.iter().map(|(p, t)| ((*p).to_owned(), (*t).to_owned())).collect();
        Graph::from_sources(&sources)
    }

    fn pairs(g: &Graph) -> Vec<(String, String)> {
        g.edges().into_iter().map(|e| (e.from, e.to)).collect()
    }

    #[test]
    fn use_trees_split_into_leaves() {
        let leaves = use_leaves("crate::a::{self, b::{C, D as E}, *}", false);
        let shown: Vec<(String, Option<String>)> = leaves.into_iter().map(|l| (l.path.join("::"), l.alias)).collect();
        assert_eq!(
            shown,
            [
                ("crate::a".to_owned(), Some("a".to_owned())),
                ("crate::a::b::C".to_owned(), Some("C".to_owned())),
                ("crate::a::b::D".to_owned(), Some("E".to_owned())),
                ("crate::a".to_owned(), None),
            ]
        );
    }

    #[test]
    fn re_exports_lead_to_the_defining_file_and_a_face_is_no_import() {
        let g = graph(&[
            ("lib.rs", "pub mod s; pub mod r;"),
            ("s/mod.rs", "mod k; pub use k::Sample;"),
            ("s/k.rs", "pub struct Sample;"),
            ("r/mod.rs", "use crate::s::Sample; fn f(_: Sample) {}"),
        ]);
        assert_eq!(pairs(&g), [("r/mod.rs".to_owned(), "s/k.rs".to_owned())]);
    }

    #[test]
    fn super_child_and_bound_paths_resolve() {
        let g = graph(&[
            ("lib.rs", "pub mod a;"),
            ("a/mod.rs", "mod b; mod c; pub struct T; fn f() { b::g(); }"),
            ("a/b.rs", "use super::c; pub fn g() { c::h(); }"),
            ("a/c.rs", "pub fn h() { let _ = super::T; }"),
        ]);
        let mut p = pairs(&g);
        p.sort();
        let want = [("a/b.rs", "a/c.rs"), ("a/c.rs", "a/mod.rs"), ("a/mod.rs", "a/b.rs")];
        assert_eq!(p, want.map(|(a, b)| (a.to_owned(), b.to_owned())));
        assert_eq!(cycles(&g.edges()), [vec!["a/b.rs".to_owned(), "a/c.rs".to_owned(), "a/mod.rs".to_owned()]]);
    }

    #[test]
    fn test_code_comments_and_other_crates_are_no_imports() {
        let g = graph(&[
            ("lib.rs", "pub mod a; pub mod b;"),
            (
                "a.rs",
                "// crate::b::X\nuse std::fmt; use serde::Serialize; fn f() { let s = \"crate::b\"; }\n#[cfg(test)]\nmod tests { use crate::b::X; }",
            ),
            ("b.rs", "pub struct X;"),
        ]);
        assert!(g.edges().is_empty(), "{:?}", g.edges());
    }

    #[test]
    fn order_refuses_upward_and_sibling_imports() {
        let e = |from: &str, to: &str| Edge { from: from.into(), to: to.into(), what: String::new() };
        let edges =
            [e("low/a.rs", "high/b.rs"), e("high/b.rs", "low/a.rs"), e("x.rs", "y.rs"), e("lib.rs", "high/b.rs")];
        let order: &[&[&str]] = &[&["low"], &["high"], &["x", "y"]];
        let bad: Vec<String> =
            against_order(&edges, order).into_iter().map(|(e, why)| format!("{} {why}", e.from)).collect();
        assert_eq!(bad, ["low/a.rs `low` is below `high`", "x.rs `x` and `y` are siblings"]);
    }
}
