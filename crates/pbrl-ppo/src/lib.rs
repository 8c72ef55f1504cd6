//! PPO as CleanRL's `ppo.py` (discrete) and `ppo_continuous_action.py` (continuous), as a
//! library whose reward comes from outside.
//!
//! Read in the order of the algorithm: [`config`] (every hyper-parameter), [`agent`] (actor,
//! critic, policy distributions), [`rollout`] (collect `num_steps × num_envs` transitions,
//! rewards from a [`RewardSource`]), [`gae`] (advantages), [`loss`] (clipped surrogate, clipped
//! value loss, entropy bonus), [`ppo`] (the update loop; [`host_step`], its gradient step on host copies of the networks
//! on a CPU backend), [`eval`] (episodes in lockstep).

pub mod agent;
pub mod config;
pub mod eval;
pub mod gae;
pub mod host_step;
pub mod loss;
pub mod ppo;
pub mod rollout;

pub use agent::{ActionSpec, Agent, HostAgent};
pub use config::PpoConfig;
pub use eval::{EvalStats, evaluate};
pub use ppo::{IterationLog, IterationTimes, Ppo, UpdateStats};
pub use rollout::RewardSource;
