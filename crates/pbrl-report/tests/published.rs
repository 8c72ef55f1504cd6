//! The published results (`docs/results/<study>/`) are what `pbrl report` and `pbrl plot`
//! make of their committed cells: each directory's tables and SVG figures, regenerated from a
//! copy of its cells (those its `published.txt` lists, where it has one), are byte-identical to
//! the committed ones; and each comparison of published studies (`docs/results/compare/
//! A-vs-B.md`, what `pbrl compare A=docs/results/A B=docs/results/B --out docs/results/compare
//! --name A-vs-B` writes) is what `pbrl compare` makes of those copies. (The PNGs are
//! rasterised with the machine's system font, so only their presence is checked.)

use pbrl_report::{figures, report};
use pbrl_tests::copy_tree;
use std::path::{Path, PathBuf};

fn published() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap_or_else(|e| panic!("{}: {e}", root.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("results.md").is_file())
        .collect();
    dirs.sort();
    dirs
}

/// A scratch copy of the cells `dir`'s tables were made of: those its `published.txt` lists
/// (a sweep still running into the directory adds others), else every cell there; with its
/// `sweeps.tsv`, which the report's provenance line reads.
fn published_copy(dir: &Path, tag: &str) -> PathBuf {
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let scratch = std::env::temp_dir().join(format!(
        "pbrl-published-{}-{tag}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&scratch);
    match std::fs::read_to_string(dir.join("published.txt")) {
        Ok(list) => {
            for rel in list.lines().filter(|l| !l.is_empty()) {
                assert!(
                    dir.join(rel).join("DONE").is_file(),
                    "{name}: {rel} is listed as published but is not a complete cell"
                );
                copy_tree(&dir.join(rel), &scratch.join(rel));
            }
        }
        Err(_) => copy_tree(&dir.join("cells"), &scratch.join("cells")),
    }
    if dir.join("sweeps.tsv").is_file() {
        std::fs::copy(dir.join("sweeps.tsv"), scratch.join("sweeps.tsv")).unwrap();
    }
    scratch
}

/// Asserts that every SVG `made` holds equals its committed namesake in `committed` (and that
/// every other file made is committed), in folders too (a methods study draws a folder of
/// figures per method); returns how many SVGs it compared. `what` names the figures in a
/// failure.
fn same_figures(made: &Path, committed: &Path, names: &[String], what: &str) -> usize {
    let mut svgs = 0;
    for file in names {
        let p = made.join(file);
        let c = committed.join(file);
        if p.is_dir() {
            svgs += same_figures(&p, &c, &file_names(&p), &format!("{what}/{file}"));
        } else if file.ends_with(".svg") {
            svgs += 1;
            assert!(
                std::fs::read(&p).unwrap() == std::fs::read(&c).unwrap_or_default(),
                "{what}/{file} is not what pbrl makes of the cells"
            );
        } else {
            assert!(c.is_file(), "{what}/{file} is not committed");
        }
    }
    svgs
}

fn file_names(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect()
}

#[test]
fn published_tables_and_figures_regenerate_byte_for_byte() {
    let dirs = published();
    assert!(!dirs.is_empty(), "docs/results holds no published study");
    for dir in dirs {
        let name = dir.file_name().unwrap().to_string_lossy().to_string();
        let scratch = published_copy(&dir, "study");
        report::write_report(&scratch).unwrap();
        figures::plot_all(&scratch).unwrap();
        for f in ["results.md", "results.csv"] {
            assert!(
                std::fs::read(scratch.join(f)).unwrap() == std::fs::read(dir.join(f)).unwrap(),
                "{name}/{f} is not what `pbrl report` makes of its cells"
            );
        }
        let figs = scratch.join("figures");
        let svgs = same_figures(&figs, &dir.join("figures"), &file_names(&figs), &name);
        assert!(svgs > 0, "{name}: no figure");
        let _ = std::fs::remove_dir_all(&scratch);
    }
}

#[test]
fn published_comparisons_regenerate_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results");
    let compare = root.join("compare");
    let Ok(entries) = std::fs::read_dir(&compare) else {
        return; // nothing compared yet
    };
    let mut tables: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    tables.sort();
    for table in tables {
        let stem = table.file_stem().unwrap().to_string_lossy().to_string();
        let studies: Vec<(String, PathBuf)> = stem
            .split("-vs-")
            .map(|s| {
                let dir = root.join(s);
                assert!(
                    dir.join("results.md").is_file(),
                    "compare/{stem}.md names {s}, which is not a published study"
                );
                (s.to_string(), published_copy(&dir, &stem))
            })
            .collect();
        assert!(studies.len() >= 2, "compare/{stem}.md: expected A-vs-B");
        let out = std::env::temp_dir().join(format!(
            "pbrl-published-{}-compare-{stem}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&out);
        let mut made = vec![report::write_comparison(&studies, &out, &stem).unwrap()];
        made.extend(figures::plot_comparison(&studies, &out, &stem).unwrap());
        assert!(
            std::fs::read(&made[0]).unwrap() == std::fs::read(&table).unwrap(),
            "compare/{stem}.md is not what `pbrl compare` makes of the published cells"
        );
        let names: Vec<String> = made[1..]
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
            .collect();
        let svgs = same_figures(&out, &compare, &names, "compare");
        assert!(svgs > 0, "compare/{stem}: no figure");
        let _ = std::fs::remove_dir_all(&out);
        for (_, d) in studies {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}

/// The label-budget curve (`docs/results/label-budget/`: a results directory per budget,
/// `budget-N/`, and the curve drawn from them): `label-budget.md` and its SVG are what `pbrl
/// label-budget` makes of the committed cells.
#[test]
fn the_published_label_budget_curve_regenerates_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/results/label-budget");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap_or_else(|e| panic!("{}: {e}", root.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("cells").is_dir())
        .collect();
    dirs.sort();
    assert!(
        dirs.len() >= 2,
        "{}: fewer than two budgets",
        root.display()
    );
    let copies: Vec<PathBuf> = dirs.iter().map(|d| published_copy(d, "budget")).collect();
    let out = std::env::temp_dir().join(format!("pbrl-published-{}-budget", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let points = report::read_budget_points(&copies).unwrap();
    assert_eq!(points.len(), dirs.len());
    let figs = figures::plot_label_budget(&points, &out).unwrap();
    let table = report::write_label_budget(&points, &out).unwrap();
    assert!(
        std::fs::read(&table).unwrap() == std::fs::read(root.join("label-budget.md")).unwrap(),
        "label-budget.md is not what `pbrl label-budget` makes of the published cells"
    );
    let names: Vec<String> = figs
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().to_string())
        .collect();
    assert!(same_figures(&out, &root, &names, "label-budget") > 0);
    // A coverage the table states ("96.1 % at n = 12") is at a number of seeds some series of
    // some budget has: the budgets' seeds are never pooled into one series.
    let sizes: Vec<usize> = points
        .iter()
        .flat_map(|(_, rs)| {
            report::tasks(rs)
                .into_iter()
                .flat_map(|t| {
                    report::final_returns(rs, &t)
                        .into_iter()
                        .map(|(_, v)| v.len())
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let md = std::fs::read_to_string(&table).unwrap();
    for part in md.split(" at n = ").skip(1) {
        let n: usize = part
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|d| d.parse().ok())
            .expect("a number of seeds");
        assert!(
            sizes.contains(&n),
            "label-budget.md states a coverage at n = {n}, which no series has ({sizes:?})"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
    for c in copies {
        let _ = std::fs::remove_dir_all(c);
    }
}
