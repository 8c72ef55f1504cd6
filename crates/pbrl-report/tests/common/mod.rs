//! Synthetic cells for the report's tests: a complete cell whose PbRL agent's only evaluation
//! returned a chosen value, with one round in `outer.csv`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// An empty scratch directory for test file `test`'s case `name` (not created).
pub fn scratch(test: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-{test}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// What a synthetic cell is.
pub struct Cell<'a> {
    pub env: &'a str,
    /// A method on a methods axis (`cells/ENV/METHOD/eps-ε/seed-N`).
    pub method: Option<&'a str>,
    /// A control (`cells/ENV/REWARD/seed-N`), instead of the ε grid.
    pub reward: Option<&'a str>,
    pub epsilon: f64,
    pub seed: u64,
    pub ret: f64,
    /// The round's collected and labelled pairs.
    pub collected: usize,
    pub labelled: usize,
    /// `outer.csv`'s label_error column, where given.
    pub label_error: Option<f64>,
    pub wall_secs: f64,
    pub cpu_secs: Option<f64>,
}

impl Default for Cell<'_> {
    fn default() -> Self {
        Cell {
            env: "LunarLander-v3",
            method: None,
            reward: None,
            epsilon: 0.0,
            seed: 0,
            ret: 0.0,
            collected: 10,
            labelled: 10,
            label_error: None,
            wall_secs: 2.0,
            cpu_secs: None,
        }
    }
}

/// Writes `c` under `root`.
pub fn write_cell(root: &Path, c: &Cell) {
    let (env, seed, epsilon) = (c.env, c.seed, c.epsilon);
    let rel = match (c.reward, c.method) {
        (Some(r), _) => format!("cells/{env}/{r}/seed-{seed}"),
        (None, Some(m)) => format!("cells/{env}/{m}/eps-{epsilon}/seed-{seed}"),
        (None, None) => format!("cells/{env}/eps-{epsilon}/seed-{seed}"),
    };
    let d = root.join(rel);
    std::fs::create_dir_all(&d).unwrap();
    let mut config =
        format!("study = \"synthetic\"\nseed = {seed}\nepsilon = {epsilon}\nbaseline = false\n");
    if let Some(r) = c.reward {
        writeln!(config, "reward = \"{r}\"").unwrap();
    }
    writeln!(
        config,
        "[task]\nenv_id = \"{env}\"\nouter_iterations = 1\nppo_iterations = 1\npairs = 10"
    )
    .unwrap();
    if let Some(m) = c.method {
        writeln!(config, "[method]\nname = \"{m}\"").unwrap();
    }
    std::fs::write(d.join("config.toml"), config).unwrap();
    std::fs::write(
        d.join("ppo.csv"),
        format!("agent,steps,eval_mean\npbrl,100,{}\n", c.ret),
    )
    .unwrap();
    let (head, extra) = match c.label_error {
        None => ("", String::new()),
        Some(e) => (",label_error", format!(",{e}")),
    };
    std::fs::write(
        d.join("outer.csv"),
        format!(
            "outer,collected,pairs,ties,train_pairs,val_pairs,final_loss,final_train_accuracy,\
             best_val_accuracy,val_accuracy_true,paper_val_accuracy,paper_val_accuracy_true,\
             effective_flip_rate,pearson,spearman{head}\n\
             0,{},{},0,8,2,0.5,0.8,0.75,0.7,0.74,0.69,{epsilon},0.5,0.5{extra}\n",
            c.collected, c.labelled
        ),
    )
    .unwrap();
    let t = r#"{"pair_collection":0,"reward_training":0,"rollout":1,"update":1,"evaluation":0}"#;
    let cpu = c
        .cpu_secs
        .map_or(String::new(), |s| format!(r#""cpu_secs":{s},"#));
    std::fs::write(
        d.join("meta.json"),
        format!(
            r#"{{"pbrl_version":"0","commit":"c","machine":"m","backend":"flex","device":"cpu","threads":1,"wall_secs":{},{cpu}"pbrl":{t},"baseline":null,"outer":[]}}"#,
            c.wall_secs
        ),
    )
    .unwrap();
    std::fs::write(d.join("DONE"), "complete\n").unwrap();
}
