//! Evaluation: N episodes of the policy on the environments' own reward, in lockstep.

use crate::agent::HostAgent;
use pbrl_envs::{Action, Env, EpisodeBatch};
use rand::Rng;

pub use pbrl_learner::EvalStats;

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
