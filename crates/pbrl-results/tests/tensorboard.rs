//! The event files `pbrl tensorboard` writes, read back by TensorBoard's own reader
//! (`assets/tensorboard/read_events.py` in the virtual environment `cargo xtask test` makes
//! from `assets/tensorboard/requirements.txt`): the tags, steps and values are the CSVs' of a
//! published PPO cell and a published SAC cell (gzipped CSVs), the hyper-parameters are a text
//! entry, and a file cut mid-record still reads up to its last whole record.
//!
//! The reader's Python is `PBRL_TENSORBOARD_PYTHON`, else `target/tensorboard-venv/bin/python`;
//! without one the test says it did not run, and fails where `PBRL_REQUIRE_TENSORBOARD=1`
//! (`cargo xtask test` sets both).

use pbrl_results::tensorboard::{hyperparameters, write_cell_events};
use pbrl_tests::copy_tree;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("PBRL_TENSORBOARD_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/tensorboard-venv/bin/python"));
    p.is_file().then_some(p)
}

/// What TensorBoard's reader finds under `logdir`: scalars by (run, tag) as (step, value),
/// and text entries by (run, tag).
#[derive(Default)]
struct Read {
    scalars: BTreeMap<(String, String), Vec<(i64, f64)>>,
    texts: BTreeMap<(String, String), String>,
}

fn read(python: &Path, logdir: &Path) -> Read {
    let o = Command::new(python)
        .arg(root().join("assets/tensorboard/read_events.py"))
        .arg(logdir)
        .output()
        .expect("run the reader");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut r = Read::default();
    for line in String::from_utf8(o.stdout).unwrap().lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let key = (
            v["run"].as_str().unwrap().to_string(),
            v["tag"].as_str().unwrap().to_string(),
        );
        if let Some(text) = v["text"].as_str() {
            r.texts.insert(key, text.to_string());
        } else {
            r.scalars
                .entry(key)
                .or_default()
                .push((v["step"].as_i64().unwrap(), v["value"].as_f64().unwrap()));
        }
    }
    r
}

/// The rows of a (possibly gzipped) CSV as maps from column to value.
fn rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let bytes = pbrl_results::read_maybe_gz(path).unwrap();
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            header
                .iter()
                .cloned()
                .zip(rec.unwrap().iter().map(String::from))
                .collect()
        })
        .collect()
}

/// The CSV's column `col` as TensorBoard's float32 scalars of `agent` at each row's step,
/// leaving out values that are not finite.
fn expected(rows: &[BTreeMap<String, String>], agent: &str, col: &str) -> Vec<(i64, f64)> {
    rows.iter()
        .filter(|r| r["agent"] == agent)
        .filter_map(|r| {
            let v: f64 = r[col].parse().unwrap();
            v.is_finite()
                .then(|| (r["steps"].parse().unwrap(), f64::from(v as f32)))
        })
        .collect()
}

fn scratch(name: &str, cell: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-tb-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    copy_tree(&root().join(cell), &d);
    d
}

