//! The same tiny cell on every CPU backend and on wgpu, through the `pbrl` binary: the study's
//! numbers must not depend on the backend beyond floating-point noise.
//!
//! Needs a build with the `ndarray` and `wgpu` features (`cargo xtask test` enables both; plain
//! `cargo test` lists this test as ignored). wgpu runs on whatever adapter the machine has; on
//! a machine without a GPU that is Mesa's software Vulkan driver (`llvmpipe`, Debian's
//! `mesa-vulkan-drivers`, which `.ci/run` installs). The test prints the adapter and fails when
//! there is none.
//!
//! What agrees, and why these tolerances:
//! - Acting runs on the host in plain Rust on every backend, and the networks' initial weights
//!   are drawn by our own seeded RNG, so the first outer iteration's preference pairs are the
//!   same on every backend. Its reward-model loss is then a function of the same data and the
//!   same initial weights through a few hundred Adam steps: it agrees to 1e-3 (relative), and
//!   its validation accuracy to within one validation pair.
//! - The first PPO iteration trains on the same rollout: its losses agree to 1e-3 (relative,
//!   or 1e-4 absolute for values near zero).
//! - After that, float32 rounding differences (a different summation order in a matmul) move
//!   the weights by ~1e-7, and a sampled action eventually flips; trajectories then differ.
//!   Returns are compared as the mean evaluation return over the whole run, within 15 % of the
//!   flex value: room for that divergence on other drivers and CPUs. Measured on the project's
//!   machine (llvmpipe): every iteration's evaluation return identical on the three backends,
//!   reward-model losses 0.886272 / 0.886272 / 0.886273 (`docs/benchmarks.md`, "Backends").

use pbrl_study::config::to_toml;
use pbrl_study::task::TaskConfig;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");
const BACKENDS: [&str; 3] = ["flex", "ndarray", "wgpu"];

fn tiny_cartpole() -> TaskConfig {
    let mut t = TaskConfig::paper("CartPole-v1").unwrap();
    t.outer_iterations = 2;
    t.ppo_iterations = 3;
    t.pairs = 40;
    t.eval_episodes = 5;
    t.ppo.num_steps = 128;
    t.ppo.num_minibatches = 4;
    t.ppo.update_epochs = 2;
    t.reward_model.hidden = vec![64, 64];
    t.reward_train.epochs = 3;
    t
}

type Table = Vec<HashMap<String, String>>;

fn read_csv(path: &Path) -> Table {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(String::from)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &HashMap<String, String>, key: &str) -> f64 {
    row[key]
        .parse()
        .unwrap_or_else(|_| panic!("{key} = {:?} is not a number", row[key]))
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= abs.max(rel * a.abs().max(b.abs()))
}

struct Run {
    outer: Table,
    ppo: Table,
    device: String,
}

