//! SAC in Burn, faithful to CleanRL's `sac_continuous_action.py`: twin soft Q networks with
//! Polyak-averaged targets, a tanh-squashed Gaussian actor (log-std squashed into [−5, 2],
//! actions rescaled to the bounds), automatic entropy tuning towards −|A|, delayed policy
//! updates repeated to compensate, a replay buffer. The reward is pluggable exactly like
//! PPO's ([`pbrl_learner::RewardSource`]).
//!
//! Read in order: [`config`] → [`nets`] → [`buffer`] → [`polyak`] → [`sac`] → [`checkpoint`]
//! (saving a learner mid-run and resuming it bit for bit).

pub mod buffer;
pub mod checkpoint;
pub mod config;
pub mod nets;
pub mod polyak;
pub mod sac;

pub use buffer::ReplayBuffer;
pub use checkpoint::CheckpointError;
pub use config::{SacConfig, SacConfigError};
pub use sac::{Losses, Sac, ScalarAdam, StepLog, alpha_loss, soft_bellman_target};
