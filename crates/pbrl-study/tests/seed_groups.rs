//! Quirk §6.6 (seed groups) and the random streams, through the `pbrl` binary on tiny studies:
//! an interrupted seed group resumes with byte-identical results; the carried observation
//! statistics reach the later cells; common random numbers make the ε cells of an all-ties
//! Acrobot seed identical; a lone later cell is refused; a results directory keeps one backend.

use pbrl_study::config::{load_study, to_toml};
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::tiny_task;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

/// A scratch directory with `task.toml` (a tiny `id`) and `study.toml` (`extra` appended).
fn setup(name: &str, id: &str, epsilons: &str, extra: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-groups-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("task.toml"), to_toml(&tiny_task(id)).unwrap()).unwrap();
    std::fs::write(
        d.join("study.toml"),
        format!(
            "name = \"g\"\nprotocol = \"paper\"\ntasks = [\"task.toml\"]\nepsilons = {epsilons}\n\
             seeds = [0]\n{extra}"
        ),
    )
    .unwrap();
    d
}

fn sweep(d: &Path, out: &str) -> std::process::Output {
    Command::new(PBRL)
        .arg("sweep")
        .arg(d.join("study.toml"))
        .arg("--out")
        .arg(d.join(out))
        .args(["--jobs", "1"])
        .output()
        .unwrap()
}

fn sweep_ok(d: &Path, out: &str) -> String {
    let o = sweep(d, out);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "sweep failed:\n{err}");
    err
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn cell(root: &Path, id: &str, eps: &str) -> PathBuf {
    root.join("cells")
        .join(id)
        .join(format!("eps-{eps}"))
        .join("seed-0")
}

const RESULTS: [&str; 3] = ["ppo.csv", "outer.csv", "carry.json"];

#[test]
fn an_interrupted_seed_group_resumes_with_byte_identical_results() {
    let id = "InvertedPendulum-v4";
    let d = setup("resume", id, "[0.0, 0.05, 0.2]", "");
    let study = load_study(&d.join("study.toml")).unwrap();
    assert_eq!(
        study.units(),
        vec![vec![0, 1, 2]],
        "one seed group, in ε order"
    );
    sweep_ok(&d, "whole");
    // Interrupted after the ε = 0 cell (the later ones never started), and inside the
    // ε = 0.2 cell (its directory holds a config and a partial file, no DONE).
    for (out, cut) in [("cut1", "0.05"), ("cut2", "0.2")] {
        sweep_ok(&d, out);
        let root = d.join(out);
        let later: &[&str] = if cut == "0.05" {
            &["0.05", "0.2"]
        } else {
            &["0.2"]
        };
        for e in later {
            let c = cell(&root, id, e);
            std::fs::remove_file(c.join("DONE")).unwrap();
            std::fs::write(c.join("ppo.csv"), "partial").unwrap();
        }
        let log = sweep_ok(&d, out);
        assert!(
            log.contains(&format!("{} already complete", 3 - later.len())),
            "{log}"
        );
        for e in ["0", "0.05", "0.2"] {
            for f in RESULTS {
                assert_eq!(
                    read(&cell(&root, id, e).join(f)),
                    read(&cell(&d.join("whole"), id, e).join(f)),
                    "{out}: ε = {e}, {f}"
                );
            }
        }
    }
    // The carried statistics grow along the group: each cell adds its agents' steps.
    let count = |e: &str| -> f64 {
        let v: serde_json::Value =
            serde_json::from_slice(&read(&cell(&d.join("whole"), id, e).join("carry.json")))
                .unwrap();
        v["observation_rms"][0]["count"].as_f64().unwrap()
    };
    assert!(count("0") > 256.0 && count("0.05") > count("0") && count("0.2") > count("0.05"));
    // Without §6.6 the later cells start from fresh statistics, and their results differ.
    let fresh = setup(
        "fresh",
        id,
        "[0.0, 0.05, 0.2]",
        "[quirks]\nshared_training_env = false\n",
    );
    sweep_ok(&fresh, "whole");
    for e in ["0", "0.05", "0.2"] {
        assert_ne!(
            read(&cell(&d.join("whole"), id, e).join("ppo.csv")),
            read(&cell(&fresh.join("whole"), id, e).join("ppo.csv")),
            "ε = {e}: the shared training env changed nothing"
        );
        assert!(
            !cell(&fresh.join("whole"), id, e)
                .join("carry.json")
                .exists()
        );
    }
}

