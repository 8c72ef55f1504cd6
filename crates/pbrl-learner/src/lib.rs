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

/// What a learned reward paid on a learner's own transitions, against the environment's reward
/// on the same transitions: running sums, so that one outer iteration's rollouts add up
/// ([`RewardSums::merge`]). Sums in f64 of float32 values: a million transitions lose no digit
/// that the summary's six significant ones show.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RewardSums {
    pub n: usize,
    pub positive: usize,
    sum: f64,
    sum_sq: f64,
    sum_true: f64,
    sum_true_sq: f64,
    sum_cross: f64,
}

impl RewardSums {
    /// The sums of `learned` (what the learner was handed) against `true_reward`, step by step.
    pub fn of(learned: &[f32], true_reward: &[f32]) -> Self {
        assert_eq!(learned.len(), true_reward.len(), "one true reward per step");
        let mut s = RewardSums::default();
        for (&r, &t) in learned.iter().zip(true_reward) {
            let (r, t) = (f64::from(r), f64::from(t));
            s.n += 1;
            s.positive += usize::from(r > 0.0);
            s.sum += r;
            s.sum_sq += r * r;
            s.sum_true += t;
            s.sum_true_sq += t * t;
            s.sum_cross += r * t;
        }
        s
    }

    pub fn merge(&mut self, o: &RewardSums) {
        self.n += o.n;
        self.positive += o.positive;
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        self.sum_true += o.sum_true;
        self.sum_true_sq += o.sum_true_sq;
        self.sum_cross += o.sum_cross;
    }

    /// Mean, population standard deviation, share of steps with r̂ > 0, and Pearson's
    /// correlation with the true reward (NaN where either side does not vary or n = 0).
    pub fn summary(&self) -> RewardSummary {
        let n = self.n as f64;
        let mean = self.sum / n;
        let var = (self.sum_sq / n - mean * mean).max(0.0);
        let mean_t = self.sum_true / n;
        let var_t = (self.sum_true_sq / n - mean_t * mean_t).max(0.0);
        let cov = self.sum_cross / n - mean * mean_t;
        let pearson = if var > 0.0 && var_t > 0.0 {
            (cov / (var * var_t).sqrt()).clamp(-1.0, 1.0)
        } else {
            f64::NAN
        };
        RewardSummary {
            steps: self.n,
            reward_mean: mean,
            reward_std: var.sqrt(),
            share_positive: self.positive as f64 / n,
            pearson_true: pearson,
            true_mean: mean_t,
        }
    }
}

/// The columns of a cell's `reward.csv` after its keys (see [`RewardSums::summary`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RewardSummary {
    pub steps: usize,
    pub reward_mean: f64,
    pub reward_std: f64,
    pub share_positive: f64,
    pub pearson_true: f64,
    /// The true reward's mean on the same steps.
    pub true_mean: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reward_sums_summarise_as_two_pass_formulas_do_and_add_up() {
        let r = [0.5f32, -1.0, 2.0, 0.25, 3.0];
        let t = [1.0f32, -2.0, 3.5, 0.0, 4.0];
        let s = RewardSums::of(&r, &t).summary();
        let n = 5.0;
        let (mr, mt) = (
            r.iter().map(|&x| f64::from(x)).sum::<f64>() / n,
            t.iter().map(|&x| f64::from(x)).sum::<f64>() / n,
        );
        let sr = (r.iter().map(|&x| (f64::from(x) - mr).powi(2)).sum::<f64>() / n).sqrt();
        let st = (t.iter().map(|&x| (f64::from(x) - mt).powi(2)).sum::<f64>() / n).sqrt();
        let cov = r
            .iter()
            .zip(&t)
            .map(|(&a, &b)| (f64::from(a) - mr) * (f64::from(b) - mt))
            .sum::<f64>()
            / n;
        assert!((s.reward_mean - mr).abs() < 1e-12);
        assert!((s.reward_std - sr).abs() < 1e-12);
        assert!((s.pearson_true - cov / (sr * st)).abs() < 1e-12);
        assert_eq!(s.share_positive, 0.8);
        let mut a = RewardSums::of(&r[..2], &t[..2]);
        a.merge(&RewardSums::of(&r[2..], &t[2..]));
        assert_eq!(a, RewardSums::of(&r, &t));
        // A constant reward has no correlation.
        assert!(
            RewardSums::of(&[1.0; 3], &t[..3])
                .summary()
                .pearson_true
                .is_nan()
        );
    }
}
