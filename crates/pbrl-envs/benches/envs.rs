//! `cargo xtask bench envs`: environment steps per second for every registered task, with
//! uniformly random actions drawn in advance (so only the environment is timed).
//!
//! - "rollout": the registered env (time limit included), reset at each episode's end.
//! - For the MuJoCo tasks, "env step" (the unwrapped env, stepped on without resets) against
//!   "simulator" (only the MuJoCo calls that step makes: `mj_step` × frame_skip and
//!   `mj_rnePostConstraint`), whose ratio is our overhead over the simulator; and the raw
//!   `mj_step` rate of the same model.

use pbrl_envs::mujoco::{MujocoEnv, MujocoTask};
use pbrl_envs::{Action, Env, registry};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::{Duration, Instant};

/// Runs `f` over `actions` (cycled) for at least `budget`; returns seconds per call.
fn time_per_call(actions: &[Action], budget: Duration, mut f: impl FnMut(&Action)) -> (f64, u64) {
    // Warm up caches and branch predictors.
    for a in actions.iter().take(1000) {
        f(a);
    }
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed() < budget {
        for a in actions {
            f(a);
        }
        n += actions.len() as u64;
    }
    (start.elapsed().as_secs_f64() / n as f64, n)
}

fn row(name: &str, what: &str, secs: f64, n: u64) {
    println!(
        "{name:<22} {what:<26} {:>12.0} {:>10.3} {n:>12}",
        1.0 / secs,
        secs * 1e6
    );
}

fn main() {
    // `cargo bench` passes `--bench`; the test command's `cargo test --all-targets` runs this
    // target without it, to build it only (pbrl-nn's `bench_args::measuring`, below this crate).
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let ms = std::env::var("PBRL_BENCH_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500);
    let budget = Duration::from_millis(ms);
    println!(
        "{:<22} {:<26} {:>12} {:>10} {:>12}",
        "task", "measure", "per second", "µs each", "calls timed"
    );
    for spec in registry::specs() {
        let mut env = registry::make(spec.id).expect("registered id");
        let mut rng = StdRng::seed_from_u64(0);
        let actions: Vec<Action> = (0..10_000)
            .map(|_| env.action_space().sample(&mut rng))
            .collect();
        env.reset(Some(0));
        let (secs, n) = time_per_call(&actions, budget, |a| {
            if env.step(a).done() {
                env.reset(None);
            }
        });
        row(spec.id, "rollout (with resets)", secs, n);

        let task = match spec.id {
            "InvertedPendulum-v4" => MujocoTask::InvertedPendulum,
            "HalfCheetah-v4" => MujocoTask::HalfCheetah,
            _ => continue,
        };
        let mut raw = MujocoEnv::new(task).expect("model loads");
        raw.reset(Some(0));
        let (env_secs, n) = time_per_call(&actions, budget, |a| {
            raw.step(a);
        });
        row(spec.id, "env step (no resets)", env_secs, n);
        raw.reset(Some(0));
        let ctrls: Vec<Vec<f64>> = actions
            .iter()
            .map(|a| match a {
                Action::Continuous(v) => v.clone(),
                Action::Discrete(_) => unreachable!(),
            })
            .collect();
        let mut i = 0;
        let (sim_secs, n) = time_per_call(&actions, budget, |_| {
            raw.simulate(&ctrls[i % ctrls.len()]);
            i += 1;
        });
        row(
            spec.id,
            &format!("simulator ({}× mj_step+rne)", raw.frame_skip()),
            sim_secs,
            n,
        );
        println!(
            "{:<22} {:<26} {:>11.1}%",
            spec.id,
            "overhead over simulator",
            100.0 * (env_secs / sim_secs - 1.0)
        );
        let (step_secs, n) = time_per_call(&actions, budget, |_| raw.raw_mj_step());
        row(spec.id, "raw mj_step", step_secs, n);
    }
}
