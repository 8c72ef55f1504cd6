//! `cargo xtask bench ppo [--task ID] [--seeds N] [--no-learning] [--backends a,b] [--profile-step N] [--profile-host N]`
//!
//! For every backend measured (`--backends`, default: every one compiled in), a table of:
//! 1. The PPO gradient step at the paper's sizes (actor 17-128-128-6 and critic 17-128-128-1,
//!    minibatch 64), with Burn's stock tanh and with pbrl-nn's vectorised tanh, side by side on
//!    the same batch (their losses must agree), both through Burn's graph
//!    (`MlpNets::on_graph`), and through the seam as the learner builds it (`MlpNets::new`: on
//!    flex the host pass; its loss must equal the second's).
//! 2. One paper-config rollout of 2048 steps: µs per environment step split into simulator,
//!    networks and bookkeeping.
//!
//! Then, on the first backend measured:
//! 3. The learning benchmark: published hyper-parameters and step budgets on the environment's
//!    reward (CleanRL's defaults for the paper's tasks and Reacher, RL Zoo's tuned ones for
//!    LunarLander, Pendulum and Swimmer; each task's `source` says which), `--seeds` seeds (3),
//!    the mean of the final 10 % of training episodes against the threshold. Episode curves are written to
//!    `target/bench/ppo/<task>-seed<k>.csv`.
//!
//! `--profile-step N` instead runs only N gradient steps with pbrl-nn's tanh on the first
//! backend and prints their cost, split into loss-and-gradients and clipping-and-Adam: a
//! workload to put under a profiler. `--profile-host N` does the same for the gradient step on
//! host copies of the networks.

use burn::tensor::Device;
use pbrl_nn::nets::MlpNets;
use pbrl_ppo::agent::{ActionSpec, Agent};
use pbrl_ppo::loss::{Targets, host_loss_head};
use pbrl_ppo::ppo::gradient_step;
use pbrl_ppo::published::{PUBLISHED, Published};
use pbrl_ppo::{Ppo, PpoConfig};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::io::Write;
use std::time::Instant;

/// mimalloc, as `pbrl` itself uses (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// The paper-size agent and one random minibatch, on `device` with autodiff.
fn fixture(device: &Device) -> (Agent, Vec<f32>, Vec<f32>, Targets, PpoConfig) {
    let ad = device.clone().autodiff();
    let cfg = PpoConfig::paper(true);
    let spec = ActionSpec::Continuous { dim: 6 };
    let mut rng = StdRng::seed_from_u64(0);
    let agent = Agent::new(17, spec, &cfg.hidden, 0.01, 0.1, 0.0, &ad, &mut rng);
    let m = cfg.minibatch_size();
    let mut uniform = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..n).map(|_| rng.random_range(lo..hi)).collect()
    };
    let obs = uniform(m * 17, -2.0, 2.0);
    let actions = uniform(m * 6, -1.0, 1.0);
    let targets = Targets {
        old_logprob: uniform(m, -9.0, -7.0),
        advantages: uniform(m, -1.0, 1.0),
        returns: uniform(m, -1.0, 1.0),
        old_values: uniform(m, -0.1, 0.1),
    };
    (agent, obs, actions, targets, cfg)
}

/// The fixture's networks as the learner builds them (`graph`: on Burn's graph whatever the
/// backend).
fn nets(agent: Agent, device: &Device, graph: bool) -> MlpNets {
    if graph {
        MlpNets::on_graph(agent.into_set(), 1e-5, device)
    } else {
        agent.nets(1e-5, device)
    }
}

/// µs per gradient step (stock tanh or pbrl's; on Burn's graph or as the learner builds the
/// networks), and the first step's loss.
fn time_steps(device: &Device, stock: bool, graph: bool, n: usize) -> (f64, f64, &'static str) {
    pbrl_nn::tanh::use_stock_tanh(stock);
    let (agent, obs, actions, targets, cfg) = fixture(device);
    let spec = agent.spec();
    let mut nets = nets(agent, device, graph);
    let lr = cfg.learning_rate;
    // The loss on the initial weights, for the equality check.
    let first = gradient_step(&mut nets, spec, &obs, &actions, &targets, &cfg, lr);
    // A warm-up, then the timed steps on the same batch.
    for _ in 0..20 {
        gradient_step(&mut nets, spec, &obs, &actions, &targets, &cfg, lr);
    }
    let start = Instant::now();
    for _ in 0..n {
        gradient_step(&mut nets, spec, &obs, &actions, &targets, &cfg, lr);
    }
    let us = start.elapsed().as_secs_f64() * 1e6 / n as f64;
    pbrl_nn::tanh::use_stock_tanh(false);
    (us, first.loss, nets.implementation())
}