fn run(dir: &Path, backend: &str) -> Run {
    let out = dir.join(backend);
    let o = Command::new(PBRL)
        .args(["run", "--task"])
        .arg(dir.join("task.toml"))
        .args(["--seed", "3", "--backend", backend, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        o.status.success(),
        "pbrl run --backend {backend} failed:\n{err}"
    );
    let line = err
        .lines()
        .find(|l| l.starts_with("pbrl: backend"))
        .unwrap_or_else(|| panic!("pbrl did not report its backend:\n{err}"))
        .to_string();
    assert!(
        line.starts_with(&format!("pbrl: backend {backend} on ")),
        "{line}"
    );
    let cell = out.join("cells/CartPole-v1/eps-0/seed-3");
    Run {
        outer: read_csv(&cell.join("outer.csv")),
        ppo: read_csv(&cell.join("ppo.csv")),
        device: line,
    }
}

fn mean_eval(t: &Table) -> f64 {
    t.iter().map(|r| num(r, "eval_mean")).sum::<f64>() / t.len() as f64
}

#[test]
#[cfg_attr(
    not(all(feature = "ndarray", feature = "wgpu")),
    ignore = "needs the ndarray and wgpu features: run by `cargo xtask test`"
)]
fn flex_ndarray_and_wgpu_agree_on_a_tiny_cell() {
    let dir = std::env::temp_dir().join(format!("pbrl-backends-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("task.toml"), to_toml(&tiny_cartpole()).unwrap()).unwrap();
    let runs: Vec<Run> = BACKENDS.iter().map(|b| run(&dir, b)).collect();
    for r in &runs {
        eprintln!("{}", r.device);
    }
    let wgpu = &runs[2].device;
    assert!(
        wgpu.contains("adapter"),
        "wgpu did not name its adapter: {wgpu}"
    );

    let base = &runs[0];
    let val_pairs = num(&base.outer[0], "val_pairs");
    for (name, r) in BACKENDS.iter().zip(&runs).skip(1) {
        let (a, b) = (&base.outer[0], &r.outer[0]);
        for key in ["pairs", "ties", "train_pairs", "val_pairs"] {
            assert_eq!(a[key], b[key], "{name}: outer 0 {key}");
        }
        let (la, lb) = (num(a, "final_loss"), num(b, "final_loss"));
        assert!(
            close(la, lb, 1e-3, 0.0),
            "{name}: reward-model loss {lb} vs flex {la}"
        );
        let (aa, ab) = (num(a, "best_val_accuracy"), num(b, "best_val_accuracy"));
        assert!(
            (aa - ab).abs() <= 1.0 / val_pairs + 1e-9,
            "{name}: validation accuracy {ab} vs flex {aa}"
        );
        let (pa, pb) = (&base.ppo[0], &r.ppo[0]);
        assert_eq!(
            (&pa["agent"], &pa["iteration"]),
            (&pb["agent"], &pb["iteration"])
        );
        for key in ["policy_loss", "value_loss", "entropy", "approx_kl"] {
            let (x, y) = (num(pa, key), num(pb, key));
            assert!(
                close(x, y, 1e-3, 1e-4),
                "{name}: first PPO iteration {key} {y} vs flex {x}"
            );
        }
        assert_eq!(base.ppo.len(), r.ppo.len(), "{name}: PPO rows");
        let (ra, rb) = (mean_eval(&base.ppo), mean_eval(&r.ppo));
        assert!(
            close(ra, rb, 0.15, 0.0),
            "{name}: mean evaluation return {rb} vs flex {ra}"
        );
        let worst = base
            .ppo
            .iter()
            .zip(&r.ppo)
            .map(|(x, y)| (num(x, "eval_mean") - num(y, "eval_mean")).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{name}: reward-model loss {lb:.6} (flex {la:.6}), validation accuracy {ab} (flex {aa}), mean evaluation return {rb:.2} (flex {ra:.2}), largest per-iteration difference in evaluation return {worst:.2}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// On a GPU backend, acting (SAC) and a learned reward on a few rows run on a CPU copy of the
/// network: the copy must give what the GPU network gives, and be refreshed after every update.
#[test]
#[cfg_attr(
    not(feature = "wgpu"),
    ignore = "needs the wgpu feature: run by `cargo xtask test`"
)]
fn small_batch_work_runs_on_a_fresh_cpu_copy_on_wgpu() {
    use pbrl_envs::{Action, make};
    use pbrl_ppo::RewardSource;
    use pbrl_reward::model::ActionEncoding;
    use pbrl_reward::{
        OutputScale, RewardModelConfig, RewardTrainer, TeacherConfig, TrainConfig, collect_pair,
    };
    use pbrl_sac::{Sac, SacConfig};
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    let (gpu, info) = pbrl_nn::select_device(Some("wgpu")).unwrap();
    eprintln!("wgpu device: {}", info.device);
    let (cpu, _) = pbrl_nn::select_device(Some("flex")).unwrap();

    // The reward model: 1 row (CPU copy) against the same row among 100 (GPU), before and
    // after a training call.
    let mut env = make("CartPole-v1").unwrap();
    let space = env.action_space().clone();
    let mut rng = StdRng::seed_from_u64(0);
    let mut policy = |_: &[f64]| -> Action { space.sample(&mut rng) };
    let mut teacher_rng = StdRng::seed_from_u64(1);
    let teacher = TeacherConfig::paper(0.0);
    let pairs: Vec<_> = (0..20)
        .filter_map(|s| {
            let (a, b) = collect_pair(&mut *env, s, 20, &mut policy);
            teacher.label(a, b, &mut teacher_rng)
        })
        .collect();
    let mut model_cfg = RewardModelConfig::paper(OutputScale::Sigmoid { min: 0.0, max: 1.0 });
    model_cfg.hidden = vec![32, 32];
    let mut tr = RewardTrainer::new(
        &model_cfg,
        TrainConfig::paper(1e-2),
        &pbrl_reward::Method::default(),
        4,
        ActionEncoding::from_space(&space),
        &gpu,
        <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(0),
    )
    .unwrap();
    let obs: Vec<f32> = (0..400).map(|i| ((i % 17) as f32 - 8.0) / 10.0).collect();
    let actions: Vec<Action> = (0..100).map(|i| Action::Discrete(i % 2)).collect();
    let before = tr.reward(&obs[..4], &actions[..1])[0];
    tr.train(&pairs).unwrap();
    let one = tr.reward(&obs[..4], &actions[..1])[0];
    let many = tr.reward(&obs, &actions)[0];
    assert!((one - many).abs() < 1e-5, "CPU copy {one} vs GPU {many}");
    assert!(
        (one - before).abs() > 1e-4,
        "the copy was not refreshed: {before} → {one}"
    );

    // SAC: deterministic actions on wgpu (CPU copy) against flex after the same updates.
    let cfg = SacConfig {
        learning_starts: 40,
        batch_size: 16,
        hidden: vec![16, 16],
        ..SacConfig::paper()
    };
    let on = |device| {
        let rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(5);
        let mut sac = Sac::new(
            cfg.clone(),
            make("InvertedPendulum-v4").unwrap(),
            5,
            rng,
            device,
        )
        .unwrap();
        let probe = [0.01f32, -0.02, 0.03, 0.1];
        let initial = sac.act_batch(&probe, true);
        for _ in 0..60 {
            sac.step(&mut RewardSource::Env);
        }
        (initial, sac.act_batch(&probe, true))
    };
    let (g0, g1) = on(&gpu);
    let (c0, c1) = on(&cpu);
    assert!(
        (g0[0] - c0[0]).abs() < 1e-5,
        "initial action wgpu {g0:?} flex {c0:?}"
    );
    assert!(
        (g1[0] - c1[0]).abs() < 1e-4,
        "trained action wgpu {g1:?} flex {c1:?}"
    );
    assert!(
        (c1[0] - c0[0]).abs() > 1e-3,
        "training did not move the action: {c0:?} → {c1:?}"
    );
}
