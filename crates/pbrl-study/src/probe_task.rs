//! `pbrl probe-task TASK`: whether a task's segment pairs can test preferences at all, known
//! before a study is run. For pairs collected the way a study collects them (both segments from
//! the same `reset(seed)`, the task's segment length), by a uniformly random policy and by a
//! policy trained at published settings (`pbrl_ppo::published`), it measures:
//! - the share of tied pairs (equal true returns: the teacher has nothing to say);
//! - quantiles of |ΔR|, the true return difference;
//! - the share of pairs decided only by an episode ending inside a segment: the returns differ,
//!   but agree on the steps both segments have (CartPole's +1 per step: every untied pair);
//! - whether the true reward is a constant on every step but an episode's last (then a constant
//!   reward is the task reward up to a factor, and PPO on it needs no preference at all).

use crate::probe::Spread;
use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use pbrl_envs::{Env, make};
use pbrl_ppo::published::{Published, published};
use pbrl_reward::{Segment, collect_pair};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::fmt::Write as _;

/// What the pairs of one policy show.
#[derive(Debug, Clone, PartialEq)]
pub struct PairStats {
    pub pairs: usize,
    /// Pairs with exactly equal true returns.
    pub tied: f64,
    /// |ΔR| at the 10th, 50th and 90th percentile (nearest rank) and its maximum.
    pub abs_dr: [f64; 4],
    /// Untied pairs whose returns agree over the steps both segments have.
    pub end_only: f64,
    /// Pairs with at least one segment cut short by an episode's end.
    pub ended: f64,
}

/// Whether the true reward is one value on every step but an episode's last.
#[derive(Debug, Clone, PartialEq)]
pub enum StepReward {
    Constant {
        value: f64,
        /// The distinct values paid on an episode's last step, when not `value`.
        last: Vec<f64>,
    },
    Varies {
        /// Distinct values seen (on steps other than an episode's last), capped at 1 000.
        distinct: usize,
    },
}

/// The pairs of the policy trained at published settings.
#[derive(Debug, Clone)]
pub struct TrainedProbe {
    pub stats: PairStats,
    /// The trained agent's score, as its source reads it.
    pub score: f64,
    /// Environment steps trained.
    pub steps: usize,
    pub published: &'static Published,
}

/// One task's probe.
#[derive(Debug, Clone)]
pub struct TaskProbe {
    pub id: String,
    pub segment_len: usize,
    pub random: PairStats,
    /// The trained policy's pairs and its score, with what was trained.
    pub trained: Option<TrainedProbe>,
    pub step_reward: StepReward,
}

fn stats(pairs: &[(Segment, Segment)]) -> PairStats {
    let n = pairs.len().max(1) as f64;
    let abs = Spread::of_f64(
        pairs
            .iter()
            .map(|(a, b)| (a.ret() - b.ret()).abs())
            .collect(),
    )
    .expect("a probe has pairs");
    let end_only = pairs
        .iter()
        .filter(|(a, b)| {
            let common = a.len().min(b.len());
            let part = |s: &Segment| s.rewards[..common].iter().sum::<f64>();
            a.ret() != b.ret() && part(a) == part(b)
        })
        .count();
    PairStats {
        pairs: pairs.len(),
        tied: pairs.iter().filter(|(a, b)| a.ret() == b.ret()).count() as f64 / n,
        abs_dr: [abs.q10, abs.median, abs.q90, abs.max],
        end_only: end_only as f64 / n,
        ended: pairs.iter().filter(|(a, b)| a.ended || b.ended).count() as f64 / n,
    }
}

fn step_reward<'a>(segments: impl Iterator<Item = &'a Segment>) -> StepReward {
    let mut inner: Vec<f64> = Vec::new();
    let mut last: Vec<f64> = Vec::new();
    for s in segments {
        let n = s.rewards.len();
        for (t, &r) in s.rewards.iter().enumerate() {
            let bucket = if s.ended && t + 1 == n {
                &mut last
            } else {
                &mut inner
            };
            if !bucket.contains(&r) && bucket.len() < 1000 {
                bucket.push(r);
            }
        }
    }
    match inner.as_slice() {
        [value] => StepReward::Constant {
            value: *value,
            last: last.into_iter().filter(|r| r != value).collect(),
        },
        _ => StepReward::Varies {
            distinct: inner.len(),
        },
    }
}