#[test]
fn tensorboard_reads_the_csvs_tags_steps_and_values() {
    let required = std::env::var("PBRL_REQUIRE_TENSORBOARD").is_ok_and(|v| v == "1");
    let Some(python) = python() else {
        assert!(
            !required,
            "PBRL_REQUIRE_TENSORBOARD=1 but no Python with tensorboard (PBRL_TENSORBOARD_PYTHON, \
             target/tensorboard-venv)"
        );
        eprintln!("SKIPPED: no Python with tensorboard here; `cargo xtask test` installs one");
        return;
    };

    // A PPO cell of the paper study with a baseline (ε = 0), its CSVs gzipped.
    let ppo = scratch(
        "ppo",
        "docs/results/paper/cells/InvertedPendulum-v4/eps-0/seed-3",
    );
    let files = write_cell_events(&ppo, 1.8e9).unwrap();
    assert_eq!(files.len(), 2, "a run per agent: {files:?}");
    let got = read(&python, &ppo.join("tb"));
    let curves = rows(&ppo.join("ppo.csv"));
    let timing = rows(&ppo.join("timing.csv"));
    for agent in ["pbrl", "baseline"] {
        for (col, tag) in [
            ("eval_mean", "eval/episodic_return"),
            ("train_return_mean", "charts/episodic_return"),
            ("value_loss", "losses/value_loss"),
            ("policy_loss", "losses/policy_loss"),
            ("entropy", "losses/entropy"),
            ("clip_fraction", "losses/clipfrac"),
            ("learning_rate", "charts/learning_rate"),
        ] {
            let want = expected(&curves, agent, col);
            assert!(!want.is_empty(), "{agent} {col}");
            assert_eq!(
                got.scalars[&(agent.to_string(), tag.to_string())],
                want,
                "{agent} {tag}"
            );
        }
        // SPS is timing.csv's, row for row with ppo.csv.
        let sps: Vec<(i64, f64)> = curves
            .iter()
            .zip(&timing)
            .filter(|(c, _)| c["agent"] == agent)
            .map(|(c, t)| {
                assert_eq!(c["agent"], t["agent"]);
                let v: f64 = t["sps"].parse().unwrap();
                (c["steps"].parse().unwrap(), f64::from(v as f32))
            })
            .collect();
        assert_eq!(got.scalars[&(agent.to_string(), "charts/SPS".into())], sps);
        assert_eq!(
            got.texts[&(agent.to_string(), "hyperparameters/text_summary".into())],
            hyperparameters(&ppo).unwrap()
        );
    }
    // The reward model's, once per outer iteration, at the PbRL agent's steps when it was
    // trained (before that outer iteration's PPO: 0 for the first); the baseline has none.
    let outer = rows(&ppo.join("outer.csv"));
    let acc = &got.scalars[&("pbrl".to_string(), "reward_model/val_accuracy".into())];
    assert_eq!(acc.len(), outer.len());
    for (o, (step, v)) in outer.iter().zip(acc) {
        let d: usize = o["outer"].parse().unwrap();
        let last = curves
            .iter()
            .filter(|c| c["agent"] == "pbrl" && c["outer"].parse::<usize>().unwrap() < d)
            .map(|c| c["steps"].parse::<i64>().unwrap())
            .max()
            .unwrap_or(0);
        assert_eq!(*step, last);
        let want: f64 = o["best_val_accuracy"].parse().unwrap();
        assert_eq!(*v, f64::from(want as f32));
    }
    assert!(
        !got.scalars
            .contains_key(&("baseline".into(), "reward_model/val_accuracy".into()))
    );

    // A SAC cell of appendix E: SAC's tags, the critics' mean loss as CleanRL logs it.
    let sac = scratch(
        "sac",
        "docs/results/appendix-e/cells/HalfCheetah-v4/eps-0/seed-0",
    );
    write_cell_events(&sac, 1.8e9).unwrap();
    let got = read(&python, &sac.join("tb"));
    let curves = rows(&sac.join("sac.csv"));
    for (col, tag) in [
        ("qf1_loss", "losses/qf1_loss"),
        ("qf1_value", "losses/qf1_values"),
        ("actor_loss", "losses/actor_loss"),
        ("alpha", "losses/alpha"),
        ("eval_mean", "eval/episodic_return"),
    ] {
        let want = expected(&curves, "pbrl", col);
        assert!(!want.is_empty(), "{col}");
        assert_eq!(
            got.scalars[&("pbrl".to_string(), tag.to_string())],
            want,
            "{tag}"
        );
    }
    let qf: Vec<(i64, f64)> = curves
        .iter()
        .filter(|r| r["agent"] == "pbrl")
        .filter_map(|r| {
            let (a, b): (f64, f64) = (
                r["qf1_loss"].parse().unwrap(),
                r["qf2_loss"].parse().unwrap(),
            );
            let v = (a + b) / 2.0;
            v.is_finite()
                .then(|| (r["steps"].parse().unwrap(), f64::from(v as f32)))
        })
        .collect();
    assert_eq!(
        got.scalars[&("pbrl".to_string(), "losses/qf_loss".into())],
        qf
    );

    // Cut mid-record (a killed cell): the reader keeps every whole record before the cut.
    let file = &files[1];
    let bytes = std::fs::read(file).unwrap();
    // The scalars the reader finds in that file's run.
    let count = || -> usize {
        read(&python, &ppo.join("tb"))
            .scalars
            .iter()
            .filter(|((run, _), _)| file.parent().unwrap().ends_with(run))
            .map(|(_, v)| v.len())
            .sum()
    };
    let whole = count();
    std::fs::write(file, &bytes[..bytes.len() - 7]).unwrap();
    let cut = count();
    assert_eq!(cut, whole - 1, "a torn last record loses that record only");
    let _ = std::fs::remove_dir_all(&ppo);
    let _ = std::fs::remove_dir_all(&sac);
}
