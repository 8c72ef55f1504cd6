//! The floor of a cell: the work its PbRL agent cannot avoid, counted exactly from the task's
//! configuration and a recorded run of the cell, for `cargo xtask bench floor` to price at
//! this machine's measured rates (docs/benchmarks.md, "The floor").
//!
//! Two kinds of work are counted, per phase of [`PhaseTimes`]:
//! - environment steps, to be priced at the simulator's cost per step alone;
//! - the matrix products of every network pass, at the shapes the cell uses them, to be
//!   priced at what the matrix-multiply kernel reaches at exactly those shapes.
//!
//! Everything else a cell does (activations, losses, Adam, gradient clipping, tensor
//! bookkeeping, making environments, sampling actions) is left out: it is what the bench
//! reports as the gap between a measured cell and its floor.

use crate::task::TaskConfig;
use anyhow::{Context, Result};
use pbrl_results::Meta;
use pbrl_results::PhaseTimes;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A matrix product `[m, k] · [k, n]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Product {
    pub m: usize,
    pub k: usize,
    pub n: usize,
}

impl Product {
    /// Floating-point operations: one multiply and one add per term.
    pub fn flops(self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// How many times each product is computed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Products(pub BTreeMap<Product, u64>);

impl Products {
    fn add(&mut self, p: Product, times: u64) {
        if times > 0 && p.m * p.k * p.n > 0 {
            *self.0.entry(p).or_default() += times;
        }
    }

    /// `times` forward passes of an MLP with layer sizes `sizes` on `rows` rows.
    pub fn forward(&mut self, sizes: &[usize], rows: usize, times: u64) {
        for w in sizes.windows(2) {
            self.add(
                Product {
                    m: rows,
                    k: w[0],
                    n: w[1],
                },
                times,
            );
        }
    }

    /// `times` backward passes: every layer's weight gradient `xᵀ · δ` and the input gradient
    /// `δ · Wᵀ` of every layer but the first (nothing needs the gradient of the input).
    pub fn backward(&mut self, sizes: &[usize], rows: usize, times: u64) {
        for (i, w) in sizes.windows(2).enumerate() {
            self.add(
                Product {
                    m: w[0],
                    k: rows,
                    n: w[1],
                },
                times,
            );
            if i > 0 {
                self.add(
                    Product {
                        m: rows,
                        k: w[1],
                        n: w[0],
                    },
                    times,
                );
            }
        }
    }

    pub fn flops(&self) -> f64 {
        self.0.iter().map(|(p, &t)| p.flops() * t as f64).sum()
    }

    /// Seconds at `secs_per_product`.
    pub fn price(&self, secs_per_product: &dyn Fn(Product) -> f64) -> f64 {
        self.0
            .iter()
            .map(|(&p, &t)| secs_per_product(p) * t as f64)
            .sum()
    }
}

/// The phases of [`PhaseTimes`], in its order.
pub const PHASES: [&str; 5] = [
    "pair collection",
    "reward training",
    "rollout",
    "PPO update",
    "evaluation",
];

/// One phase's work.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhaseWork {
    pub env_steps: u64,
    pub products: Products,
}

/// [`PhaseTimes`] as an array in [`PHASES`] order.
pub fn phase_secs(t: &PhaseTimes) -> [f64; 5] {
    [
        t.pair_collection,
        t.reward_training,
        t.rollout,
        t.update,
        t.evaluation,
    ]
}

/// What one PPO iteration of the PbRL agent did.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationWork {
    pub gradient_steps: usize,
    pub eval_steps: usize,
}

/// One outer iteration's preference round.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundWork {
    pub pair_steps: usize,
    pub train_pairs: usize,
    pub val_pairs: usize,
}

/// What a recorded cell says about its PbRL agent: the work that depends on the run (episode
/// lengths, labelled pairs) and the measured seconds per phase.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub rounds: Vec<RoundWork>,
    pub iterations: Vec<IterationWork>,
    pub times: PhaseTimes,
}

#[derive(Deserialize)]
struct PpoCsvRow {
    agent: String,
    gradient_steps: usize,
}

#[derive(Deserialize)]
struct TimingCsvRow {
    agent: String,
    /// Environment steps the evaluation simulated (its episodes' lengths).
    eval_steps: usize,
}

#[derive(Deserialize)]
struct OuterCsvRow {
    train_pairs: usize,
    val_pairs: usize,
}

impl Recorded {
    /// Reads the complete cell in `dir` (its `ppo.csv`, `outer.csv`, `timing.csv` and
    /// `meta.json`, written by a version that records evaluation and pair steps).
    pub fn read(dir: &Path) -> Result<Self> {
        anyhow::ensure!(
            crate::cell_dir::is_done(dir),
            "{} is not a complete cell",
            dir.display()
        );
        let meta_path = dir.join("meta.json");
        let meta: Meta = serde_json::from_str(
            &std::fs::read_to_string(&meta_path)
                .with_context(|| format!("cannot read {}", meta_path.display()))?,
        )
        .with_context(|| format!("{}: malformed", meta_path.display()))?;
        let outer: Vec<OuterCsvRow> = pbrl_results::read_csv(&dir.join("outer.csv"))?;
        anyhow::ensure!(
            outer.len() == meta.outer.len(),
            "{}: outer.csv and meta.json disagree on the outer iterations",
            dir.display()
        );
        let rounds = outer
            .iter()
            .zip(&meta.outer)
            .map(|(o, m)| RoundWork {
                pair_steps: m.pair_steps,
                train_pairs: o.train_pairs,
                val_pairs: o.val_pairs,
            })
            .collect();
        let ppo: Vec<PpoCsvRow> = pbrl_results::read_csv(&dir.join("ppo.csv"))?;
        let timing: Vec<TimingCsvRow> = pbrl_results::read_csv(&dir.join("timing.csv"))?;
        let iterations: Vec<IterationWork> = ppo
            .iter()
            .filter(|r| r.agent == "pbrl")
            .zip(timing.iter().filter(|r| r.agent == "pbrl"))
            .map(|(p, t)| IterationWork {
                gradient_steps: p.gradient_steps,
                eval_steps: t.eval_steps,
            })
            .collect();
        Ok(Recorded {
            rounds,
            iterations,
            times: meta.pbrl,
        })
    }
}

/// The network shapes of a task's cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Shapes {
    pub actor: Vec<usize>,
    pub critic: Vec<usize>,
    pub reward: Vec<usize>,
}

impl Shapes {
    /// `obs_dim` observations, `actor_outputs` logits or means, and `action_width` inputs of
    /// the reward model for an action (one-hot width or action dimension).
    pub fn of(
        task: &TaskConfig,
        obs_dim: usize,
        actor_outputs: usize,
        action_width: usize,
    ) -> Self {
        let mlp = |input: usize, hidden: &[usize], out: usize| {
            let mut s = vec![input];
            s.extend_from_slice(hidden);
            s.push(out);
            s
        };
        Shapes {
            actor: mlp(obs_dim, &task.ppo.hidden, actor_outputs),
            critic: mlp(obs_dim, &task.ppo.hidden, 1),
            reward: mlp(obs_dim + action_width, &task.reward_model.hidden, 1),
        }
    }
}

/// The PbRL agent's work by phase ([`PHASES`] order), as the cell computes it:
/// - pair collection: the segments' steps; the actor on one row per step from the second
///   round on (the first acts at random);
/// - reward training, per round and epoch: forward and backward over each minibatch of
///   segments padded to `segment_len` and a forward over the validation pairs; after the
///   last epoch one over the training pairs (the recorded training accuracy); after the
///   epochs, a forward over the validation pairs' segments for the correlation with the true
///   reward (counted padded);
/// - rollout: the steps; actor and critic on one row per step, the critic once more per
///   environment for the bootstrap value, the reward model on the whole rollout at once;
/// - PPO update: forward and backward of actor and critic per gradient step, on a minibatch;
/// - evaluation: the episodes' steps; the actor on the lockstep batch (all the evaluation
///   episodes as one batch per step, counted as full batches).
pub fn agent_work(task: &TaskConfig, shapes: &Shapes, rec: &Recorded) -> [PhaseWork; 5] {
    let mut w: [PhaseWork; 5] = Default::default();
    let rows_per_pair = 2 * task.segment_len;
    for (d, r) in rec.rounds.iter().enumerate() {
        w[0].env_steps += r.pair_steps as u64;
        if d > 0 {
            w[0].products.forward(&shapes.actor, 1, r.pair_steps as u64);
        }
        let p = &mut w[1].products;
        if r.train_pairs > 0 {
            let b = task.reward_train.batch_size;
            let (full, last) = (r.train_pairs / b, r.train_pairs % b);
            let epochs = task.reward_train.epochs as u64;
            for (pairs, count) in [(b, full as u64), (last, u64::from(last > 0))] {
                p.forward(&shapes.reward, pairs * rows_per_pair, count * epochs);
                p.backward(&shapes.reward, pairs * rows_per_pair, count * epochs);
            }
            p.forward(&shapes.reward, r.val_pairs * rows_per_pair, epochs);
            p.forward(&shapes.reward, r.train_pairs * rows_per_pair, 1);
            p.forward(&shapes.reward, r.val_pairs * rows_per_pair, 1);
        }
    }
    let (steps, envs) = (task.ppo.batch_size(), task.ppo.num_envs);
    for it in &rec.iterations {
        w[2].env_steps += steps as u64;
        w[2].products.forward(&shapes.actor, 1, steps as u64);
        w[2].products
            .forward(&shapes.critic, 1, (steps + envs) as u64);
        w[2].products.forward(&shapes.reward, steps, 1);
        let mb = task.ppo.minibatch_size();
        for net in [&shapes.actor, &shapes.critic] {
            w[3].products.forward(net, mb, it.gradient_steps as u64);
            w[3].products.backward(net, mb, it.gradient_steps as u64);
        }
        w[4].env_steps += it.eval_steps as u64;
        let batch = task.eval_episodes.max(1);
        w[4].products
            .forward(&shapes.actor, batch, it.eval_steps.div_ceil(batch) as u64);
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gradient_step_counts_forward_weight_and_input_gradients() {
        let mut p = Products::default();
        p.forward(&[4, 8, 2], 16, 1);
        p.backward(&[4, 8, 2], 16, 1);
        // forward 16·4·8 + 16·8·2; weight gradients 4·16·8 + 8·16·2; input gradient of the
        // second layer only, 16·2·8.
        let macs = 16 * 4 * 8 + 16 * 8 * 2 + 4 * 16 * 8 + 8 * 16 * 2 + 16 * 2 * 8;
        assert_eq!(p.flops(), 2.0 * macs as f64);
        assert_eq!(p.0.len(), 5);
    }

    #[test]
    fn a_paper_cell_counts_its_phases() {
        let task = TaskConfig::paper("CartPole-v1").unwrap();
        let shapes = Shapes::of(&task, 4, 2, 2);
        assert_eq!(shapes.reward, vec![6, 256, 256, 256, 1]);
        let rec = Recorded {
            rounds: vec![
                RoundWork {
                    pair_steps: 1000,
                    train_pairs: 100,
                    val_pairs: 25,
                },
                RoundWork {
                    pair_steps: 2000,
                    train_pairs: 0,
                    val_pairs: 0,
                },
            ],
            iterations: vec![IterationWork {
                gradient_steps: 320,
                eval_steps: 1000,
            }],
            times: PhaseTimes::default(),
        };
        let w = agent_work(&task, &shapes, &rec);
        assert_eq!(w[0].env_steps, 3000);
        // The second round's 2000 steps act through the actor (4-128-128-2), one row each.
        let actor_macs = 4 * 128 + 128 * 128 + 128 * 2;
        assert_eq!(w[0].products.flops(), 2.0 * 2000.0 * actor_macs as f64);
        // 100 training pairs in batches of 32: three full batches and one of 4, 9 epochs.
        let full = Product {
            m: 3200,
            k: 6,
            n: 256,
        };
        let last = Product {
            m: 400,
            k: 6,
            n: 256,
        };
        assert_eq!(w[1].products.0[&full], 27);
        assert_eq!(w[1].products.0[&last], 9);
        // The 25 validation pairs after each of the 9 epochs and once for the correlation;
        // the 100 training pairs after the last epoch only.
        let rows = |m| Product { m, k: 6, n: 256 };
        assert_eq!(w[1].products.0[&rows(2500)], 10);
        assert_eq!(w[1].products.0[&rows(10000)], 1);
        assert_eq!(w[2].env_steps, 2048);
        assert_eq!(w[4].env_steps, 1000);
        // 1000 evaluation steps as batches of 20.
        let eval = Product {
            m: 20,
            k: 4,
            n: 128,
        };
        assert_eq!(w[4].products.0[&eval], 50);
        // 320 steps × (actor + critic) × 3 layers × (forward + weight gradient) + 2 input
        // gradients each.
        let steps: u64 = w[3].products.0.values().sum();
        assert_eq!(steps, 320 * 2 * (3 * 2 + 2));
    }
}
