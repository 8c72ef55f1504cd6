//! Evaluation: N episodes of the policy on the environments' own reward, in lockstep.

use crate::agent::HostAgent;
use pbrl_envs::{Action, Env, EpisodeBatch};
use rand::Rng;
use serde::Serialize;

/// Returns of the evaluation episodes and their summary (std as NumPy's, population).
#[derive(Debug, Clone, Serialize)]
pub struct EvalStats {
    pub returns: Vec<f64>,
    pub lengths: Vec<usize>,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

impl EvalStats {
    pub fn from_returns(returns: Vec<f64>, lengths: Vec<usize>) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        let min = returns.iter().copied().fold(f64::INFINITY, f64::min);
        let max = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        EvalStats {
            returns,
            lengths,
            mean,
            std,
            min,
            max,
        }
    }
}

/// Runs one episode in each of `envs` (reset with `seeds[i]`) together, the policy acting on
/// every running one each step: stochastic, or its mode when `deterministic`.
pub fn evaluate<R: Rng + ?Sized>(
    agent: &HostAgent,
    envs: Vec<Box<dyn Env>>,
    seeds: &[Option<u64>],
    deterministic: bool,
    rng: &mut R,
) -> EvalStats {
    let mut batch = EpisodeBatch::new(envs, seeds);
    let idle = Action::Discrete(0);
    let mut rows = Vec::new();
    while !batch.all_done() {
        // The running episodes' observations as one batch through the actor, then an action
        // for each in turn (the same values and draws as acting on one at a time).
        rows.clear();
        for (o, _) in batch.obs().iter().zip(batch.active()).filter(|(_, a)| **a) {
            rows.extend(o.iter().map(|&x| x as f32));
        }
        let out = agent.actor_out(&rows);
        let mut outs = out.chunks_exact(agent.actor_outputs());
        let actions: Vec<Action> = batch
            .active()
            .iter()
            .map(|&active| {
                if active {
                    let o = outs.next().expect("one output row per running episode");
                    agent.sample(o, deterministic, rng).0
                } else {
                    idle.clone()
                }
            })
            .collect();
        batch.step(&actions);
    }
    EvalStats::from_returns(batch.returns().to_vec(), batch.lengths().to_vec())
}