/// `n` pairs from reset seeds `seed`, `seed + 1`, …, both segments of a pair from the same seed.
fn pairs_of(
    env: &mut dyn Env,
    n: usize,
    seed: u64,
    len: usize,
    policy: &mut dyn FnMut(&[f64]) -> pbrl_envs::Action,
) -> Vec<(Segment, Segment)> {
    (0..n as u64)
        .map(|k| collect_pair(env, seed + k, len, policy))
        .collect()
}

/// Probes `id` with `n_pairs` pairs per policy of `segment_len` steps; with `train_steps`, also
/// trains the published PPO for that many steps (its budget when `Some(None)`).
pub fn probe_task(
    id: &str,
    segment_len: usize,
    n_pairs: usize,
    seed: u64,
    train_steps: Option<Option<usize>>,
    device: &Device,
    progress: &mut dyn FnMut(&str),
) -> Result<TaskProbe> {
    if n_pairs == 0 || segment_len == 0 {
        bail!("--pairs and the segment length must be positive");
    }
    let mut env = make(id)?;
    let space = env.action_space().clone();
    let mut rng = StdRng::seed_from_u64(seed);
    let random = pairs_of(&mut *env, n_pairs, seed, segment_len, &mut |_| {
        space.sample(&mut rng)
    });
    let mut segments: Vec<Segment> = random
        .iter()
        .flat_map(|(a, b)| [a.clone(), b.clone()])
        .collect();
    let trained = match train_steps {
        None => None,
        Some(steps) => {
            let p = published(id).with_context(|| {
                format!("{id} has no published PPO settings to train with (use --no-train)")
            })?;
            let steps = steps.unwrap_or(p.steps);
            progress(&format!(
                "{id}: training PPO at published settings for {steps} steps ({})",
                p.source
            ));
            let start = std::time::Instant::now();
            let t = p.train(steps, seed, device);
            let score = p.score(&t, seed);
            progress(&format!(
                "{id}: trained in {:.0} s, score {score:.1} (threshold {})",
                start.elapsed().as_secs_f64(),
                p.threshold
            ));
            let mut env = p.policy_env(t.rms.as_ref());
            let agent = t.ppo.host_agent().clone();
            let mut rng = StdRng::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15);
            let pairs = pairs_of(
                &mut *env,
                n_pairs,
                seed + 1_000_000,
                segment_len,
                &mut |obs| {
                    let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
                    agent.action(&o, false, &mut rng)
                },
            );
            segments.extend(pairs.iter().flat_map(|(a, b)| [a.clone(), b.clone()]));
            Some(TrainedProbe {
                stats: stats(&pairs),
                score,
                steps,
                published: p,
            })
        }
    };
    Ok(TaskProbe {
        id: id.to_string(),
        segment_len,
        random: stats(&random),
        trained,
        step_reward: step_reward(segments.iter()),
    })
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

fn quantiles(q: &[f64; 4]) -> String {
    format!("{:.3} / {:.3} / {:.3} / {:.3}", q[0], q[1], q[2], q[3])
}

/// The probes as one Markdown table, a row per task and policy, and a verdict per task.
pub fn probe_table(probes: &[TaskProbe]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "| task | policy | pairs | tied | \\|ΔR\\| q10 / median / q90 / max | decided only by an episode end | a segment ended | reward per step |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for p in probes {
        let reward = match &p.step_reward {
            StepReward::Constant { value, last } if last.is_empty() => {
                format!("constant {value}")
            }
            StepReward::Constant { value, last } => format!(
                "constant {value} (last step {})",
                last.iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            StepReward::Varies { distinct } if *distinct >= 1000 => {
                "varies (≥ 1000 values)".to_string()
            }
            StepReward::Varies { distinct } => format!("varies ({distinct} values)"),
        };
        let mut row = |policy: String, st: &PairStats| {
            let _ = writeln!(
                s,
                "| {} | {policy} | {} | {} | {} | {} | {} | {reward} |",
                p.id,
                st.pairs,
                pct(st.tied),
                quantiles(&st.abs_dr),
                pct(st.end_only),
                pct(st.ended),
            );
        };
        row("random".into(), &p.random);
        if let Some(t) = &p.trained {
            row(
                format!("trained ({} steps, score {:.1})", t.steps, t.score),
                &t.stats,
            );
        }
    }
    let _ = writeln!(s);
    for p in probes {
        let _ = writeln!(s, "- **{}**: {}", p.id, verdict(p));
    }
    s
}

