//! `cargo xtask bench envs`: environment steps per second for every registered task, with
//! uniformly random actions drawn in advance (so only the environment is timed), resetting at
//! the end of each episode as a rollout does.

use pbrl_envs::{Action, Env, registry};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::{Duration, Instant};

/// Steps `env` with `actions` (cycled) for at least `budget`; returns steps per second.
fn steps_per_second(env: &mut dyn Env, actions: &[Action], budget: Duration) -> (f64, u64) {
    env.reset(Some(0));
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed() < budget {
        for a in actions {
            let s = env.step(a);
            if s.done() {
                env.reset(None);
            }
        }
        steps += actions.len() as u64;
    }
    (steps as f64 / start.elapsed().as_secs_f64(), steps)
}

fn main() {
    let budget = Duration::from_millis(
        std::env::var("PBRL_BENCH_MS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1500),
    );
    println!(
        "{:<22} {:>14} {:>10} {:>12}",
        "task", "steps/s", "µs/step", "steps timed"
    );
    for spec in registry::specs() {
        let mut env = registry::make(spec.id).expect("registered id");
        let mut rng = StdRng::seed_from_u64(0);
        let actions: Vec<Action> = (0..10_000)
            .map(|_| env.action_space().sample(&mut rng))
            .collect();
        let (sps, n) = steps_per_second(&mut *env, &actions, budget);
        println!(
            "{:<22} {:>14.0} {:>10.3} {:>12}",
            spec.id,
            sps,
            1e6 / sps,
            n
        );
    }
}
