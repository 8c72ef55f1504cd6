//! The published learning benchmarks (`docs/benchmarks/ppo/`, `docs/benchmarks/sac/`) are what
//! their recorded curves make, the way `docs/results/` is held to its cells (`published.rs`):
//! - each `summary.csv` score is recomputed from its seed's file where the file holds what it
//!   was read from: SAC's final evaluation (the curve's last row, at the task's budget) and
//!   PPO's mean of the final 10 % of training episodes (CleanRL's reading). PPO's
//!   deterministic evaluations (RL Zoo's reading) are not in the files, so those scores are not
//!   recomputed;
//! - `learning_curves.svg` is what `pbrl plot-learning` draws from a copy of the files, byte for
//!   byte (the PNG is rasterised with the machine's font, so only the SVG is compared);
//! - docs/benchmarks.md's two tables print each task's per-seed scores, their mean, its
//!   threshold and the verdict as `summary.csv` has them, and say PASS or FAIL only of tasks
//!   whose every seed is recorded there.

use pbrl_report::figures::plot_learning_curves;
use pbrl_tests::copy_tree;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[derive(Debug, serde::Deserialize)]
struct SummaryRow {
    task: String,
    seed: u64,
    score: f64,
    reading: String,
    threshold: f64,
}

/// `summary.csv` of a benchmark, per task its rows in seed order.
fn summary(dir: &Path) -> BTreeMap<String, Vec<SummaryRow>> {
    let path = dir.join("summary.csv");
    let mut out: BTreeMap<String, Vec<SummaryRow>> = BTreeMap::new();
    let mut reader =
        csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    for row in reader.deserialize() {
        let row: SummaryRow = row.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        out.entry(row.task.clone()).or_default().push(row);
    }
    for (task, rows) in &out {
        let seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
        assert_eq!(
            seeds,
            (0..rows.len() as u64).collect::<Vec<_>>(),
            "{}: {task}'s seeds",
            path.display()
        );
    }
    out
}

