//! No complete cell is left out silently: a cell with `DONE` whose curves file is empty, holds
//! only its header, is a gzip of something else, or holds fewer evaluations than its
//! `config.toml` implies, or whose `outer.csv` lacks outer iterations, makes every reader
//! (`read_study`, behind `pbrl report`, `plot`, `compare`) fail with an error naming the file.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A published paper cell (CartPole, ε = 0, seed 0: the PbRL agent and the baseline) copied
/// into a scratch study `name`.
fn scratch(name: &str) -> (PathBuf, PathBuf) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../docs/results/paper/cells/CartPole-v1/eps-0/seed-0");
    let root = std::env::temp_dir().join(format!("pbrl-records-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cell = root.join("cells/CartPole-v1/eps-0/seed-0");
    std::fs::create_dir_all(&cell).unwrap();
    for e in std::fs::read_dir(&src).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, cell.join(p.file_name().unwrap())).unwrap();
    }
    (root, cell)
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    enc.write_all(bytes).unwrap();
    enc.finish().unwrap()
}

fn curves(cell: &Path) -> String {
    let bytes = pbrl_results::read_maybe_gz(&cell.join("ppo.csv")).unwrap();
    String::from_utf8(bytes).unwrap()
}

fn error(root: &Path) -> String {
    format!("{:#}", pbrl_results::read_study(root).unwrap_err())
}

#[test]
fn the_published_cell_reads() {
    let (root, _) = scratch("ok");
    let cells = pbrl_results::read_study(&root).unwrap();
    assert_eq!(cells.len(), 1);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_complete_cell_with_empty_or_short_records_is_an_error_naming_the_file() {
    let text = curves(&scratch("read").1);
    let header = text.lines().next().unwrap().to_string();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    let short = format!("{header}\n{}\n", rows[..rows.len() - 1].join("\n"));
    let cases: [(&str, Vec<u8>, &str); 4] = [
        ("empty", gzip(b""), "holds no evaluation"),
        (
            "header",
            gzip(format!("{header}\n").as_bytes()),
            "holds no evaluation",
        ),
        ("other", gzip(b"hello\nworld\n"), "malformed row"),
        (
            "short",
            gzip(short.as_bytes()),
            "evaluation(s); the cell's config.toml implies",
        ),
    ];
    for (name, gz, why) in cases {
        let (root, cell) = scratch(name);
        std::fs::write(cell.join("ppo.csv.gz"), gz).unwrap();
        let e = error(&root);
        assert!(e.contains("ppo.csv") && e.contains(why), "{name}: {e}");
        let _ = std::fs::remove_dir_all(&root);
    }
    // A missing column of the rows is an error too.
    let (root, cell) = scratch("column");
    let cut: String = text
        .lines()
        .map(|l| {
            l.split(',')
                .filter(|_| true)
                .skip(1)
                .collect::<Vec<_>>()
                .join(",")
                + "\n"
        })
        .collect();
    std::fs::write(cell.join("ppo.csv.gz"), gzip(cut.as_bytes())).unwrap();
    let e = error(&root);
    assert!(e.contains("ppo.csv"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
    // outer.csv without its last outer iteration.
    let (root, cell) = scratch("outer");
    let outer = std::fs::read_to_string(cell.join("outer.csv")).unwrap();
    let lines: Vec<&str> = outer.lines().collect();
    std::fs::write(
        cell.join("outer.csv"),
        lines[..lines.len() - 1].join("\n") + "\n",
    )
    .unwrap();
    let e = error(&root);
    assert!(
        e.contains("outer.csv") && e.contains("outer iterations"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
