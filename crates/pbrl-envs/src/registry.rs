//! Environments by Gymnasium id, `gymnasium.make` style.

use crate::classic::{Acrobot, CartPole};
use crate::env::Env;
use crate::time_limit::TimeLimit;
use thiserror::Error;

/// What `make` needs to know about one registered id.
#[derive(Debug, Clone, Copy)]
pub struct EnvSpec {
    pub id: &'static str,
    /// Gymnasium's `max_episode_steps`, applied as a `TimeLimit`.
    pub max_episode_steps: Option<usize>,
    /// Gymnasium's `reward_threshold` (the return at which the task counts as solved).
    pub reward_threshold: Option<f64>,
    /// The components of the internal state that `Env::reset_to_state` takes, in order.
    pub state_doc: &'static str,
    entry_point: fn() -> Box<dyn Env>,
}

#[derive(Debug, Error)]
pub enum MakeError {
    #[error("unknown environment id {id:?}; registered ids: {known}")]
    UnknownId { id: String, known: String },
}

const SPECS: &[EnvSpec] = &[
    EnvSpec {
        id: "CartPole-v1",
        max_episode_steps: Some(500),
        reward_threshold: Some(475.0),
        state_doc: "x, x_dot, theta, theta_dot",
        entry_point: || Box::new(CartPole::new()),
    },
    EnvSpec {
        id: "Acrobot-v1",
        max_episode_steps: Some(500),
        reward_threshold: Some(-100.0),
        state_doc: "theta1, theta2, dtheta1, dtheta2",
        entry_point: || Box::new(Acrobot::new()),
    },
];

/// Every registered id, in registration order.
pub fn specs() -> &'static [EnvSpec] {
    SPECS
}

pub fn spec(id: &str) -> Result<&'static EnvSpec, MakeError> {
    SPECS
        .iter()
        .find(|s| s.id == id)
        .ok_or_else(|| MakeError::UnknownId {
            id: id.to_string(),
            known: SPECS.iter().map(|s| s.id).collect::<Vec<_>>().join(", "),
        })
}

/// Options of `make`, as `gymnasium.make(id, max_episode_steps=...)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MakeOptions {
    /// `None`: the registered limit; `Some(None)`: no time limit; `Some(Some(n))`: `n` steps.
    pub max_episode_steps: Option<Option<usize>>,
}

/// `gymnasium.make(id)`: the environment wrapped in its registered `TimeLimit`.
pub fn make(id: &str) -> Result<Box<dyn Env>, MakeError> {
    make_with(id, MakeOptions::default())
}

pub fn make_with(id: &str, options: MakeOptions) -> Result<Box<dyn Env>, MakeError> {
    let spec = spec(id)?;
    let env = (spec.entry_point)();
    let limit = options.max_episode_steps.unwrap_or(spec.max_episode_steps);
    Ok(match limit {
        Some(n) => Box::new(TimeLimit::new(env, n)),
        None => env,
    })
}
