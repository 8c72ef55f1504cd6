//! Every SAC hyper-parameter, with CleanRL's defaults and the paper's appendix-E values.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// CleanRL's `Args` of `sac_continuous_action.py`, minus what is not SAC's (env id, seed, total
/// steps are the caller's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacConfig {
    /// Replay buffer capacity.
    pub buffer_size: usize,
    /// Discount γ.
    pub gamma: f64,
    /// Polyak coefficient τ of the target networks.
    pub tau: f64,
    pub batch_size: usize,
    /// Steps of uniformly random actions before learning starts.
    pub learning_starts: usize,
    pub policy_lr: f64,
    pub q_lr: f64,
    /// The policy (and α) is updated every this many steps, this many times (to compensate).
    pub policy_frequency: usize,
    /// The target networks are updated every this many steps.
    pub target_network_frequency: usize,
    /// Entropy coefficient α (its initial value is 1 when `autotune`: log α starts at 0).
    pub alpha: f64,
    /// Automatic entropy tuning towards the target entropy −|A|.
    pub autotune: bool,
    /// Hidden sizes of the actor and of both soft Q networks (ReLU).
    pub hidden: Vec<usize>,
    /// The actor's log-std is squashed into [log_std_min, log_std_max].
    pub log_std_min: f64,
    pub log_std_max: f64,
    /// Adam ε (torch's default).
    pub adam_epsilon: f64,
}

#[derive(Debug, Error, PartialEq)]
pub enum SacConfigError {
    #[error("SAC config: {field} = {value} is invalid: {why}")]
    Invalid {
        field: &'static str,
        value: String,
        why: &'static str,
    },
}

impl SacConfig {
    /// CleanRL's defaults.
    pub fn cleanrl() -> Self {
        SacConfig {
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 5_000,
            policy_lr: 3e-4,
            q_lr: 1e-3,
            policy_frequency: 2,
            target_network_frequency: 1,
            alpha: 0.2,
            autotune: true,
            hidden: vec![256, 256],
            log_std_min: -5.0,
            log_std_max: 2.0,
            adam_epsilon: 1e-8,
        }
    }

    /// The paper's appendix E (docs/protocol.md §5): a 500,000-transition buffer, the policy updated
    /// every 4 steps (4 times), the rest CleanRL's.
    pub fn paper() -> Self {
        SacConfig {
            buffer_size: 500_000,
            policy_frequency: 4,
            ..Self::cleanrl()
        }
    }

    pub fn validate(&self) -> Result<(), SacConfigError> {
        let bad = |field, value: String, why| Err(SacConfigError::Invalid { field, value, why });
        let counts = [
            ("buffer_size", self.buffer_size),
            ("batch_size", self.batch_size),
            ("policy_frequency", self.policy_frequency),
            ("target_network_frequency", self.target_network_frequency),
        ];
        for (field, v) in counts {
            if v == 0 {
                return bad(field, v.to_string(), "must be at least 1");
            }
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", self.gamma.to_string(), "must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", self.tau.to_string(), "must be in (0, 1]");
        }
        for (field, v) in [("policy_lr", self.policy_lr), ("q_lr", self.q_lr)] {
            if !(v > 0.0) {
                return bad(field, v.to_string(), "must be > 0");
            }
        }
        if !(self.alpha >= 0.0) {
            return bad("alpha", self.alpha.to_string(), "must be ≥ 0");
        }
        if !(self.log_std_min < self.log_std_max) {
            return bad(
                "log_std_min",
                self.log_std_min.to_string(),
                "must be below log_std_max",
            );
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", format!("{:?}", self.hidden), "needs sizes ≥ 1");
        }
        Ok(())
    }
}
