//! The storage of one rollout (where its reward comes from is [`pbrl_learner::RewardSource`],
//! re-exported here).

use pbrl_envs::Action;

pub use pbrl_learner::{LearnedReward, RewardSource};

/// `num_steps × num_envs` transitions, index `t * num_envs + e`.
#[derive(Debug, Clone, Default)]
pub struct Rollout {
    pub obs: Vec<f32>,
    pub actions: Vec<Action>,
    pub logprobs: Vec<f32>,
    pub values: Vec<f32>,
    /// The environment's rewards of the steps.
    pub env_rewards: Vec<f32>,
    /// CleanRL's `dones`: the episode ended before this step.
    pub dones: Vec<f32>,
    /// V(final observation) of a step that truncated its episode, when bootstrapping those.
    pub truncation_values: Vec<Option<f32>>,
}

impl Rollout {
    /// Actions as floats, `n × width` (an index is one float).
    pub fn action_floats(&self) -> Vec<f32> {
        let mut out = Vec::new();
        for a in &self.actions {
            match a {
                Action::Discrete(i) => out.push(*i as f32),
                Action::Continuous(v) => out.extend(v.iter().map(|&x| x as f32)),
            }
        }
        out
    }
}
