//! The seam invariant (docs/ARCHITECTURE.md, `pbrl-nn`): no crate but pbrl-nn asks which
//! backend its networks run on. The learners build their networks through `pbrl_nn::nets` and
//! ask them for forward, backward, an optimiser step and inference; where two implementations
//! must exist, they sit behind that seam. This test reads the sources (`src/` and `benches/`)
//! of every other crate, `xtask` and the workspace's test helpers, and fails on a backend
//! check.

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
