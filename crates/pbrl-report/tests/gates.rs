//! The gates of a report and "The paper's question": on synthetic cells whose final returns
//! are chosen, a task whose ε = 0 agents beat the constant control gets its corruption verdict,
//! one whose do not has it withheld, and the action-type pair's slope difference is tested and
//! answered as the gates allow.

use pbrl_report::report;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Writes one complete cell whose PbRL agent's only evaluation returned `ret`.
fn cell(root: &Path, env: &str, reward: Option<&str>, epsilon: f64, seed: u64, ret: f64) {
    let rel = match reward {
        Some(r) => format!("cells/{env}/{r}/seed-{seed}"),
        None => format!("cells/{env}/eps-{epsilon}/seed-{seed}"),
    };
    let d = root.join(rel);
    std::fs::create_dir_all(&d).unwrap();
    let mut config =
        format!("study = \"gates\"\nseed = {seed}\nepsilon = {epsilon}\nbaseline = false\n");
    if let Some(r) = reward {
        writeln!(config, "reward = \"{r}\"").unwrap();
    }
    config.push_str(&format!(
        "[task]\nenv_id = \"{env}\"\nouter_iterations = 1\nppo_iterations = 1\npairs = 10\n"
    ));
    std::fs::write(d.join("config.toml"), config).unwrap();
    std::fs::write(
        d.join("ppo.csv"),
        format!("agent,steps,eval_mean\npbrl,100,{ret}\n"),
    )
    .unwrap();
    std::fs::write(
        d.join("outer.csv"),
        "outer,collected,pairs,ties,train_pairs,val_pairs,final_loss,final_train_accuracy,\
         best_val_accuracy,val_accuracy_true,paper_val_accuracy,paper_val_accuracy_true,\
         effective_flip_rate,pearson,spearman\n0,10,10,0,8,2,0.5,0.8,0.75,0.7,0.74,0.69,0.1,0.5,0.5\n",
    )
    .unwrap();
    let t = r#"{"pair_collection":0,"reward_training":0,"rollout":1,"update":1,"evaluation":0}"#;
    std::fs::write(
        d.join("meta.json"),
        format!(
            r#"{{"pbrl_version":"0","commit":"c","machine":"m","backend":"flex","device":"cpu","threads":1,"wall_secs":2,"pbrl":{t},"baseline":null,"outer":[]}}"#
        ),
    )
    .unwrap();
    std::fs::write(d.join("DONE"), "complete\n").unwrap();
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-gates-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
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
