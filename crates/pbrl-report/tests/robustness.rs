//! `pbrl robustness` on synthetic cells whose final returns are chosen: a method that keeps its
//! ε = 0 return is said to keep it, one that loses it to drop, one whose interval straddles
//! both to be undecided, one that never beats the constant control has its verdicts withheld,
//! a method run at one ε only is measured against `bt`'s ε = 0 cells, a teacher
//! directory's rows carry its measured label error, and a task a teacher directory leaves out
//! gets dashes.

use pbrl_report::robustness::write_robustness;
use std::path::{Path, PathBuf};

mod common;
use common::{Cell, write_cell};

/// Writes one complete cell whose PbRL agent's only evaluation returned `ret`; a B-Pref
/// teacher's (one with a label error) answered 8 of its 10 queries. Each cost an hour of CPU
/// and two of wall time.
fn cell(root: &Path, method: Option<&str>, epsilon: f64, seed: u64, ret: f64, label_error: f64) {
    let error = (!label_error.is_nan()).then_some(label_error);
    write_cell(
        root,
        &Cell {
            method,
            reward: method.is_none().then_some("constant"),
            epsilon,
            seed,
            ret,
            labelled: if error.is_some() { 8 } else { 10 },
            label_error: error,
            wall_secs: 7200.0,
            cpu_secs: Some(3600.0),
            ..Cell::default()
        },
    );
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("robustness", name)
}

fn row<'a>(md: &'a str, task_section: &str, start: &str) -> &'a str {
    md.split(task_section)
        .nth(1)
        .unwrap()
        .split("Shift from the method's ε = 0 return")
        .nth(1)
        .unwrap()
        .lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no row {start:?} in:\n{md}"))
}

#[test]
fn methods_keep_drop_or_are_withheld_per_error_kind() {
    let flips = scratch("flips");
    let noisy = scratch("noisy");
    for seed in 0..5u64 {
        let s = seed as f64;
        // (method, ε, return)
        for (m, e, r) in [
            ("bt", 0.0, 200.0 + s),
            ("bt", 0.2, 100.0 + s),
            ("bt", 0.4, 0.0 + s),
            ("rime", 0.0, 200.0 + s),
            ("rime", 0.2, 200.0 + s),
            ("rime", 0.4, 150.0 + 40.0 * s),
            ("weak", 0.0, -100.0 + s),
            ("weak", 0.2, -100.0 + s),
            ("weak", 0.4, -100.0 + s),
            ("rime_half", 0.2, 160.0 + s),
        ] {
            cell(&flips, Some(m), e, seed, r, f64::NAN);
        }
        cell(&flips, None, 0.0, seed, -100.0 + s, f64::NAN);
        cell(&noisy, Some("bt"), 0.0, seed, 120.0 + s, 0.15);
        cell(&noisy, Some("rime"), 0.0, seed, 201.0 + s, 0.25);
    }
    let out = scratch("out");
    let path = write_robustness(&[("flips".into(), flips), ("noisy".into(), noisy)], &out).unwrap();
    let md = std::fs::read_to_string(path).unwrap();
    // In the cells' order; `rime_half` is a variant of `rime`, in a family of its own.
    assert!(md.contains("Methods: bt, rime, rime_half, weak."), "{md}");
    let sec = "## LunarLander-v3";
    assert!(
        md.contains("| none (ε = 0) | 202.0 (seeds 200.0, 201.0, 202.0, 203.0, 204.0) | 202.0 (seeds 200.0, 201.0, 202.0, 203.0, 204.0) | — (measured against `bt`'s) |"),
        "{md}"
    );
    let r = row(&md, sec, "| flips ε = 0.2 |");
    let cells: Vec<&str> = r.split(" | ").collect();
    assert_eq!(cells[1], "0.200", "{r}");
    // The methods' family ran three here: intervals at 1 − 0.05/3 (5 seeds against 5: the
    // second smallest and largest differences).
    assert_eq!(cells[2], "-100.0 [-103.0, -97.0] **drops**", "bt: {r}");
    assert!(cells[3].ends_with("**keeps** (±20)"), "rime: {r}");
    // `rime_half` has no ε = 0 cells: measured against bt's, 40 below them; alone in its
    // family, at 95 %.
    assert_eq!(cells[4], "-40.0 [-43.0, -37.0] **drops**", "rime_half: {r}");
    assert_eq!(cells[5], "withheld |", "weak: {r}");
    let r = row(&md, sec, "| flips ε = 0.4 |");
    let cells: Vec<&str> = r.split(" | ").collect();
    assert!(cells[3].ends_with("not decided"), "rime, wide: {r}");
    assert_eq!(cells[4], "—", "rime_half does not run at 0.4: {r}");
    let r = row(&md, sec, "| noisy |");
    let cells: Vec<&str> = r.split(" | ").collect();
    assert_eq!(
        cells[1], "0.200; 20 % unlabelled",
        "the teacher's measured label error and skipped share: {r}"
    );
    assert!(
        cells[2].ends_with("**drops**") && cells[3].ends_with("**keeps** (±20)"),
        "{r}"
    );
    assert!(
        md.contains("`weak` ") && md.contains("(does not beat it)"),
        "{md}"
    );
    // Cost: every cell cost one CPU hour (its wall time, two, is not what is counted).
    assert!(md.contains("| bt | 20 | 1.000 |"), "{md}");
    assert!(md.contains("corrected over the 3 method(s)"), "{md}");
}

