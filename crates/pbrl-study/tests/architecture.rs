//! Invariants of docs/ARCHITECTURE.md checked on the sources themselves:
//!
//! - the seam (`pbrl-nn`): no crate but pbrl-nn asks which backend its networks run on. The
//!   learners build their networks through `pbrl_nn::nets` and ask them for forward, backward,
//!   an optimiser step and inference; where two implementations must exist, they sit behind
//!   that seam. The sources (`src/` and `benches/`) of every other crate, `xtask` and the
//!   workspace's test helpers are read for backend checks.
//! - no import circles between the files of a crate: within each crate's `src/`, the graph of
//!   `crate::…` references in code (comments and test modules left out) has no cycle.

use std::path::{Path, PathBuf};

/// What asking the backend looks like: pbrl-nn's device questions, Burn's dispatch enum, and
/// the host optimiser's escape hatch.
const CHECKS: &[&str] = &[
    "is_host(",
    "is_flex(",
    "kernels(",
    "Kernels::",
    "small_batch_device(",
    "DispatchDevice",
    "as_dispatch(",
    "host_mut(",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The backend checks in `source`: (line number, line).
fn checks_in(source: &str) -> Vec<(usize, String)> {
    source
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            let code = l.split("//").next().unwrap_or("");
            CHECKS.iter().any(|c| code.contains(c))
        })
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

#[test]
fn the_detector_sees_a_backend_check() {
    let src = "fn f(d: &Device) {\n    if pbrl_nn::backend::is_flex(d) { todo!() }\n}\n";
    assert_eq!(checks_in(src).len(), 1);
    assert!(checks_in("// is_host( in a comment is not code\n").is_empty());
}

#[test]
fn no_crate_but_pbrl_nn_asks_which_backend_it_is_on() {
    let root = root();
    let mut dirs = vec![root.join("xtask/src"), root.join("tests/src")];
    for e in std::fs::read_dir(root.join("crates")).unwrap() {
        let krate = e.unwrap().path();
        if krate.file_name().is_some_and(|n| n == "pbrl-nn") {
            continue;
        }
        dirs.push(krate.join("src"));
        dirs.push(krate.join("benches"));
    }
    let mut files = Vec::new();
    for d in &dirs {
        rust_files(d, &mut files);
    }
    assert!(files.len() > 40, "only {} source files found", files.len());
    let mut found = Vec::new();
    for f in &files {
        for (n, line) in checks_in(&std::fs::read_to_string(f).unwrap()) {
            found.push(format!(
                "{}:{n}: {line}",
                f.strip_prefix(&root).unwrap_or(f).display()
            ));
        }
    }
    assert!(
        found.is_empty(),
        "backend checks outside pbrl-nn (go through pbrl_nn::nets instead):\n{}",
        found.join("\n")
    );
}

/// A crate's modules (`a::b` for `src/a/b.rs` or `src/a/b/mod.rs`; `lib.rs` and `bin/` left
/// out), each with its source.
fn modules(src: &Path) -> Vec<(String, String)> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut out = Vec::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().to_string())
            .collect();
        if parts.first().is_some_and(|p| p == "bin") {
            continue;
        }
        if parts
            .last()
            .is_some_and(|p| p == "mod" || p == "lib" || p == "main")
        {
            parts.pop();
        }
        if parts.is_empty() {
            continue;
        }
        out.push((parts.join("::"), std::fs::read_to_string(&f).unwrap()));
    }
    out
}

/// The modules `source` (of module `me`) refers to by `crate::…` in code: comments and
/// everything from the first test module on are left out. A path names the longest module
/// it starts with.
fn references(me: &str, source: &str, known: &[String]) -> Vec<String> {
    let code = source
        .split("#[cfg(test)]")
        .next()
        .unwrap_or("")
        .split("#[cfg(all(test")
        .next()
        .unwrap_or("");
    let mut out = Vec::new();
    for line in code.lines() {
        let line = line.split("//").next().unwrap_or("");
        for (i, _) in line.match_indices("crate::") {
            let rest = &line[i + "crate::".len()..];
            let path: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            let parts: Vec<&str> = path.split("::").filter(|p| !p.is_empty()).collect();
            let target = (1..=parts.len())
                .rev()
                .map(|k| parts[..k].join("::"))
                .find(|m| known.contains(m));
            if let Some(t) = target
                && t != me
                && !me.starts_with(&format!("{t}::"))
                && !t.starts_with(&format!("{me}::"))
                && !out.contains(&t)
            {
                out.push(t);
            }
        }
    }
    out
}

/// A cycle of the graph, if there is one (as the modules along it).
fn find_cycle(graph: &[(String, Vec<String>)]) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &[(String, Vec<String>)],
        state: &mut std::collections::HashMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        path.push(n.to_string());
        let next = graph
            .iter()
            .find(|(m, _)| m == n)
            .map_or(&[][..], |(_, e)| e);
        for m in next {
            match state.get(m).copied().unwrap_or(0) {
                1 => {
                    let at = path.iter().position(|p| p == m).unwrap();
                    let mut cycle = path[at..].to_vec();
                    cycle.push(m.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(m, graph, state, path) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = std::collections::HashMap::new();
    for (m, _) in graph {
        if state.get(m).copied().unwrap_or(0) == 0
            && let Some(c) = visit(m, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn the_cycle_finder_finds_a_circle_of_imports() {
    let known = vec!["a".to_string(), "b".to_string(), "c".to_string()];
    let a = references("a", "use crate::b::X;\n// crate::c in a comment\n", &known);
    assert_eq!(a, ["b"]);
    let b = references(
        "b",
        "fn f() { crate::a::g() }\n#[cfg(test)]\nuse crate::c;\n",
        &known,
    );
    assert_eq!(b, ["a"]);
    let graph = vec![("a".to_string(), a), ("b".to_string(), b)];
    assert_eq!(find_cycle(&graph).unwrap(), ["a", "b", "a"]);
    let graph = vec![
        ("a".to_string(), vec!["b".to_string()]),
        ("b".to_string(), vec![]),
    ];
    assert!(find_cycle(&graph).is_none());
}

#[test]
fn no_crate_has_an_import_circle_between_its_files() {
    let mut found = Vec::new();
    let mut crates = 0;
    for e in std::fs::read_dir(root().join("crates")).unwrap() {
        let krate = e.unwrap().path();
        let mods = modules(&krate.join("src"));
        let names: Vec<String> = mods.iter().map(|(m, _)| m.clone()).collect();
        let graph: Vec<(String, Vec<String>)> = mods
            .iter()
            .map(|(m, s)| (m.clone(), references(m, s, &names)))
            .collect();
        crates += 1;
        if let Some(c) = find_cycle(&graph) {
            found.push(format!(
                "{}: {}",
                krate.file_name().unwrap().to_string_lossy(),
                c.join(" → ")
            ));
        }
    }
    assert!(crates >= 9, "only {crates} crates found");
    assert!(
        found.is_empty(),
        "import circles between files (move what both need below both):\n{}",
        found.join("\n")
    );
}
