//! `cargo xtask bench reward`: wall time of one reward-model training call at the paper's sizes
//! (3 × 256 tanh, 9 epochs, batch 32, segments padded to 50), on pairs of uniformly random
//! 50-step segments: a table per backend (`--backends a,b`, default: every one compiled in).

use pbrl_envs::{Action, make};
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::{
    OutputScale, RewardModelConfig, RewardTrainer, TeacherConfig, TrainConfig, collect_pair,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::Instant;

/// mimalloc, as `pbrl` itself uses (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    if !pbrl_nn::bench_args::measuring() {
        return;
    }
    let backends = pbrl_nn::bench_args::BenchArgs::from_env().backends();
    for backend in &backends {
        let (device, info) = pbrl_nn::select_device(Some(backend)).expect("checked");
        println!("## backend {} ({})", info.backend, info.device);
        println!(
            "{:<10} {:<22} {:>6} {:>14} {:>14}",
            "backend", "task", "pairs", "train call s", "best val acc"
        );
        for (id, pairs, lr, scale) in [
            (
                "CartPole-v1",
                125,
                1e-4,
                OutputScale::Sigmoid { min: 0.0, max: 1.0 },
            ),
            (
                "HalfCheetah-v4",
                250,
                3e-5,
                OutputScale::Sigmoid {
                    min: -10.0,
                    max: 10.0,
                },
            ),
        ] {
            let mut env = make(id).unwrap();
            let space = env.action_space().clone();
            let obs_dim = env.observation_space().flat_dim();
            let mut rng = StdRng::seed_from_u64(0);
            let mut policy = |_: &[f64]| -> Action { space.sample(&mut rng) };
            let mut teacher_rng = StdRng::seed_from_u64(1);
            let teacher = TeacherConfig::paper(0.0);
            let labelled: Vec<_> = (0..pairs)
                .filter_map(|s| {
                    let (a, b) = collect_pair(&mut *env, s, 50, &mut policy);
                    teacher.label(a, b, &mut teacher_rng)
                })
                .collect();
            let enc = ActionEncoding::from_space(&space);
            let mut tr = RewardTrainer::new(
                &RewardModelConfig::paper(scale),
                TrainConfig::paper(lr),
                &pbrl_reward::Method::default(),
                obs_dim,
                enc,
                &device,
                StdRng::seed_from_u64(0),
            )
            .unwrap();
            let start = Instant::now();
            let report = tr.train(&labelled).unwrap();
            println!(
                "{backend:<10} {id:<22} {pairs:>6} {:>14.2} {:>14.3}",
                start.elapsed().as_secs_f64(),
                report.best_val_accuracy
            );
        }
    }
}
