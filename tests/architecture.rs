//! The import rules of ARCHITECTURE.md, read from the tree: every `use crate::…`
//! line, inline `crate::…` path and `super::…` path in the library, and every
//! `stenoscope::…` path in the binary, must name a layer that ARCHITECTURE.md's
//! "may use" table allows for the file's layer; the files of `app/` that draw
//! with egui use no file system, `io`, pipeline stage or workflow; and no two
//! files import each other, directly or round a cycle.

// Test helpers outside #[test] functions may panic too.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file: src/app/panels/views.rs → ["app", "panels", "views"].
fn module_of(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(root().join("src")).unwrap();
    let mut parts: Vec<String> =
        rel.iter().map(|c| c.to_string_lossy().trim_end_matches(".rs").to_string()).collect();
    if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
        parts.pop();
    }
    parts
}

/// The code without comments and string literals' contents (doc comments name paths too).
fn code_of(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        let code = match line.find("//") {
            Some(i) if !line[..i].contains('"') => &line[..i],
            _ => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// Paths that follow `prefix` in the code, as identifier chains, with `use`
/// groups expanded one level: `crate::a::{b, c::d}` gives a::b and a::c::d.
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    paths_after_where(code, prefix, false)
}

/// As [`paths_after`]; `standalone` skips matches inside a longer path (`a::prefix…`).
fn paths_after_where(code: &str, prefix: &str, standalone: bool) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    let mut start = 0;
    while let Some(i) = code[start..].find(prefix) {
        let at = start + i;
        start = at + prefix.len();
        if at > 0
            && (bytes[at - 1].is_ascii_alphanumeric()
                || bytes[at - 1] == b'_'
                || (standalone && bytes[at - 1] == b':'))
        {
            continue;
        }
        let rest = &code[start..];
        let mut chain = Vec::new();
        let mut pos = 0;
        loop {
            let id: String = rest[pos..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if id.is_empty() {
                break;
            }
            pos += id.len();
            chain.push(id);
            if rest[pos..].starts_with("::") {
                pos += 2;
            } else {
                break;
            }
        }
        if rest[pos..].starts_with('{') {
            let end = rest[pos..].find('}').map_or(rest.len(), |e| pos + e);
            for item in rest[pos + 1..end].split(',') {
                let item: Vec<String> = item
                    .trim()
                    .split("::")
                    .map(|s| s.trim().to_string())
                    .filter(|s| !s.is_empty() && s != "self")
                    .collect();
                let mut c = chain.clone();
                c.extend(
                    item.into_iter().take_while(|s| {
                        s.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
                    }),
                );
                out.push(c);
            }
        } else if !chain.is_empty() {
            out.push(chain);
        }
    }
    out
}

/// The "may use" table of ARCHITECTURE.md: layer → layers it may use.
fn allowed() -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let mut rules = BTreeMap::new();
    let mut in_table = false;
    for line in text.lines() {
        if line.starts_with("| layer | may use |") {
            in_table = true;
            continue;
        }
        if in_table {
            if !line.starts_with('|') {
                break;
            }
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            if cells.len() < 2 || cells[0].starts_with("---") {
                continue;
            }
            let layer = cells[0].trim_matches('`').to_string();
            let uses = cells[1]
                .split(',')
                .map(|s| s.trim().trim_matches('`').to_string())
                .filter(|s| !s.is_empty() && s != "—")
                .collect();
            rules.insert(layer, uses);
        }
    }
    assert!(!rules.is_empty(), "ARCHITECTURE.md has no '| layer | may use |' table");
    rules
}

/// The layer of a file: its top module, `cli` for the binary's files.
fn layer_of(file: &Path) -> Option<String> {
    let m = module_of(file);
    match m.first().map(String::as_str) {
        None => None,
        Some("main" | "cli") => Some("cli".into()),
        Some(top) => Some(top.to_string()),
    }
}

/// The file a module path names: the longest prefix that is a file of the tree.
fn file_for(path: &[String], files: &BTreeSet<Vec<String>>) -> Option<Vec<String>> {
    (1..=path.len()).rev().map(|n| path[..n].to_vec()).find(|p| files.contains(p))
}