/// Whether the task's pairs test preferences, in words.
pub fn verdict(p: &TaskProbe) -> String {
    let all: Vec<&PairStats> = std::iter::once(&p.random)
        .chain(p.trained.as_ref().map(|t| &t.stats))
        .collect();
    let end_only = all.iter().map(|s| s.end_only).fold(0.0, f64::max);
    let tied = all.iter().map(|s| s.tied).fold(0.0, f64::max);
    match &p.step_reward {
        StepReward::Constant { value, .. } => format!(
            "the reward is the constant {value} on every step but an episode's last: a constant \
             reward is the task reward up to a factor, and a pair's returns differ only where an \
             episode ends inside a segment (up to {} of pairs; up to {} tied); preferences add \
             nothing a constant reward does not give",
            pct(end_only),
            pct(tied)
        ),
        StepReward::Varies { .. } => format!(
            "the reward varies per step: at most {} of pairs are tied and at most {} are decided \
             only by an episode end; its pairs test preferences",
            pct(tied),
            pct(end_only)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pbrl_envs::Action;

    fn seg(rewards: &[f64], ended: bool) -> Segment {
        Segment {
            obs: vec![vec![0.0]; rewards.len()],
            actions: vec![Action::Discrete(0); rewards.len()],
            rewards: rewards.to_vec(),
            final_obs: vec![0.0],
            ended,
            states: Vec::new(),
        }
    }

    #[test]
    fn pairs_decided_only_by_an_end_are_told_from_dense_differences() {
        let pairs = vec![
            // CartPole-like: one segment falls after 3 steps.
            (seg(&[1.0; 5], false), seg(&[1.0; 3], true)),
            // Tied.
            (seg(&[1.0; 5], false), seg(&[1.0; 5], false)),
            // Dense: differ on the common steps.
            (seg(&[0.5, -0.2, 0.1], false), seg(&[0.4, 0.3, 0.1], false)),
            // Both: differ on the common part and in length.
            (seg(&[0.5, 1.0, 1.0], false), seg(&[1.0], true)),
        ];
        let st = stats(&pairs);
        assert_eq!(st.pairs, 4);
        assert_eq!(st.tied, 0.25);
        assert_eq!(st.end_only, 0.25);
        assert_eq!(st.ended, 0.5);
        assert_eq!(st.abs_dr[3], 2.0);
    }

    #[test]
    fn a_reward_constant_but_on_the_last_step_is_constant() {
        let a = seg(&[-1.0, -1.0, 0.0], true);
        let b = seg(&[-1.0, -1.0], false);
        assert_eq!(
            step_reward([&a, &b].into_iter()),
            StepReward::Constant {
                value: -1.0,
                last: vec![0.0]
            }
        );
        let c = seg(&[-1.0, -0.5], false);
        assert_eq!(
            step_reward([&a, &c].into_iter()),
            StepReward::Varies { distinct: 2 }
        );
    }

    #[test]
    fn cartpole_tests_nothing_and_pendulum_tests_preferences() {
        let device = pbrl_nn::select_device(None).unwrap().0;
        let cart = probe_task("CartPole-v1", 50, 60, 0, None, &device, &mut |_| {}).unwrap();
        assert!(matches!(
            cart.step_reward,
            StepReward::Constant { value: 1.0, .. }
        ));
        assert!(
            cart.random.end_only + cart.random.tied > 0.999,
            "{:?}",
            cart.random
        );
        let pend = probe_task("Pendulum-v1", 50, 60, 0, None, &device, &mut |_| {}).unwrap();
        assert!(matches!(pend.step_reward, StepReward::Varies { .. }));
        assert_eq!((pend.random.tied, pend.random.end_only), (0.0, 0.0));
        assert!(verdict(&pend).contains("test preferences"));
        assert!(verdict(&cart).contains("add nothing"));
        // The trained path, with a budget of one PPO iteration.
        let trained = probe_task(
            "CartPole-v1",
            50,
            20,
            1,
            Some(Some(512)),
            &device,
            &mut |_| {},
        )
        .unwrap();
        let table = probe_table(std::slice::from_ref(&trained));
        let t = trained.trained.expect("trained");
        assert_eq!(
            (t.stats.pairs, t.published.id, t.steps),
            (20, "CartPole-v1", 512)
        );
        assert!(t.score.is_finite() && t.score > 0.0);
        assert!(
            table.contains("| CartPole-v1 | trained (512 steps"),
            "{table}"
        );
    }
}
