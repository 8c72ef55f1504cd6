//! Helpers shared by the integration tests that run tiny studies through `pbrl`.

use pbrl_study::task::TaskConfig;

/// The paper's configuration of `id` at a budget of a second or so: 2 outer iterations of 2
/// PPO iterations of 64 steps, 8 pairs, a 16-16 reward model trained 2 epochs.
pub fn tiny_task(id: &str) -> TaskConfig {
    let mut t = TaskConfig::paper(id).unwrap();
    t.outer_iterations = 2;
    t.ppo_iterations = 2;
    t.pairs = 8;
    t.eval_episodes = 2;
    t.ppo.num_steps = 64;
    t.ppo.num_minibatches = 4;
    t.ppo.update_epochs = 2;
    t.reward_model.hidden = vec![16, 16];
    t.reward_train.epochs = 2;
    t
}

/// A fresh scratch directory `pbrl-PREFIX-PID-NAME` holding a tiny CartPole `task.toml` and a
/// `study.toml` of `study` (which names `task.toml`).
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn scratch_study(prefix: &str, name: &str, study: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-{prefix}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(
        d.join("task.toml"),
        pbrl_study::config::to_toml(&tiny_task("CartPole-v1")).unwrap(),
    )
    .unwrap();
    std::fs::write(d.join("study.toml"), study).unwrap();
    d
}

/// `pbrl sweep DIR/study.toml --out OUT ARGS…`, which must succeed (its stderr shown if not).
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn sweep_ok(dir: &std::path::Path, out: &std::path::Path, args: &[&str]) -> String {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_pbrl"))
        .arg("sweep")
        .arg(dir.join("study.toml"))
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // What it printed: the progress lines and the summary.
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The cells' directories of a loaded study, relative to its `cells/`, in its order.
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn cell_dirs(study: &pbrl_study::config::Study) -> Vec<String> {
    study
        .cells
        .iter()
        .map(|c| c.rel_dir().display().to_string())
        .collect()
}
