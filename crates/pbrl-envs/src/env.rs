//! The Gymnasium environment contract.

use crate::spaces::{Action, Space};
use std::collections::BTreeMap;

/// Gymnasium's `info` dict: named scalar diagnostics (empty for the classic-control tasks).
pub type Info = BTreeMap<&'static str, f64>;

/// What `step` returns: Gymnasium's `(obs, reward, terminated, truncated, info)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: Vec<f64>,
    pub reward: f64,
    /// The MDP reached a terminal state (its value is zero).
    pub terminated: bool,
    /// The episode was cut short from outside the MDP (a time limit); the state is not terminal.
    pub truncated: bool,
    pub info: Info,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An environment with Gymnasium's semantics. Observations are carried as `f64`; for a `float32`
/// observation space every value is exactly an `f32`.
pub trait Env: Send {
    /// The Gymnasium id this environment was made from (e.g. `"CartPole-v1"`).
    fn id(&self) -> &str;
    fn observation_space(&self) -> &Space;
    fn action_space(&self) -> &Space;

    /// `reset(seed=...)`: with a seed, re-seeds the environment's generator (NumPy's, as
    /// Gymnasium) before drawing the start state; without one, continues the current stream.
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info);

    /// `step(action)`. Panics on an action outside the action space, as Gymnasium's assertion
    /// does; callers with untrusted input check `action_space().contains(..)` first.
    fn step(&mut self, action: &Action) -> Step;

    /// Length of the full internal state accepted by `reset_to_state`.
    fn state_dim(&self) -> usize;

    /// The full internal state (CartPole: x, ẋ, θ, θ̇; Acrobot: θ1, θ2, θ̇1, θ̇2; MuJoCo: qpos ⊕ qvel).
    fn state(&self) -> Vec<f64>;

    /// Starts an episode from an explicit internal state, as if `reset` had drawn it; returns the
    /// observation. `state.len()` must equal `state_dim()` (checked by callers; panics otherwise).
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64>;

    /// Maximum episode length applied by a `TimeLimit`, if this is one.
    fn max_episode_steps(&self) -> Option<usize> {
        None
    }
}

impl Env for Box<dyn Env> {
    fn id(&self) -> &str {
        (**self).id()
    }
    fn observation_space(&self) -> &Space {
        (**self).observation_space()
    }
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        (**self).reset(seed)
    }
    fn step(&mut self, action: &Action) -> Step {
        (**self).step(action)
    }
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn state(&self) -> Vec<f64> {
        (**self).state()
    }
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        (**self).reset_to_state(state)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        (**self).max_episode_steps()
    }
}
