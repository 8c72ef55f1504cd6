//! `cargo xtask bench sac [--task ID] [--seeds N] [--steps N] [--backend NAME]`: the SAC learning benchmark on the
//! environment's reward at published settings (CleanRL's defaults for the paper's tasks and
//! Reacher, RL Zoo's for Pendulum, LunarLanderContinuous and Swimmer: each task's `source`),
//! and the cost of one SAC update.
//!
//! Every 5,000 steps (and at the end) the agent is evaluated on 10 episodes with the
//! deterministic policy (tanh of the mean), each from its own reset seed. The score is the final
//! evaluation's mean return, averaged over seeds; the last line per task states it, the
//! threshold, and pass or fail. Seeds run in parallel threads (one core each). Evaluation curves
//! are written to `target/bench/sac/<task>-seed<k>.csv` (`step,eval_mean`).

use pbrl_envs::make;
use pbrl_learner::RewardSource;
use pbrl_sac::{Sac, SacConfig};
use std::io::Write;
use std::time::Instant;

/// mimalloc, as `pbrl` itself uses (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Clone, Copy)]
struct Task {
    id: &'static str,
    steps: usize,
    threshold: f64,
    /// The settings the threshold was reached with.
    config: fn() -> SacConfig,
    /// Where the settings, the budget and the threshold come from.
    source: &'static str,
}

/// Stable-Baselines3's SAC defaults, as RL Zoo (rl-baselines3-zoo `hyperparams/sac.yml` at
/// c94924e) runs them unless an entry says otherwise: learning rate 3e-4 for every network,
/// 100 random steps, actor and target updated every step, τ 0.005, batch 256, 256-256.
fn sb3() -> SacConfig {
    SacConfig {
        learning_starts: 100,
        policy_lr: 3e-4,
        q_lr: 3e-4,
        policy_frequency: 1,
        ..SacConfig::cleanrl()
    }
}

/// RL Zoo's Pendulum-v1 entry: learning rate 1e-3, 20 k steps.
fn rl_zoo_pendulum() -> SacConfig {
    SacConfig {
        policy_lr: 1e-3,
        q_lr: 1e-3,
        ..sb3()
    }
}

/// RL Zoo's LunarLanderContinuous-v2 entry: learning rate 7.3e-4 (RL Zoo anneals it linearly to
/// 0; pbrl's SAC holds it constant), τ 0.01, 10 000 random steps, 400-300 networks.
fn rl_zoo_lunar_lander() -> SacConfig {
    SacConfig {
        policy_lr: 7.3e-4,
        q_lr: 7.3e-4,
        tau: 0.01,
        learning_starts: 10_000,
        hidden: vec![400, 300],
        ..sb3()
    }
}

/// RL Zoo's Swimmer-v3 entry (its MuJoCo defaults): 10 000 random steps, γ 0.9999.
fn rl_zoo_swimmer() -> SacConfig {
    SacConfig {
        learning_starts: 10_000,
        gamma: 0.9999,
        ..sb3()
    }
}

const TASKS: &[Task] = &[
    Task {
        id: "InvertedPendulum-v4",
        steps: 50_000,
        threshold: 950.0,
        config: SacConfig::cleanrl,
        source: "CleanRL sac_continuous_action.py defaults; Gymnasium's reward_threshold (950)",
    },
    Task {
        id: "HalfCheetah-v4",
        steps: 100_000,
        threshold: 3000.0,
        config: SacConfig::cleanrl,
        source: "CleanRL sac_continuous_action.py defaults; the threshold, set when this benchmark was written, is not traced to a published number",
    },
    // RL Zoo's tasks: the threshold is its published score minus its standard deviation
    // (rl-baselines3-zoo benchmark.md at 0088472: the final agent's deterministic evaluation),
    // at RL Zoo's budget.
    Task {
        id: "Pendulum-v1",
        steps: 20_000,
        threshold: -246.0,
        config: rl_zoo_pendulum,
        source: "RL Zoo sac.yml Pendulum-v1, 20k; benchmark.md sac Pendulum-v1 -157.0 ± 88.7",
    },
    Task {
        id: "LunarLanderContinuous-v3",
        steps: 500_000,
        threshold: 195.0,
        config: rl_zoo_lunar_lander,
        source: "RL Zoo sac.yml LunarLanderContinuous-v2, 500k; benchmark.md sac LunarLanderContinuous-v2 260.4 ± 65.5",
    },
    Task {
        id: "Swimmer-v4",
        steps: 1_000_000,
        threshold: 342.0,
        config: rl_zoo_swimmer,
        source: "RL Zoo sac.yml Swimmer-v3, 1M; benchmark.md sac Swimmer-v3 345.6 ± 3.1",
    },
    // No published SAC score for Reacher (v2, v4) in RL Zoo's benchmark.md or CleanRL's docs:
    // CleanRL's defaults and budget, Gymnasium's reward_threshold.
    Task {
        id: "Reacher-v4",
        steps: 1_000_000,
        threshold: -3.75,
        config: SacConfig::cleanrl,
        source: "CleanRL sac_continuous_action.py defaults and budget; Gymnasium's reward_threshold",
    },
];

