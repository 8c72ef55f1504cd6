//! What every pbrl learner (PPO, SAC) shares, below both so that neither depends on the other:
//! where the reward a learner trains on comes from ([`RewardSource`]), and what an evaluation
//! of its policy reports ([`EvalStats`]).

use pbrl_envs::Action;
use serde::Serialize;

/// r̂ of a rollout: (observations row-major `n × obs_dim`, actions) → `n` rewards.
pub type LearnedReward<'a> = &'a mut dyn FnMut(&[f32], &[Action]) -> Vec<f32>;

/// The reward a learner is trained on. Whatever it is, the episode statistics record the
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

/// Returns of the evaluation episodes and their summary (std as NumPy's, population). It
/// serialises as the summary's columns of the study's curves (`eval_mean`, `eval_std`,
/// `eval_min`, `eval_max`).
#[derive(Debug, Clone, Serialize)]
pub struct EvalStats {
    #[serde(skip)]
    pub returns: Vec<f64>,
    #[serde(skip)]
    pub lengths: Vec<usize>,
    #[serde(rename = "eval_mean")]
    pub mean: f64,
    #[serde(rename = "eval_std")]
    pub std: f64,
    #[serde(rename = "eval_min")]
    pub min: f64,
    #[serde(rename = "eval_max")]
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
