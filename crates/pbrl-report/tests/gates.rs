//! The gates of a report and "The paper's question": on synthetic cells whose final returns
//! are chosen, a task whose ε = 0 agents beat the constant control gets its corruption verdict,
//! one whose do not has it withheld, and the action-type pair's slope difference is tested and
//! answered as the gates allow.

use pbrl_report::report;
use std::path::{Path, PathBuf};

mod common;
use common::{Cell, write_cell};

/// Writes one complete cell whose PbRL agent's only evaluation returned `ret`.
fn cell(root: &Path, env: &str, reward: Option<&str>, epsilon: f64, seed: u64, ret: f64) {
    write_cell(
        root,
        &Cell {
            env,
            reward,
            epsilon,
            seed,
            ret,
            ..Cell::default()
        },
    );
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("gates", name)
}

/// A task's cells: per ε, 10 seeds at `at(ε) + seed`; the constant control at `constant + seed`.
fn task(root: &Path, env: &str, at: impl Fn(f64) -> f64, constant: f64) {
    for seed in 0..10 {
        for e in [0.0, 0.05, 0.2, 0.5] {
            cell(root, env, None, e, seed, at(e) + seed as f64);
        }
        cell(
            root,
            env,
            Some("constant"),
            0.0,
            seed,
            constant + seed as f64,
        );
    }
}

#[test]
fn verdicts_stand_only_where_clean_labels_beat_a_constant_reward() {
    let root = scratch("question");
    // The continuous task loses twice the discrete one's return per unit of ε.
    task(&root, "LunarLander-v3", |e| 200.0 - 200.0 * e, -100.0);
    task(
        &root,
        "LunarLanderContinuous-v3",
        |e| 200.0 - 400.0 * e,
        -100.0,
    );
    // ε = 0 level with the constant control: its steep slope's verdict is withheld.
    task(&root, "HalfCheetah-v4", |e| -500.0 - 1000.0 * e, -500.0);
    report::write_report(&root).unwrap();
    let md = std::fs::read_to_string(root.join("results.md")).unwrap();
    let line = |needle: &str| -> String {
        md.lines()
            .find(|l| l.contains(needle))
            .unwrap_or_else(|| panic!("no line with {needle:?} in\n{md}"))
            .to_string()
    };
    let hc = line("| HalfCheetah-v4 | slope against ε |");
    assert!(
        hc.contains("withheld: ε = 0 does not beat the constant control"),
        "{hc}"
    );
    assert!(!hc.contains("falls with ε"), "{hc}");
    let ll = line("| LunarLander-v3 | slope against ε |");
    assert!(ll.contains("falls with ε"), "{ll}");
    assert!(
        line("| HalfCheetah-v4 | 0.0 [").contains("does not test preferences"),
        "the gate table"
    );
    // The pair's question: −200 − (−400) = +200 per unit of ε.
    assert!(md.contains("## The paper's question"));
    let q = line("slope difference, discrete − continuous");
    assert!(q.contains("200.0 ["), "{q}");
    assert!(q.contains("continuous falls faster"), "{q}");
    assert!(md.contains("supports hypothesis 2"), "{md}");
    assert!(line("| HalfCheetah-v4 | continuous |").contains("withheld"));
    assert!(line("| LunarLander-v3 | discrete |").contains("stand"));
    // The sanity row: ε = 0.5 against the constant control, outside the family.
    assert!(line("| LunarLander-v3 | sanity: ε = 0.5").contains("outside the family"));

    // When the discrete task's clean labels no longer beat the constant, the pair cannot
    // answer.
    let root2 = scratch("ungated");
    task(&root2, "LunarLander-v3", |e| 200.0 - 200.0 * e, 200.0);
    task(
        &root2,
        "LunarLanderContinuous-v3",
        |e| 200.0 - 400.0 * e,
        -100.0,
    );
    report::write_report(&root2).unwrap();
    let md = std::fs::read_to_string(root2.join("results.md")).unwrap();
    assert!(md.contains("cannot answer it under this protocol"), "{md}");
    let q = md
        .lines()
        .find(|l| l.contains("slope difference"))
        .unwrap()
        .to_string();
    assert!(
        q.contains("withheld") && !q.contains("continuous falls faster"),
        "{q}"
    );
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_dir_all(&root2);
}
