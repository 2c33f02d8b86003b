//! The source tree's layout holds: the real-time folder uses nothing of the others, each
//! folder imports only what its `mod.rs` says it may use, and no module imports back into
//! one that imports it (no import circle). Read from the sources themselves.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

/// Every library source file under `src/` with its module path (`src/a/b.rs` → `a::b`,
/// `src/a/mod.rs` → `a`), tests left out (the `#[cfg(test)]` tail of a file, `tests.rs`).
fn sources(root: &str) -> Vec<(PathBuf, Module, String)> {
    sources_raw(root)
        .into_iter()
        .map(|(p, m, t)| (p, m, code_of(&t)))
        .collect()
}

/// The code of a file: its test tail and its comments left out (comments name modules
/// without importing them).
fn code_of(text: &str) -> String {
    let text = match text.find("\n#[cfg(test)]\nmod ") {
        Some(i) => &text[..i],
        None => text,
    };
    text.lines()
        .map(|l| l.find("//").map_or(l, |i| &l[..i]))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every library file of the crate whose sources are in `root` (`src`, `drivers/src`, …),
/// as written.
fn sources_raw(root: &str) -> Vec<(PathBuf, Module, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(root);
    let mut out = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let rel = p.strip_prefix(&root).unwrap().to_path_buf();
            let name = rel.file_name().unwrap().to_str().unwrap().to_string();
            if !name.ends_with(".rs") || name == "main.rs" || name == "tests.rs" {
                continue;
            }
            let mut m: Module = rel
                .parent()
                .unwrap()
                .components()
                .map(|c| c.as_os_str().to_str().unwrap().to_string())
                .collect();
            let stem = name.trim_end_matches(".rs");
            if stem != "mod" && stem != "lib" {
                m.push(stem.to_string());
            }
            let text = std::fs::read_to_string(&p).unwrap();
            out.push((rel, m, text));
        }
    }
    out.sort();
    out
}

fn ident_at(s: &str) -> Option<(&str, &str)> {
    let end = s
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(s.len());
    (end > 0).then(|| (&s[..end], &s[end..]))
}

/// The module paths a file names: `crate::a::b`, `super::c`, `use crate::a::{b, c}`.
fn references(module: &Module, text: &str) -> Vec<Module> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(['c', 's']) {
        let at = &rest[i..];
        let before = rest[..i].chars().last();
        rest = &rest[i + 1..];
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let (mut base, mut tail): (Module, &str) = if let Some(t) = at.strip_prefix("crate::") {
            (Vec::new(), t)
        } else if at.starts_with("super::") {
            // `a/b.rs` is module a::b, its `super` is `a`; `a/mod.rs` is `a`, its `super` the
            // crate root
            let mut m = module.clone();
            let mut t = at;
            while let Some(x) = t.strip_prefix("super::") {
                m.pop();
                t = x;
            }
            (m, t)
        } else {
            continue;
        };
        loop {
            if let Some(t) = tail.strip_prefix('{') {
                let close = t.find('}').unwrap_or(t.len());
                for item in t[..close].split(',') {
                    if let Some((id, _)) = ident_at(item.trim()) {
                        let mut m = base.clone();
                        m.push(id.to_string());
                        out.push(m);
                    }
                }
                break;
            }
            let Some((id, t)) = ident_at(tail) else { break };
            base.push(id.to_string());
            match t.strip_prefix("::") {
                Some(t) => tail = t,
                None => break,
            }
        }
        out.push(base);
    }
    out
}

/// The longest module that `path` starts with.
fn resolve(path: &Module, modules: &BTreeSet<Module>) -> Option<Module> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].to_vec())
        .find(|m| modules.contains(m))
}

fn graph(root: &str) -> BTreeMap<Module, BTreeSet<Module>> {
    let files = sources(root);
    let modules: BTreeSet<Module> = files.iter().map(|(_, m, _)| m.clone()).collect();
    let mut g: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for (_, m, text) in &files {
        let e = g.entry(m.clone()).or_default();
        for r in references(m, text) {
            if let Some(t) = resolve(&r, &modules)
                && &t != m
                && !t.is_empty()
            {
                e.insert(t);
            }
        }
    }
    g
}

fn name(m: &Module) -> String {
    m.join("::")
}

/// A circle through `start`, if any (depth-first search).
fn circle(g: &BTreeMap<Module, BTreeSet<Module>>) -> Option<Vec<Module>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        Open,
        Done,
    }
    fn visit(
        n: &Module,
        g: &BTreeMap<Module, BTreeSet<Module>>,
        marks: &mut BTreeMap<Module, Mark>,
        path: &mut Vec<Module>,
    ) -> Option<Vec<Module>> {
        match marks.get(n) {
            Some(Mark::Done) => return None,
            Some(Mark::Open) => {
                let i = path.iter().position(|p| p == n).unwrap();
                let mut c = path[i..].to_vec();
                c.push(n.clone());
                return Some(c);
            }
            None => {}
        }
        marks.insert(n.clone(), Mark::Open);
        path.push(n.clone());
        for t in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(t, g, marks, path) {
                return Some(c);
            }
        }
        path.pop();
        marks.insert(n.clone(), Mark::Done);
        None
    }
    let mut marks = BTreeMap::new();
    g.keys()
        .find_map(|n| visit(n, g, &mut marks, &mut Vec::new()))
}

