//! `cargo xtask bench sac [--task ID] [--seeds N] [--seed K,..] [--steps N] [--backend NAME]`: the SAC learning benchmark on the
//! environment's reward at published settings (CleanRL's defaults for the paper's tasks and
//! Reacher, RL Zoo's for Pendulum, LunarLanderContinuous and Swimmer: each task's `source`),
//! and the cost of one SAC update.
//!
//! Every 5,000 steps (and at the end) the agent is evaluated on 10 episodes with the
//! deterministic policy (tanh of the mean), each from its own reset seed. The score is the final
//! evaluation's mean return, averaged over seeds; the last line per task states it, the
//! threshold, and pass or fail. Seeds run in parallel threads (one core each). Evaluation curves
//! are written to `target/bench/sac/<task>-seed<k>.csv` (`step,eval_mean`) when a seed finishes.
//!
//! Every `--checkpoint-every` steps (25,000 unless given) each seed saves its learner and its
//! curve so far to `target/bench/sac/checkpoints/<task>-seed<k>-<steps>/`
//! ([`pbrl_sac::checkpoint`]); a run started again resumes there and continues bit for bit,
//! so a stopped benchmark loses at most that many steps a seed. A finished seed removes its
//! checkpoint.
//!
//! `--seed K,..` runs only the seeds named (each below `--seeds`): a seed of the longer budgets
//! takes hours, so a benchmark can be run a seed at a time, in separate processes or sessions.
//! The verdict is then taken from the curves recorded in `target/bench/sac/` for every seed
//! `0..N` at the same step count, and says how many are missing while any is; `--verdict` runs
//! no seed and only gives it. With every seed
//! recorded the task's rows of `target/bench/sac/summary.csv` are written (the thresholds
//! `pbrl plot-learning target/bench/sac` draws).

use pbrl_envs::make;
use pbrl_learner::RewardSource;
use pbrl_sac::{Sac, SacConfig, checkpoint};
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
    // CleanRL's defaults and budget, Gymnasium's reward_threshold. (Tianshou's −2.6 ± 0.2 is
    // read as the best point of a mean curve, at other settings: docs/benchmarks.md.)
    Task {
        id: "Reacher-v4",
        steps: 1_000_000,
        threshold: -3.75,
        config: SacConfig::cleanrl,
        source: "CleanRL sac_continuous_action.py defaults and budget; Gymnasium's reward_threshold",
    },
];

const EVAL_EVERY: usize = 5_000;

/// `target/bench/sac/`: the curves, `summary.csv` and `checkpoints/`.
fn bench_dir() -> std::path::PathBuf {
    pbrl_nn::bench_args::bench_dir(env!("CARGO_MANIFEST_DIR"), "sac")
}

fn curve_path(id: &str, seed: u64) -> std::path::PathBuf {
    bench_dir().join(format!("{id}-seed{seed}.csv"))
}

/// The final evaluation of seed `seed`'s recorded curve, if it was recorded and ends at `steps`.
fn recorded_final(id: &str, seed: u64, steps: usize) -> Option<f64> {
    let text = std::fs::read_to_string(curve_path(id, seed)).ok()?;
    let last = text.lines().skip(1).last()?;
    let (step, mean) = last.split_once(',')?;
    (step.parse::<usize>().ok()? == steps)
        .then(|| mean.parse().ok())
        .flatten()
}

/// Where seed `seed`'s run of `steps` steps keeps its checkpoint.
fn checkpoint_dir(id: &str, seed: u64, steps: usize) -> std::path::PathBuf {
    bench_dir()
        .join("checkpoints")
        .join(format!("{id}-seed{seed}-{steps}"))
}

/// The bench's own progress, saved with the learner.
#[derive(Default, serde::Serialize, serde::Deserialize)]
struct Progress {
    backend: String,
    curve: Vec<(usize, f64)>,
    secs: f64,
    eval_secs: f64,
    update_secs: f64,
    updates: usize,
    resumes: usize,
    /// The commits that computed the run, in order (`PBRL_COMMIT`; a checkpoint written
    /// before this field existed starts it at its first resume), each with the CPU's
    /// floating-point kernel level it ran on (`pbrl_nn::backend::kernel_level`: the flex
    /// backend's reductions are laid out by the vector width, which changes the golden cells'
    /// reward training; Swimmer's SAC seed 0 ended at the same 338.0 with and without AVX-512,
    /// so the level is recorded to show where runs mixed levels, not because it is known to
    /// change SAC). An entry written before the level was recorded is the commit alone.
    #[serde(default)]
    commits: Vec<String>,
}

