//! Where PPO's reward comes from, and the storage of one rollout.

use pbrl_envs::Action;

/// r̂ of a rollout: (observations row-major `n × obs_dim`, actions) → `n` rewards.
pub type LearnedReward<'a> = &'a mut dyn FnMut(&[f32], &[Action]) -> Vec<f32>;

/// The reward PPO is trained on. Whatever it is, the episode statistics record the
/// environment's own return.
pub enum RewardSource<'a> {
    /// The environment's reward (the task-reward baseline).
    Env,
    /// A learned reward r̂(s_t, a_t) of the observation *before* each step and its action:
    /// called once per rollout with every observation (row-major, `n × obs_dim`) and the `n`
    /// actions; returns `n` rewards.
    Learned(LearnedReward<'a>),
}

impl std::fmt::Debug for RewardSource<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RewardSource::Env => "RewardSource::Env",
            RewardSource::Learned(_) => "RewardSource::Learned",
        })
    }
}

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