#[test]
fn directories_without_a_methods_axis_are_refused() {
    let plain = scratch("plain");
    cell(&plain, None, 0.0, 0, 1.0, f64::NAN);
    let e = write_robustness(&[("flips".into(), plain)], &scratch("o"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no methods axis"), "{e}");
    let e = write_robustness(&[("flips".into(), scratch("missing"))], &scratch("o2"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no cells/ directory"), "{e}");
}

/// A teacher directory that leaves a task out (the skip teacher cannot run on Pendulum, whose
/// reward is never positive) gives that task's row dashes, not a failure or a number; and a
/// teacher that answered no query says so (no measured error, every pair unlabelled).
#[test]
fn a_task_a_teacher_left_out_has_dashes_and_a_silent_teacher_is_all_unlabelled() {
    let flips = scratch("flips-two-tasks");
    let skip = scratch("skip-one-task");
    for seed in 0..5u64 {
        let s = seed as f64;
        for env in ["LunarLander-v3", "Pendulum-v1"] {
            for (m, e, r) in [("bt", 0.0, 200.0 + s), ("bt", 0.2, 150.0 + s)] {
                write_cell(
                    &flips,
                    &Cell {
                        env,
                        method: Some(m),
                        epsilon: e,
                        seed,
                        ret: r,
                        ..Cell::default()
                    },
                );
            }
            write_cell(
                &flips,
                &Cell {
                    env,
                    reward: Some("constant"),
                    seed,
                    ret: -100.0 + s,
                    ..Cell::default()
                },
            );
        }
        write_cell(
            &skip,
            &Cell {
                method: Some("bt"),
                seed,
                ret: 100.0 + s,
                labelled: 0,
                label_error: Some(f64::NAN),
                ..Cell::default()
            },
        );
    }
    let out = scratch("out-two-tasks");
    let path = write_robustness(&[("flips".into(), flips), ("skip".into(), skip)], &out).unwrap();
    let md = std::fs::read_to_string(path).unwrap();
    let r = row(&md, "## Pendulum-v1", "| skip |");
    assert_eq!(r, "| skip | — | — |", "{md}");
    let r = row(&md, "## LunarLander-v3", "| skip |");
    let cells: Vec<&str> = r.split(" | ").collect();
    assert_eq!(cells[1], "—; 100 % unlabelled", "{r}");
    assert_eq!(cells[2], "-100.0 [-103.0, -97.0] **drops** |", "{r}");
}
