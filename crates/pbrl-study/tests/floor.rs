//! The floor's work count (`pbrl_study::floor`) read back from a real cell: the steps and
//! gradient steps it counts are the ones the cell's own records imply.

use pbrl_study::config::to_toml;
use pbrl_study::floor::{Recorded, Shapes, agent_work};
use pbrl_study::task::TaskConfig;
use std::process::Command;

mod common;
use common::tiny_task;

#[test]
fn a_recorded_cell_gives_the_work_its_records_imply() {
    let d = std::env::temp_dir().join(format!("pbrl-floor-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let task: TaskConfig = tiny_task("CartPole-v1");
    std::fs::write(d.join("task.toml"), to_toml(&task).unwrap()).unwrap();
    std::fs::write(
        d.join("study.toml"),
        "name = \"f\"\nprotocol = \"paper\"\ntasks = [\"task.toml\"]\nepsilons = [0.0]\n\
         seeds = [0]\nbaseline = false\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_pbrl"))
        .arg("sweep")
        .arg(d.join("study.toml"))
        .arg("--out")
        .arg(d.join("out"))
        .args(["--jobs", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cell = d.join("out/cells/CartPole-v1/eps-0/seed-0");
    let rec = Recorded::read(&cell).unwrap();

    let iterations = task.outer_iterations * task.ppo_iterations;
    assert_eq!(rec.iterations.len(), iterations);
    for it in &rec.iterations {
        // No KL early stop: every epoch's every minibatch.
        assert_eq!(
            it.gradient_steps,
            task.ppo.update_epochs * task.ppo.num_minibatches
        );
    }
    // CartPole pays 1 per step, so an evaluation's steps are its mean return × episodes.
    let ppo = std::fs::read_to_string(cell.join("ppo.csv")).unwrap();
    let eval_means: Vec<f64> = ppo
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    for (it, mean) in rec.iterations.iter().zip(&eval_means) {
        assert_eq!(
            it.eval_steps as f64,
            (mean * task.eval_episodes as f64).round()
        );
    }
    assert_eq!(rec.rounds.len(), task.outer_iterations);
    for r in &rec.rounds {
        assert!(r.pair_steps > 0 && r.pair_steps <= task.pairs * 2 * task.segment_len);
        assert_eq!(r.train_pairs + r.val_pairs, task.pairs);
    }

    let shapes = Shapes::of(&task, 4, 2, 2);
    let w = agent_work(&task, &shapes, &rec);
    let pair_steps: usize = rec.rounds.iter().map(|r| r.pair_steps).sum();
    let eval_steps: usize = rec.iterations.iter().map(|i| i.eval_steps).sum();
    assert_eq!(w[0].env_steps as usize, pair_steps);
    assert_eq!(w[2].env_steps as usize, iterations * task.ppo.num_steps);
    assert_eq!(w[4].env_steps as usize, eval_steps);
    // The measured phases are the cell's own.
    assert!(rec.times.update > 0.0 && rec.times.evaluation > 0.0);
    let _ = std::fs::remove_dir_all(&d);
}