fn learn(
    t: &Task,
    steps: usize,
    seed: u64,
    every: usize,
    backend: &str,
    device: &burn::tensor::Device,
) -> (f64, f64, f64, f64) {
    let rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let ckpt = checkpoint_dir(t.id, seed, steps);
    let start = Instant::now();
    let (mut sac, mut p) = match checkpoint::existing(&ckpt) {
        Some(dir) => {
            let mut p: Progress = serde_json::from_value(checkpoint::caller(&dir).unwrap())
                .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
            assert_eq!(
                p.backend,
                backend,
                "{}: saved on another backend; remove it or run with --backend {}",
                dir.display(),
                p.backend
            );
            let sac = Sac::resume((t.config)(), make(t.id).unwrap(), seed, rng, device, &dir)
                .unwrap_or_else(|e| panic!("{e}"));
            p.resumes += 1;
            eprintln!(
                "  {} seed {seed}: resumed at step {} from {} ({:.0} s to load and replay)",
                t.id,
                sac.global_step,
                dir.display(),
                start.elapsed().as_secs_f64()
            );
            (sac, p)
        }
        None => (
            Sac::new((t.config)(), make(t.id).unwrap(), seed, rng, device).unwrap(),
            Progress {
                backend: backend.to_string(),
                ..Progress::default()
            },
        ),
    };
    let commit = format!(
        "{} on {}",
        env!("PBRL_COMMIT"),
        pbrl_nn::backend::kernel_level()
    );
    if p.commits.last() != Some(&commit) {
        p.commits.push(commit);
    }
    let mut session = Instant::now();
    for k in sac.global_step + 1..=steps {
        let t0 = Instant::now();
        let log = sac.step(&mut RewardSource::Env);
        if log.losses.is_some() {
            p.update_secs += t0.elapsed().as_secs_f64();
            p.updates += 1;
        }
        if k.is_multiple_of(EVAL_EVERY) || k == steps {
            let t1 = Instant::now();
            let envs = (0..10).map(|_| make(t.id).unwrap()).collect();
            let seeds: Vec<Option<u64>> =
                (0..10).map(|i| Some(1_000_000 + 100 * seed + i)).collect();
            let stats = sac.evaluate(envs, &seeds, true);
            p.curve.push((k, stats.mean));
            p.eval_secs += t1.elapsed().as_secs_f64();
        }
        if k.is_multiple_of(every) && k < steps {
            p.secs += session.elapsed().as_secs_f64();
            session = Instant::now();
            sac.save_checkpoint(&ckpt, &serde_json::to_value(&p).unwrap())
                .unwrap_or_else(|e| panic!("{e}"));
        }
    }
    p.secs += session.elapsed().as_secs_f64();
    let (curve, secs, eval_secs) = (p.curve, p.secs, p.eval_secs);
    let (update_secs, updates) = (p.update_secs, p.updates);
    let path = curve_path(t.id, seed);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut f = std::fs::File::create(&path).unwrap();
    writeln!(f, "step,eval_mean").unwrap();
    for (s, m) in &curve {
        writeln!(f, "{s},{m}").unwrap();
    }
    checkpoint::remove(&ckpt).unwrap_or_else(|e| panic!("{e}"));
    let last = curve.last().unwrap().1;
    let best = curve.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
    let us_per_update = 1e6 * update_secs / updates.max(1) as f64;
    eprintln!(
        "  {} seed {seed}: final evaluation {last:.1} (best {best:.1}), {secs:.0} s ({eval_secs:.0} s evaluating{}), {us_per_update:.0} µs per training step; computed by {}",
        t.id,
        match p.resumes {
            0 => String::new(),
            n => format!("; over {} runs, loading and replaying not counted", n + 1),
        },
        p.commits.join(" then ")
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
    let every: usize = args.parse_or("--checkpoint-every", 25_000);
    let verdict_only = args.flag("--verdict");
    assert!(every > 0, "--checkpoint-every 0: give a number of steps");
    let only = args.value("--seed").map(|list| {
        list.split(',')
            .map(|k| match k.trim().parse::<u64>() {
                Ok(k) if k < seeds => k,
                _ => panic!("--seed {list}: {k:?} is not a seed below --seeds {seeds}"),
            })
            .collect::<std::collections::BTreeSet<u64>>()
    });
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
        let run: Vec<u64> = match &only {
            _ if verdict_only => Vec::new(),
            Some(set) => set.iter().copied().collect(),
            None => (0..seeds).collect(),
        };
        let handles: Vec<_> = run
            .iter()
            .map(|&seed| {
                let t = *t;
                let device = device.clone();
                let backend = info.backend.to_string();
                std::thread::spawn(move || learn(&t, steps, seed, every, &backend, &device))
            })
            .collect();
        let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        let per_seed: Vec<String> = results.iter().map(|r| format!("{:.1}", r.0)).collect();
        let wall: Vec<String> = results.iter().map(|r| format!("{:.0} s", r.2)).collect();
        let us: Vec<String> = results.iter().map(|r| format!("{:.0}", r.3)).collect();
        if !run.is_empty() {
            println!(
                "{:<22} seeds {run:?}: per seed [{}], wall [{}], µs per training step [{}]",
                t.id,
                per_seed.join(", "),
                wall.join(", "),
                us.join(", ")
            );
        }
        // The verdict over every seed 0..N, from the recorded curves (the ones just run among
        // them): a seed recorded at another step count, or not at all, is missing.
        let finals: Vec<Option<f64>> = (0..seeds).map(|k| recorded_final(t.id, k, steps)).collect();
        let missing: Vec<u64> = (0..seeds)
            .filter(|&k| finals[k as usize].is_none())
            .collect();
        if !missing.is_empty() {
            println!(
                "{:<22} {} of {seeds} seeds recorded at {steps} steps; no verdict until seeds {missing:?} are run (--seed)",
                t.id,
                seeds as usize - missing.len()
            );
            continue;
        }
        let scores: Vec<f64> = finals.iter().map(|f| f.unwrap()).collect();
        let order: Vec<&str> = TASKS.iter().map(|t| t.id).collect();
        pbrl_nn::bench_args::write_summary(
            &bench_dir().join("summary.csv"),
            &pbrl_nn::bench_args::SummaryRows {
                task: t.id,
                scores: &scores,
                reading: "final evaluation, 10 episodes, deterministic policy",
                threshold: t.threshold,
                source: t.source,
            },
            &order,
        );
        let recorded: Vec<String> = scores.iter().map(|f| format!("{f:.1}")).collect();
        let mean = scores.iter().sum::<f64>() / seeds as f64;
        println!(
            "{:<22} recorded finals, seeds 0..{seeds}: [{}]",
            t.id,
            recorded.join(", ")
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
