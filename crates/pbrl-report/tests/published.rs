//! The published results (`docs/results/<study>/`) are what `pbrl report` and `pbrl plot`
//! make of their committed cells: each directory's tables and SVG figures, regenerated from a
//! copy of its cells (those its `published.txt` lists, where it has one), are byte-identical to
//! the committed ones. (The PNGs are rasterised with
//! the machine's system font, so only their presence is checked.)

use pbrl_report::{figures, report};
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

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_tree(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}

#[test]
fn published_tables_and_figures_regenerate_byte_for_byte() {
    let dirs = published();
    assert!(!dirs.is_empty(), "docs/results holds no published study");
    for dir in dirs {
        let name = dir.file_name().unwrap().to_string_lossy().to_string();
        let scratch =
            std::env::temp_dir().join(format!("pbrl-published-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&scratch);
        // The cells the tables were made of: those `published.txt` lists (a sweep still
        // running into the directory adds others), else every cell there.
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
        // The sweeps' wall times, which the report's provenance line reads.
        if dir.join("sweeps.tsv").is_file() {
            std::fs::copy(dir.join("sweeps.tsv"), scratch.join("sweeps.tsv")).unwrap();
        }
        report::write_report(&scratch).unwrap();
        figures::plot_all(&scratch).unwrap();
        for f in ["results.md", "results.csv"] {
            assert!(
                std::fs::read(scratch.join(f)).unwrap() == std::fs::read(dir.join(f)).unwrap(),
                "{name}/{f} is not what `pbrl report` makes of its cells"
            );
        }
        let mut svgs = 0;
        for e in std::fs::read_dir(scratch.join("figures")).unwrap() {
            let p = e.unwrap().path();
            let file = p.file_name().unwrap().to_string_lossy().to_string();
            let committed = dir.join("figures").join(&file);
            if file.ends_with(".svg") {
                svgs += 1;
                assert!(
                    std::fs::read(&p).unwrap() == std::fs::read(&committed).unwrap_or_default(),
                    "{name}/figures/{file} is not what `pbrl plot` makes of its cells"
                );
            } else {
                assert!(
                    committed.is_file(),
                    "{name}/figures/{file} is not committed"
                );
            }
        }
        assert!(svgs > 0, "{name}: no figure");
        let _ = std::fs::remove_dir_all(&scratch);
    }
}