/// µs per half of the learner's gradient step: loss and gradients (forward, head, backward),
/// then clipping and Adam.
fn gradient_step_split(device: &Device, n: usize) -> [f64; 2] {
    let (agent, obs, actions, targets, cfg) = fixture(device);
    let spec = agent.spec();
    let mut nets = nets(agent, device, false);
    let mut t = [0f64; 2];
    for i in 0..n + 20 {
        let t0 = Instant::now();
        let pass = nets.forward(&[&obs, &obs]);
        let head = host_loss_head(
            spec,
            pass.outputs[0],
            pass.outputs[1],
            pass.extras.first().copied(),
            &actions,
            &targets,
            &cfg,
        );
        nets.backward(&[&head.d_out, &head.d_value], &[&head.d_log_std]);
        let t1 = Instant::now();
        nets.step(cfg.learning_rate, Some(cfg.max_grad_norm));
        let t2 = Instant::now();
        if i >= 20 {
            t[0] += (t1 - t0).as_secs_f64();
            t[1] += (t2 - t1).as_secs_f64();
        }
    }
    t.map(|s| s * 1e6 / n as f64)
}

fn gradient_step_table(name: &str, device: &Device) {
    println!("PPO gradient step (actor 17-128-128-6, critic 17-128-128-1, minibatch 64)");
    println!(
        "{:<10} {:>16} {:>16} {:>9} {:>15} {:>22}",
        "backend", "stock tanh µs", "pbrl tanh µs", "speed-up", "host pass µs", "loss stock / pbrl"
    );
    // A GPU backend runs Burn's own tanh on the device either way (pbrl's is host code), and
    // has no host pass.
    let (stock, l_stock, _) = time_steps(device, true, true, 300);
    let (ours, l_ours, _) = time_steps(device, false, true, 300);
    let same = (l_stock - l_ours).abs() <= 1e-5 * l_stock.abs().max(1.0);
    let (us, loss, imp) = time_steps(device, false, false, 300);
    let host = imp == "host";
    let host_pass = if host {
        assert_eq!(loss, l_ours, "the host pass's loss is the Burn path's");
        format!("{us:.0}")
    } else {
        "—".to_string()
    };
    println!(
        "{name:<10} {stock:>16.0} {ours:>16.0} {:>8.1}× {host_pass:>15} {:>10.6} / {:<10.6} {}{}",
        stock / ours,
        l_stock,
        l_ours,
        if same { "same loss" } else { "LOSSES DIFFER" },
        if host {
            ""
        } else {
            " (GPU: Burn's tanh in both)"
        }
    );
}

fn acting_split(device: &Device) {
    println!(
        "\nActing: µs per environment step of a paper-config rollout (2048 steps; the networks \
         run on the host in plain Rust whatever the backend)"
    );
    println!(
        "{:<22} {:>10} {:>10} {:>12} {:>10}",
        "task", "simulator", "networks", "bookkeeping", "total"
    );
    for t in PUBLISHED {
        let cfg = PpoConfig::paper(t.continuous);
        let mut ppo = Ppo::new(
            cfg.clone(),
            // CleanRL's stack on continuous tasks (the paper's wrappers, with reward
            // normalisation), the bare task on discrete ones.
            vec![t.train_env(0.99, t.continuous.then(|| t.fresh_rms()).as_ref())],
            0,
            StdRng::seed_from_u64(0),
            device,
        )
        .unwrap();
        ppo.collect(); // warm up
        let start = Instant::now();
        let (_, _, (env, policy)) = ppo.collect();
        let total = start.elapsed().as_secs_f64();
        let per = |s: f64| s * 1e6 / cfg.num_steps as f64;
        println!(
            "{:<22} {:>10.2} {:>10.2} {:>12.2} {:>10.2}",
            t.id,
            per(env),
            per(policy),
            per(total - env - policy),
            per(total)
        );
    }
}