const EVAL_EVERY: usize = 5_000;

fn learn(t: &Task, steps: usize, seed: u64, device: &burn::tensor::Device) -> (f64, f64, f64, f64) {
    let mut sac = Sac::new(
        (t.config)(),
        make(t.id).unwrap(),
        seed,
        <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed),
        device,
    )
    .unwrap();
    let mut curve = Vec::new();
    let mut eval_secs = 0.0;
    let start = Instant::now();
    let mut update_secs = 0.0;
    let mut updates = 0usize;
    for k in 1..=steps {
        let t0 = Instant::now();
        let log = sac.step(&mut RewardSource::Env);
        if log.losses.is_some() {
            update_secs += t0.elapsed().as_secs_f64();
            updates += 1;
        }
        if k.is_multiple_of(EVAL_EVERY) || k == steps {
            let t1 = Instant::now();
            let envs = (0..10).map(|_| make(t.id).unwrap()).collect();
            let seeds: Vec<Option<u64>> =
                (0..10).map(|i| Some(1_000_000 + 100 * seed + i)).collect();
            let stats = sac.evaluate(envs, &seeds, true);
            curve.push((k, stats.mean));
            eval_secs += t1.elapsed().as_secs_f64();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/bench/sac");
    std::fs::create_dir_all(&dir).unwrap();
    let mut f = std::fs::File::create(dir.join(format!("{}-seed{seed}.csv", t.id))).unwrap();
    writeln!(f, "step,eval_mean").unwrap();
    for (s, m) in &curve {
        writeln!(f, "{s},{m}").unwrap();
    }
    let last = curve.last().unwrap().1;
    let best = curve.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
    let us_per_update = 1e6 * update_secs / updates.max(1) as f64;
    eprintln!(
        "  {} seed {seed}: final evaluation {last:.1} (best {best:.1}), {secs:.0} s ({eval_secs:.0} s evaluating), {us_per_update:.0} µs per training step",
        t.id
    );
    (last, best, secs, us_per_update)
}

fn main() {
    if !pbrl_nn::bench_args::measuring() {
        return;
    }
    let args = pbrl_nn::bench_args::BenchArgs::from_env();
    let seeds: u64 = args.parse_or("--seeds", 3);
    let task = args.value("--task");
    let steps_override: Option<usize> = args.parse("--steps");
    let tasks: Vec<&Task> = TASKS
        .iter()
        .filter(|t| task.as_deref().is_none_or(|id| id == t.id))
        .collect();
    assert!(
        !tasks.is_empty(),
        "--task must be one of {:?}",
        TASKS.iter().map(|t| t.id).collect::<Vec<_>>()
    );
    let (device, info) = args.device();
    println!(
        "SAC learning benchmark (published settings, environment reward, {seeds} seeds, {} on {})",
        info.backend, info.device
    );
    for t in tasks {
        let steps = steps_override.unwrap_or(t.steps);
        let handles: Vec<_> = (0..seeds)
            .map(|seed| {
                let t = *t;
                let device = device.clone();
                std::thread::spawn(move || learn(&t, steps, seed, &device))
            })
            .collect();
        let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        let mean = results.iter().map(|r| r.0).sum::<f64>() / results.len() as f64;
        let per_seed: Vec<String> = results.iter().map(|r| format!("{:.1}", r.0)).collect();
        let wall: Vec<String> = results.iter().map(|r| format!("{:.0} s", r.2)).collect();
        let us: Vec<String> = results.iter().map(|r| format!("{:.0}", r.3)).collect();
        println!(
            "{:<22} per seed [{}], wall [{}], µs per training step [{}]",
            t.id,
            per_seed.join(", "),
            wall.join(", "),
            us.join(", ")
        );
        println!(
            "{:<22} final evaluation mean {mean:.1} (threshold {}, {steps} steps × {seeds} seeds): {}\n{:<22} settings and threshold: {}",
            t.id,
            t.threshold,
            if mean >= t.threshold { "PASS" } else { "FAIL" },
            "",
            t.source
        );
    }
}