/// The PbRL agent's rows of `ppo.csv` (the baseline's are only in the ε = 0 cell).
fn pbrl_rows(p: &Path) -> Vec<String> {
    String::from_utf8(read(p))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("baseline,"))
        .map(str::to_string)
        .collect()
}

#[test]
fn common_random_numbers_make_the_eps_cells_of_an_all_ties_acrobot_seed_identical() {
    let id = "Acrobot-v1";
    let grid = "[0.0, 0.05, 0.2, 0.5]";
    let crn = setup("crn", id, grid, "common_random_numbers = true\n");
    let own = setup("own", id, grid, "");
    sweep_ok(&crn, "r");
    sweep_ok(&own, "r");
    let cells: Vec<PathBuf> = ["0", "0.05", "0.2", "0.5"]
        .iter()
        .map(|e| cell(&crn.join("r"), id, e))
        .collect();
    // The precondition: every pair of every outer iteration is a tie, so ε flips nothing.
    for c in &cells {
        let outer = String::from_utf8(read(&c.join("outer.csv"))).unwrap();
        for row in outer.lines().skip(1) {
            // outer, collected, pairs, ties, …
            let f: Vec<&str> = row.split(',').collect();
            assert!(
                f[1] == f[2] && f[2] == f[3] && f[1] != "0",
                "{}: every collected pair labelled and tied expected, row {row}",
                c.display()
            );
        }
    }
    for c in &cells[1..] {
        assert_eq!(
            read(&c.join("outer.csv")),
            read(&cells[0].join("outer.csv"))
        );
        assert_eq!(
            pbrl_rows(&c.join("ppo.csv")),
            pbrl_rows(&cells[0].join("ppo.csv")),
            "{}",
            c.display()
        );
    }
    // With streams of their own the ε cells differ: seed noise, not corruption.
    let a = pbrl_rows(&cell(&own.join("r"), id, "0").join("ppo.csv"));
    let b = pbrl_rows(&cell(&own.join("r"), id, "0.05").join("ppo.csv"));
    assert_ne!(a, b);
}

#[test]
fn pbrl_run_refuses_a_lone_later_cell_of_a_seed_group() {
    let d = setup("run", "CartPole-v1", "[0.0]", "");
    let run = |protocol: &str, eps: &str| {
        Command::new(PBRL)
            .arg("run")
            .arg("--task")
            .arg(d.join("task.toml"))
            .args(["--epsilon", eps, "--protocol", protocol, "--out"])
            .arg(d.join("run"))
            .output()
            .unwrap()
    };
    let o = run("paper", "0.2");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("§6.6") && err.contains("pbrl sweep") && err.contains("--protocol clean"),
        "{err}"
    );
    assert!(run("clean", "0.2").status.success());
    assert!(run("paper", "0").status.success());
}

#[test]
fn a_results_directory_refuses_cells_of_another_backend() {
    let d = setup("backend", "CartPole-v1", "[0.0]", "");
    sweep_ok(&d, "r");
    let meta = cell(&d.join("r"), "CartPole-v1", "0").join("meta.json");
    let text = String::from_utf8(read(&meta)).unwrap();
    assert!(text.contains("\"backend\": \"flex\""), "{text}");
    std::fs::write(
        &meta,
        text.replace("\"backend\": \"flex\"", "\"backend\": \"wgpu\""),
    )
    .unwrap();
    let o = sweep(&d, "r");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("wgpu") && err.contains("flex") && err.contains("seed-0"),
        "{err}"
    );
}
