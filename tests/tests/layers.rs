//! One-way layers (ARCHITECTURE.md, "Layers"): every import in the production code of
//! control-core and of the app runs down the order written here, and no files import each
//! other round a loop. The graph is read from the sources by `tonus_tests::layers`.

use tonus_tests::layers::{Edge, Graph, against_order, cycles};
use tonus_tests::source::{crate_src, sources_of};

/// control-core, lowest first: the papers' models, the configuration files' types, the
/// controllers, the simulator, the device and its link (an edge), the real-time runtime (an
/// edge), sessions on top of the tick, and the procedures that run sessions.
const CORE: &[&[&str]] =
    &[&["model"], &["config"], &["control"], &["sim"], &["device"], &["runtime"], &["session"], &["procedures"]];

/// The app, lowest first: text for the terminal, signals, the disk (session files, the data
/// folder, outputs), the live session, the console, and the command line that opens it.
const APP: &[&[&str]] = &[&["text"], &["signals"], &["disk"], &["live"], &["gui"], &["cli"]];

fn shown(bad: &[(Edge, String)]) -> String {
    bad.iter()
        .map(|(e, why)| format!("{} imports {} (`{}`): {why}", e.from, e.to, e.what))
        .collect::<Vec<_>>()
        .join("\n")
}

fn check(name: &str, order: &[&[&str]]) {
    let graph = Graph::of_folder(&crate_src(name));
    assert!(graph.len() > 20, "only {} files in {name}: the folder moved?", graph.len());
    for layer in graph.layers() {
        assert!(
            order.iter().any(|g| g.contains(&layer.as_str())),
            "{name}: layer `{layer}` has no place in the order of tests/layers.rs"
        );
    }
    let edges = graph.edges();
    let bad = against_order(&edges, order);
    assert!(bad.is_empty(), "{name}: imports against the layer order:\n{}", shown(&bad));
    let loops = cycles(&edges);
    assert!(loops.is_empty(), "{name}: files that import each other round a loop:\n{loops:#?}");
}

#[test]
fn control_core_imports_run_one_way() {
    check("control-core", CORE);
}

#[test]
fn app_imports_run_one_way() {
    check("app", APP);
}

#[test]
fn no_console_view_imports_the_console() {
    let edges = Graph::of_folder(&crate_src("app")).edges();
    let into_app: Vec<&Edge> =
        edges.iter().filter(|e| e.to == "gui/app.rs" && e.from.starts_with("gui/") && e.from != "gui/mod.rs").collect();
    assert!(into_app.is_empty(), "views must not import gui/app.rs: {into_app:#?}");
}

/// The real tree with one file changed as a careless change would change it.
fn planted(name: &str, file: &str, line: &str) -> Graph {
    let mut sources = sources_of(&crate_src(name));
    for (rel, text) in &mut sources {
        if rel == file {
            *text = format!("{line}\n{text}");
        }
    }
    assert!(sources.iter().any(|(p, _)| p == file), "{file} is not in {name}");
    Graph::from_sources(&sources)
}

#[test]
fn the_check_fails_on_a_planted_back_import() {
    let graph = planted("control-core", "model/math.rs", "use crate::session::Session;");
    let bad = against_order(&graph.edges(), CORE);
    assert_eq!(bad.len(), 1, "{}", shown(&bad));
    assert_eq!((bad[0].0.from.as_str(), bad[0].1.as_str()), ("model/math.rs", "`model` is below `session`"));
}

#[test]
fn the_check_fails_on_a_planted_cycle() {
    // The command uses the hybrid law; a hybrid law that used the command closes a loop, in
    // one layer, so only the loop check sees it.
    let graph = planted("control-core", "control/hybrid.rs", "use crate::control::command::Command;");
    assert!(against_order(&graph.edges(), CORE).is_empty());
    let loops = cycles(&graph.edges());
    assert!(
        loops
            .iter()
            .any(|c| c.contains(&"control/hybrid.rs".to_owned()) && c.contains(&"control/command.rs".to_owned())),
        "{loops:#?}"
    );
}

#[test]
fn the_check_fails_on_a_planted_console_import_in_the_app() {
    let graph = planted("app", "disk/files.rs", "use crate::gui::run;");
    let bad = against_order(&graph.edges(), APP);
    assert!(bad.iter().any(|(e, _)| e.from == "disk/files.rs"), "{}", shown(&bad));
}