/// The crates' sources: the controller, the CAN crate, the bench schema, the emulator.
const CRATES: [(&str, usize); 4] = [
    ("src", 40),
    ("drivers/src", 15),
    ("bench-config/src", 4),
    ("vcan-sim/src", 6),
];

#[test]
fn no_module_imports_back_into_one_that_imports_it() {
    for (root, at_least) in CRATES {
        let g = graph(root);
        assert!(g.len() >= at_least, "{root}: {} modules found", g.len());
        if let Some(c) = circle(&g) {
            let names: Vec<String> = c.iter().map(name).collect();
            panic!("import circle in {root}: {}", names.join(" → "));
        }
    }
}

/// Each folder's `mod.rs` says `May use: a, b.` (or `nothing`).
fn may_use() -> BTreeMap<String, BTreeSet<String>> {
    let mut out = BTreeMap::new();
    for (rel, m, text) in sources_raw("src") {
        if m.len() != 1 || !rel.ends_with("mod.rs") {
            continue;
        }
        let line = text
            .lines()
            .find(|l| l.starts_with("//! May use:"))
            .unwrap_or_else(|| panic!("src/{} does not say what it may use", rel.display()));
        let list = line.trim_start_matches("//! May use:").trim();
        let names: BTreeSet<String> = if list.starts_with("nothing") {
            BTreeSet::new()
        } else {
            list.trim_end_matches('.')
                .split(',')
                .map(|s| s.trim().to_string())
                .collect()
        };
        out.insert(m[0].clone(), names);
    }
    out
}

#[test]
fn each_folder_uses_only_what_its_mod_rs_allows() {
    let allowed = may_use();
    let folders: BTreeSet<String> = allowed.keys().cloned().collect();
    assert!(
        folders.contains("rt") && folders.contains("campaign"),
        "{folders:?}"
    );
    let mut wrong = Vec::new();
    for (from, to) in graph("src") {
        for t in to {
            let (f, t0) = (&from[0], &t[0]);
            if f == t0 || !folders.contains(f) {
                continue;
            }
            if !allowed[f].contains(t0) {
                wrong.push(format!(
                    "{} uses {} ({f} may use {:?})",
                    name(&from),
                    name(&t),
                    allowed[f]
                ));
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

/// The loop is independent of the plan, the shell and its simulation.
#[test]
fn the_real_time_folder_imports_nothing_of_plan_host_or_the_emulator() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/rt");
    let mut stack = vec![root];
    let mut seen = 0;
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            seen += 1;
            for bad in [
                "use crate::plan",
                "use vcan_sim",
                "vcan_sim::",
                "crate::plan::",
            ] {
                assert!(!text.contains(bad), "{} has `{bad}`", p.display());
            }
        }
    }
    assert!(seen > 10);
}

/// The checks above can fail: a planted circle and a planted forbidden import are found.
#[test]
fn a_planted_circle_and_a_forbidden_import_are_found() {
    let mut g: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    let m = |s: &str| s.split("::").map(str::to_string).collect::<Module>();
    g.entry(m("output::summary"))
        .or_default()
        .insert(m("output::table"));
    g.entry(m("output::table"))
        .or_default()
        .insert(m("output::summary"));
    assert!(circle(&g).is_some());
    let r = references(&m("rt::cycle"), "use crate::plan::profile::{RunSpec, X};");
    assert!(r.contains(&m("plan::profile::RunSpec")), "{r:?}");
    let r = references(&m("output::table"), "use super::summary::{Baseline};");
    assert!(r.contains(&m("output::summary::Baseline")), "{r:?}");
}

/// One way to touch files: outside `bench_config::fsio` no library or binary source creates,
/// writes or reads a file by itself (tests, the `#[cfg(test)]` tails and build scripts are
/// left out; comments too).
#[test]
fn every_file_is_touched_through_the_file_module() {
    let forbidden = [
        "File::create",
        "File::open",
        "OpenOptions",
        "fs::write",
        "fs::read(",
        "fs::read_to_string",
        "fs::copy",
        "create_dir_all",
        "SVGBackend::new",
        "BitMapBackend::new",
    ];
    let mut found = Vec::new();
    for root in ["src", "drivers/src", "vcan-sim/src", "bench-config/src"] {
        let mut files: Vec<(PathBuf, String)> = sources(root)
            .into_iter()
            .map(|(p, _, t)| (Path::new(root).join(p), t))
            .collect();
        let main = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(root)
            .join("main.rs");
        if let Ok(t) = std::fs::read_to_string(&main) {
            files.push((Path::new(root).join("main.rs"), code_of(&t)));
        }
        for (path, code) in files {
            if path.ends_with("bench-config/src/fsio.rs") {
                continue;
            }
            for (n, line) in code.lines().enumerate() {
                for f in forbidden.iter().filter(|f| line.contains(*f)) {
                    found.push(format!("{}:{}: {f}", path.display(), n + 1));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "file access outside bench_config::fsio:\n{}",
        found.join("\n")
    );
}
