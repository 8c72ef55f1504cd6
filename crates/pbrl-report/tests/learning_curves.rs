//! `pbrl plot-learning DIR` on both benchmarks' files: PPO's training episodes and SAC's
//! evaluations, each with its threshold from `summary.csv`; files of the two kinds in one
//! directory, or of neither, are refused naming the file.

use pbrl_report::figures::plot_learning_curves;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-learning-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn summary(dir: &Path, task: &str, threshold: f64) {
    std::fs::write(
        dir.join("summary.csv"),
        format!(
            "task,seed,score,reading,threshold,source\n{task},0,1.0,\"final evaluation\",{threshold},\"a test\"\n"
        ),
    )
    .unwrap();
}

fn svg(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("learning_curves.svg")).unwrap()
}

#[test]
fn sac_evaluations_are_drawn_with_their_threshold() {
    let dir = scratch("sac");
    for (seed, shift) in [(0, 0.0), (1, 20.0), (2, -20.0)] {
        let rows: String = (1..=6)
            .map(|k| format!("{},{}\n", 5000 * k, -300.0 + 40.0 * k as f64 + shift))
            .collect();
        std::fs::write(
            dir.join(format!("LunarLanderContinuous-v3-seed{seed}.csv")),
            format!("step,eval_mean\n{rows}"),
        )
        .unwrap();
    }
    summary(&dir, "LunarLanderContinuous-v3", 195.0);
    let files = plot_learning_curves(&dir).unwrap();
    assert_eq!(files.len(), 2, "{files:?}");
    let s = svg(&dir);
    assert!(s.contains("SAC learning benchmark"), "the title");
    assert!(
        s.contains("SAC, published settings (3 seeds)"),
        "the legend"
    );
    assert!(s.contains("threshold 195"), "the threshold");
    assert!(s.contains("evaluation return"), "the axis");
}

#[test]
fn ppo_episodes_are_drawn_as_before() {
    let dir = scratch("ppo");
    let rows: String = (1..=50).map(|k| format!("{},{}\n", 100 * k, k)).collect();
    std::fs::write(
        dir.join("CartPole-v1-seed0.csv"),
        format!("global_step,episode_return\n{rows}"),
    )
    .unwrap();
    summary(&dir, "CartPole-v1", 475.0);
    plot_learning_curves(&dir).unwrap();
    let s = svg(&dir);
    assert!(s.contains("PPO learning benchmark") && s.contains("training episode return"));
    assert!(s.contains("threshold 475"));
}

#[test]
fn mixed_or_unknown_files_are_refused_naming_them() {
    let dir = scratch("mixed");
    std::fs::write(
        dir.join("CartPole-v1-seed0.csv"),
        "global_step,episode_return\n10,1\n",
    )
    .unwrap();
    std::fs::write(dir.join("Pendulum-v1-seed0.csv"), "step,eval_mean\n10,-1\n").unwrap();
    summary(&dir, "CartPole-v1", 475.0);
    let e = format!("{:#}", plot_learning_curves(&dir).unwrap_err());
    assert!(e.contains("two benchmarks"), "{e}");

    let dir = scratch("unknown");
    std::fs::write(dir.join("Pendulum-v1-seed0.csv"), "step,return\n10,-1\n").unwrap();
    summary(&dir, "Pendulum-v1", -246.0);
    let e = format!("{:#}", plot_learning_curves(&dir).unwrap_err());
    assert!(
        e.contains("Pendulum-v1-seed0.csv") && e.contains("header"),
        "{e}"
    );

    let dir = scratch("empty");
    summary(&dir, "Pendulum-v1", -246.0);
    let e = format!("{:#}", plot_learning_curves(&dir).unwrap_err());
    assert!(e.contains("no TASK-seedK.csv"), "{e}");
}
