//! Every PPO hyper-parameter, with CleanRL's defaults and the paper's values as presets.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// CleanRL's `Args` of `ppo.py` / `ppo_continuous_action.py`, minus what is not PPO's (env id,
/// seed, total steps are the caller's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PpoConfig {
    /// Adam learning rate (annealed linearly to 0 when `anneal_lr`).
    pub learning_rate: f64,
    /// Parallel environments (`SyncVectorEnv`).
    pub num_envs: usize,
    /// Steps per environment per rollout.
    pub num_steps: usize,
    /// Linear learning-rate annealing over the run's iterations.
    pub anneal_lr: bool,
    /// Discount γ.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Minibatches per epoch (minibatch size = num_envs·num_steps / num_minibatches).
    pub num_minibatches: usize,
    /// Passes over the rollout per iteration.
    pub update_epochs: usize,
    /// Advantage normalisation per minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping ε.
    pub clip_coef: f64,
    /// Clipped value loss (the PPO paper's value clipping).
    pub clip_vloss: bool,
    /// Entropy bonus coefficient.
    pub ent_coef: f64,
    /// Value loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip (torch's `clip_grad_norm_`).
    pub max_grad_norm: f64,
    /// Stop the epochs of an iteration once the approximate KL exceeds this.
    pub target_kl: Option<f64>,
    /// Adam ε.
    pub adam_epsilon: f64,
    /// Hidden layer sizes of actor and critic (tanh).
    pub hidden: Vec<usize>,
    /// Orthogonal-init gain of the actor's output layer.
    pub actor_output_gain: f64,
    /// Orthogonal-init gain of the critic's output layer.
    pub critic_output_gain: f64,
    /// Initial log-std of the Gaussian policy (continuous actions).
    pub init_log_std: f64,
    /// CleanRL treats a truncation like a termination (no bootstrap); `true` bootstraps a
    /// truncated episode with the value of its final observation instead.
    pub bootstrap_truncated: bool,
}

#[derive(Debug, Error, PartialEq)]
pub enum ConfigError {
    #[error("ppo.{field}: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
}

impl PpoConfig {
    /// CleanRL `ppo.py` (discrete actions).
    pub fn cleanrl_discrete() -> Self {
        PpoConfig {
            learning_rate: 2.5e-4,
            num_envs: 4,
            num_steps: 128,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            num_minibatches: 4,
            update_epochs: 4,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_epsilon: 1e-5,
            hidden: vec![64, 64],
            actor_output_gain: 0.01,
            critic_output_gain: 1.0,
            init_log_std: 0.0,
            bootstrap_truncated: false,
        }
    }

    /// CleanRL `ppo_continuous_action.py`.
    pub fn cleanrl_continuous() -> Self {
        PpoConfig {
            learning_rate: 3e-4,
            num_envs: 1,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
            ent_coef: 0.0,
            ..Self::cleanrl_discrete()
        }
    }

    /// The paper's agent (docs/protocol.md §3, §5): one env, 2048 steps, 32 minibatches, 10 epochs,
    /// entropy 0.02, 2×128 tanh, lr 3e-5 (discrete) or 1e-5 (continuous), critic output gain
    /// 1.0 (discrete) or 0.1 (continuous).
    pub fn paper(continuous: bool) -> Self {
        PpoConfig {
            learning_rate: if continuous { 1e-5 } else { 3e-5 },
            num_envs: 1,
            num_steps: 2048,
            num_minibatches: 32,
            update_epochs: 10,
            ent_coef: 0.02,
            hidden: vec![128, 128],
            critic_output_gain: if continuous { 0.1 } else { 1.0 },
            ..Self::cleanrl_discrete()
        }
    }

    /// The learning rate of iteration `k` (1-based) of `total`: CleanRL's linear annealing
    /// when `anneal_lr`, else `learning_rate` throughout.
    pub fn learning_rate_at(&self, k: usize, total: usize) -> f64 {
        if self.anneal_lr {
            pbrl_nn::optim::annealed_lr(self.learning_rate, k, total)
        } else {
            self.learning_rate
        }
    }

    pub fn batch_size(&self) -> usize {
        self.num_envs * self.num_steps
    }

    pub fn minibatch_size(&self) -> usize {
        self.batch_size() / self.num_minibatches
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, problem: String| Err(ConfigError::Invalid { field, problem });
        if !(self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                format!("{} must be > 0", self.learning_rate),
            );
        }
        if self.num_envs == 0 || self.num_steps == 0 {
            return bad("num_steps", "num_envs and num_steps must be ≥ 1".into());
        }
        if self.num_minibatches == 0 || !self.batch_size().is_multiple_of(self.num_minibatches) {
            return bad(
                "num_minibatches",
                format!(
                    "{} must divide num_envs × num_steps = {}",
                    self.num_minibatches,
                    self.batch_size()
                ),
            );
        }
        for (field, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, format!("{v} outside [0, 1]"));
            }
        }
        for (field, v) in [
            ("clip_coef", self.clip_coef),
            ("ent_coef", self.ent_coef),
            ("vf_coef", self.vf_coef),
            ("max_grad_norm", self.max_grad_norm),
            ("adam_epsilon", self.adam_epsilon),
        ] {
            if !(v >= 0.0) {
                return bad(field, format!("{v} must be ≥ 0"));
            }
        }
        if self.update_epochs == 0 {
            return bad("update_epochs", "must be ≥ 1".into());
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                format!("{:?} needs at least one layer, all ≥ 1", self.hidden),
            );
        }
        Ok(())
    }
}