/// One seed of the learning benchmark: its score (as the source reads it), the number of
/// training episodes and the training's wall time.
fn learn(t: &Published, seed: u64, device: &Device) -> (f64, usize, f64) {
    let start = Instant::now();
    let trained = t.train(t.steps, seed, device);
    let secs = start.elapsed().as_secs_f64();
    let dir = pbrl_nn::bench_args::bench_dir(env!("CARGO_MANIFEST_DIR"), "ppo");
    std::fs::create_dir_all(&dir).unwrap();
    let mut f = std::fs::File::create(dir.join(format!("{}-seed{seed}.csv", t.id))).unwrap();
    writeln!(f, "global_step,episode_return").unwrap();
    for (s, r) in &trained.episodes {
        writeln!(f, "{s},{r}").unwrap();
    }
    (t.score(&trained, seed), trained.episodes.len(), secs)
}

/// Records a task's run in `target/bench/ppo/summary.csv` (see
/// [`pbrl_nn::bench_args::write_summary`]).
fn write_summary(t: &Published, results: &[(f64, usize, f64)]) {
    let path =
        pbrl_nn::bench_args::bench_dir(env!("CARGO_MANIFEST_DIR"), "ppo").join("summary.csv");
    let scores: Vec<f64> = results.iter().map(|r| r.0).collect();
    let order: Vec<&str> = PUBLISHED.iter().map(|p| p.id).collect();
    pbrl_nn::bench_args::write_summary(
        &path,
        &pbrl_nn::bench_args::SummaryRows {
            task: t.id,
            scores: &scores,
            reading: t.score.reading(),
            threshold: t.threshold,
            source: t.source,
        },
        &order,
    );
}

fn main() {
    if !pbrl_nn::bench_args::measuring() {
        return;
    }
    let args = pbrl_nn::bench_args::BenchArgs::from_env();
    let only = args.value("--task");
    let seeds: u64 = args.parse_or("--seeds", 3);
    if let Some(id) = &only {
        assert!(
            PUBLISHED.iter().any(|t| t.id == id),
            "--task {id}: one of {:?}",
            PUBLISHED.iter().map(|t| t.id).collect::<Vec<_>>()
        );
    }
    let backends = args.backends();
    // `--profile-step N`: only N gradient steps with pbrl's tanh, for a profiler.
    if let Some(n) = args.parse::<usize>("--profile-step") {
        let (device, _) = pbrl_nn::select_device(Some(&backends[0])).expect("checked");
        let (us, _, _) = time_steps(&device, false, true, n);
        println!("{n} PPO gradient steps with pbrl's tanh: {us:.0} µs each");
        let [g, o] = gradient_step_split(&device, n);
        println!("split: loss and gradients {g:.0} µs, clipping and Adam {o:.0} µs");
        return;
    }
    // `--profile-host N`: only N gradient steps on host copies of the networks.
    if let Some(n) = args.parse::<usize>("--profile-host") {
        let (device, _) = pbrl_nn::select_device(Some(&backends[0])).expect("checked");
        let (us, _, _) = time_steps(&device, false, false, n);
        println!("{n} PPO gradient steps on host copies of the networks: {us:.0} µs each");
        return;
    }
    for name in &backends {
        let (device, info) = pbrl_nn::select_device(Some(name)).expect("checked");
        println!(
            "## backend {} ({}), {} thread(s) per learner",
            info.backend, info.device, info.threads
        );
        gradient_step_table(name, &device);
        acting_split(&device);
        println!();
    }
    if args.flag("--no-learning") {
        return;
    }
    let (device, info) = pbrl_nn::select_device(Some(&backends[0])).expect("checked");
    println!(
        "## Learning benchmark (published settings, environment reward, {seeds} seeds, backend {})",
        info.backend
    );
    for t in PUBLISHED
        .iter()
        .filter(|t| only.as_deref().is_none_or(|id| id == t.id))
    {
        // Seeds in parallel, one thread each (the CPU backends run single-threaded).
        let results: Vec<(f64, usize, f64)> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..seeds)
                .map(|seed| {
                    let d = device.clone();
                    s.spawn(move || learn(t, seed, &d))
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (seed, (m, n, secs)) in results.iter().enumerate() {
            println!(
                "{:<22} seed {seed}: score {m:>9.1} ({}), {n} training episodes, {secs:.0} s",
                t.id,
                t.score.reading()
            );
        }
        write_summary(t, &results);
        let mean = results.iter().map(|r| r.0).sum::<f64>() / results.len() as f64;
        let pass = mean >= t.threshold;
        println!(
            "{:<22} mean return {mean:.1} (threshold {}, {} steps × {seeds} seeds): {}\n{:<22} settings and threshold: {}",
            t.id,
            t.threshold,
            t.steps,
            if pass { "PASS" } else { "FAIL" },
            "",
            t.source
        );
    }
}