/// Every file's references to other modules, as module paths from the crate root.
fn references() -> Vec<(PathBuf, Vec<Vec<String>>)> {
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let code = code_of(&std::fs::read_to_string(&f).unwrap());
            let module = module_of(&f);
            let binary = matches!(module.first().map(String::as_str), Some("main" | "cli"));
            let mut refs = paths_after(&code, if binary { "stenoscope::" } else { "crate::" });
            // super:: resolves against the file's own module (mod.rs files are their module).
            let is_mod = f.file_name().is_some_and(|n| n == "mod.rs");
            for p in paths_after(&code, "super::") {
                let mut base = module.clone();
                if !is_mod {
                    base.pop();
                }
                let mut chain = p.as_slice();
                while chain.first().is_some_and(|s| s == "super") {
                    base.pop();
                    chain = &chain[1..];
                }
                base.extend(chain.iter().cloned());
                refs.push(base);
            }
            // A module imported by name and used through it (`use super::panels;`
            // then `panels::menu::menu_ui(…)`) names the file it reaches.
            let aliases: Vec<Vec<String>> = refs.clone();
            for alias in aliases {
                let Some(name) = alias.last() else { continue };
                for rest in paths_after_where(&code, &format!("{name}::"), true) {
                    let mut full = alias.clone();
                    full.extend(rest);
                    refs.push(full);
                }
            }
            (f, refs)
        })
        .collect()
}

#[test]
fn every_module_uses_only_the_layers_architecture_md_allows() {
    let rules = allowed();
    let mut broken = Vec::new();
    for (file, refs) in references() {
        let Some(layer) = layer_of(&file) else { continue };
        let Some(may) = rules.get(&layer) else {
            broken.push(format!(
                "{}: layer `{layer}` is not in ARCHITECTURE.md's table",
                file.display()
            ));
            continue;
        };
        for r in refs {
            let Some(target) = r.first() else { continue };
            if target != &layer && !may.contains(target) {
                broken.push(format!("{}: `{layer}` uses `{}`", file.display(), r.join("::")));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "imports that ARCHITECTURE.md does not allow:\n{}",
        broken.join("\n")
    );
}

#[test]
fn app_files_that_draw_use_no_file_system_io_or_stage() {
    let mut broken = Vec::new();
    for (file, refs) in references() {
        if module_of(&file).first().map(String::as_str) != Some("app") {
            continue;
        }
        let text = code_of(&std::fs::read_to_string(&file).unwrap());
        if !text.contains("egui::") {
            continue;
        }
        if text.contains("std::fs") {
            broken.push(format!("{}: draws with egui and uses std::fs", file.display()));
        }
        for r in refs {
            if matches!(
                r.first().map(String::as_str),
                Some("io" | "pipeline" | "workflow" | "eval" | "synth")
            ) {
                broken.push(format!(
                    "{}: draws with egui and uses `{}`",
                    file.display(),
                    r.join("::")
                ));
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

#[test]
fn no_import_cycle_between_files() {
    let refs = references();
    let modules: BTreeSet<Vec<String>> = refs.iter().map(|(f, _)| module_of(f)).collect();
    let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
    for (file, rs) in &refs {
        let from = module_of(file);
        for r in rs {
            if let Some(to) = file_for(r, &modules)
                && to != from
                // A module's own mod.rs re-exporting or declaring it is not an import.
                && !from.is_empty()
                && !to.starts_with(&from)
            {
                edges.entry(from.clone()).or_default().insert(to);
            }
        }
    }
    // Depth-first search for a back edge.
    fn visit(
        n: &Vec<String>,
        edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<Vec<String>>> {
        state.insert(n.clone(), 1);
        stack.push(n.clone());
        for m in edges.get(n).into_iter().flatten() {
            match state.get(m).copied() {
                Some(1) => {
                    let i = stack.iter().position(|s| s == m).unwrap_or(0);
                    let mut cycle = stack[i..].to_vec();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                None => {
                    if let Some(c) = visit(m, edges, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in edges.keys() {
        if !state.contains_key(n)
            && let Some(c) = visit(n, &edges, &mut state, &mut Vec::new())
        {
            let names: Vec<String> = c.iter().map(|m| m.join("::")).collect();
            panic!("import cycle between files: {}", names.join(" → "));
        }
    }
}

#[test]
fn the_rules_catch_a_forbidden_import() {
    // The parser sees the forms the rules count.
    let code = code_of(
        "use crate::io::{self, calib::load};\nlet x = crate::pipeline::segment::lumen(a); // crate::app::x\n",
    );
    let paths = paths_after(&code, "crate::");
    assert!(paths.contains(&vec!["io".to_string()]), "{paths:?}");
    assert!(paths.contains(&vec!["io".into(), "calib".into(), "load".into()]), "{paths:?}");
    assert!(
        paths.contains(&vec!["pipeline".into(), "segment".into(), "lumen".into()]),
        "{paths:?}"
    );
    assert!(!paths.iter().any(|p| p[0] == "app"), "comments are not code: {paths:?}");
    assert!(!allowed()["pipeline"].contains("io"), "pipeline must not use io");
}
