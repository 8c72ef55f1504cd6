//! CI's short training run: PPO must clearly beat a random policy on CartPole-v1.

use pbrl_envs::wrappers::RecordEpisodeStatistics;
use pbrl_envs::{Env, make};
use pbrl_ppo::{Ppo, PpoConfig, RewardSource, evaluate};
use rand::SeedableRng;
use rand::rngs::StdRng;

fn envs(n: usize) -> Vec<Box<dyn Env>> {
    (0..n)
        .map(|_| {
            Box::new(RecordEpisodeStatistics::new(make("CartPole-v1").unwrap())) as Box<dyn Env>
        })
        .collect()
}

#[test]
fn cartpole_training_clearly_beats_random() {
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let cfg = PpoConfig::cleanrl_discrete();
    let iterations = 60; // 60 × 512 = 30,720 steps
    let mut ppo = Ppo::new(
        cfg.clone(),
        envs(cfg.num_envs),
        1,
        StdRng::seed_from_u64(1),
        &device,
    )
    .unwrap();
    let mut first = Vec::new();
    let mut last = Vec::new();
    ppo.train(
        1..iterations + 1,
        iterations,
        &mut RewardSource::Env,
        |_, k, log| {
            let rets = log.episodes.iter().map(|e| e.0);
            if k <= 3 {
                first.extend(rets);
            } else if k > iterations - 10 {
                last.extend(rets);
            }
        },
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let eval = evaluate(
        ppo.host_agent(),
        envs(10),
        &(0..10).map(|s| Some(100 + s)).collect::<Vec<_>>(),
        false,
        &mut StdRng::seed_from_u64(0),
    );
    eprintln!(
        "first {:.1}, last {:.1}, eval {:.1}",
        mean(&first),
        mean(&last),
        eval.mean
    );
    // A uniformly random policy averages about 22 on CartPole-v1.
    assert!(
        mean(&first) < 40.0,
        "the start is not random-like: {}",
        mean(&first)
    );
    assert!(
        mean(&last) > 100.0 && eval.mean > 100.0,
        "no clear learning: last {} eval {}",
        mean(&last),
        eval.mean
    );
}