/// A seed's curve file: its header and its rows as (x, y).
fn curve(dir: &Path, task: &str, seed: u64) -> (String, Vec<(f64, f64)>) {
    let path = dir.join(format!("{task}-seed{seed}.csv"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().to_string();
    let rows = lines
        .map(|l| {
            let (x, y) = l
                .split_once(',')
                .unwrap_or_else(|| panic!("{}: {l:?}", path.display()));
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect();
    (header, rows)
}

/// The table rows of the section of docs/benchmarks.md that starts at `heading`, by task.
fn table_rows(heading: &str) -> BTreeMap<String, String> {
    let path = root().join("docs/benchmarks.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text
        .find(heading)
        .unwrap_or_else(|| panic!("docs/benchmarks.md has no {heading:?}"));
    let section = &text[start..];
    let end = section[heading.len()..]
        .find("\n## ")
        .map_or(section.len(), |k| k + heading.len());
    section[..end]
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| task") && !l.starts_with("|---"))
        .map(|l| {
            let task = l[2..].split(" |").next().unwrap().to_string();
            (task, l.to_string())
        })
        .collect()
}

/// A number as the tables print it: one decimal, a true minus sign.
fn printed(x: f64) -> String {
    format!("{x:.1}").replace('-', "−")
}

/// The section's table against the benchmark's `summary` (of `dir`); the tasks recorded.
fn check_tables(dir: &Path, heading: &str, summary: &BTreeMap<String, Vec<SummaryRow>>) -> usize {
    let rows = table_rows(heading);
    assert!(!rows.is_empty(), "{heading:?}: no table rows");
    for (task, seeds) in summary {
        let row = rows
            .get(task)
            .unwrap_or_else(|| panic!("{heading:?}: no row for {task}, which summary.csv has"));
        let scores: Vec<String> = seeds.iter().map(|s| printed(s.score)).collect();
        let mean = seeds.iter().map(|s| s.score).sum::<f64>() / seeds.len() as f64;
        let cells = format!("| {} | **{}** |", scores.join(" | "), printed(mean));
        assert!(
            row.contains(&cells),
            "{task}: the row\n{row}\nshould hold {cells}"
        );
        let threshold = format!("| {} |", seeds[0].threshold).replace('-', "−");
        assert!(
            row.contains(&threshold),
            "{task}: the row\n{row}\nshould hold {threshold}"
        );
        let verdict = if mean >= seeds[0].threshold {
            "| PASS |"
        } else {
            "| FAIL |"
        };
        assert!(
            row.contains(verdict),
            "{task}: the row\n{row}\nshould say {verdict}"
        );
    }
    for (task, row) in &rows {
        if row.contains("| PASS |") || row.contains("| FAIL |") {
            assert!(
                summary.contains_key(task),
                "{heading:?}: {task} has a verdict but no rows in {}",
                dir.join("summary.csv").display()
            );
        }
    }
    summary.len()
}

fn check_figure(dir: &Path, tag: &str) {
    let scratch =
        std::env::temp_dir().join(format!("pbrl-published-bench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    copy_tree(dir, &scratch);
    for figure in ["learning_curves.svg", "learning_curves.png"] {
        std::fs::remove_file(scratch.join(figure)).unwrap();
    }
    plot_learning_curves(&scratch).unwrap();
    let made = std::fs::read_to_string(scratch.join("learning_curves.svg")).unwrap();
    let committed = std::fs::read_to_string(dir.join("learning_curves.svg")).unwrap();
    assert!(
        made == committed,
        "{}: learning_curves.svg is not what `pbrl plot-learning` draws from its files",
        dir.display()
    );
    let _ = std::fs::remove_dir_all(&scratch);
}

#[test]
fn the_sac_benchmark_scores_table_and_figure_are_its_curves() {
    let dir = root().join("docs/benchmarks/sac");
    let summary = summary(&dir);
    for (task, seeds) in &summary {
        let budgets: Vec<f64> = seeds
            .iter()
            .map(|s| {
                let (header, rows) = curve(&dir, task, s.seed);
                assert_eq!(header, "step,eval_mean", "{task} seed {}", s.seed);
                let &(step, last) = rows.last().unwrap();
                assert_eq!(
                    s.score, last,
                    "{task} seed {}: the final evaluation",
                    s.seed
                );
                assert!(s.reading.starts_with("final evaluation"), "{}", s.reading);
                step
            })
            .collect();
        assert!(
            budgets.iter().all(|&b| b == budgets[0]),
            "{task}: seeds recorded at different budgets {budgets:?}"
        );
    }
    let tasks = check_tables(&dir, "### SAC learning benchmark", &summary);
    assert!(tasks >= 4, "{tasks} SAC tasks recorded");
    check_figure(&dir, "sac");
}

#[test]
fn the_ppo_benchmark_scores_table_and_figure_are_its_curves() {
    let dir = root().join("docs/benchmarks/ppo");
    let summary = summary(&dir);
    let mut recomputed = 0;
    for (task, seeds) in &summary {
        for s in seeds {
            let (header, rows) = curve(&dir, task, s.seed);
            assert_eq!(
                header, "global_step,episode_return",
                "{task} seed {}",
                s.seed
            );
            if s.reading == "final 10 % of training episodes" {
                // `pbrl_ppo::published::Setting::score`: the last max(n / 10, 1) episodes.
                let tail = &rows[rows.len() - (rows.len() / 10).max(1)..];
                let mean = tail.iter().map(|r| r.1).sum::<f64>() / tail.len() as f64;
                assert_eq!(s.score, mean, "{task} seed {}: the final 10 %", s.seed);
                recomputed += 1;
            } else {
                assert!(
                    s.reading.starts_with("deterministic evaluation"),
                    "{}",
                    s.reading
                );
            }
        }
    }
    assert_eq!(
        recomputed, 12,
        "the paper's four tasks × 3 seeds read from their episodes"
    );
    let tasks = check_tables(&dir, "### Learning benchmark (published settings", &summary);
    assert_eq!(tasks, 9, "PPO tasks recorded");
    check_figure(&dir, "ppo");
}
