//! `gymnasium.wrappers.TimeLimit`: truncates an episode after `max_episode_steps` steps.

use crate::env::{Env, Info, Step};
use crate::spaces::{Action, Space};

/// Sets `truncated` on the step at which the elapsed count reaches `max_episode_steps`
/// (`elapsed >= max`, terminated or not), exactly as Gymnasium's wrapper does.
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    env: E,
    max_episode_steps: usize,
    elapsed_steps: usize,
}

impl<E: Env> TimeLimit<E> {
    pub fn new(env: E, max_episode_steps: usize) -> Self {
        TimeLimit {
            env,
            max_episode_steps,
            elapsed_steps: 0,
        }
    }

    pub fn inner(&self) -> &E {
        &self.env
    }

    pub fn elapsed_steps(&self) -> usize {
        self.elapsed_steps
    }
}

impl<E: Env> Env for TimeLimit<E> {
    fn id(&self) -> &str {
        self.env.id()
    }
    fn observation_space(&self) -> &Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> &Space {
        self.env.action_space()
    }
    fn reset(&mut self, seed: Option<u64>) -> (Vec<f64>, Info) {
        self.elapsed_steps = 0;
        self.env.reset(seed)
    }
    fn step(&mut self, action: &Action) -> Step {
        let mut step = self.env.step(action);
        self.elapsed_steps += 1;
        if self.elapsed_steps >= self.max_episode_steps {
            step.truncated = true;
        }
        step
    }
    fn state_dim(&self) -> usize {
        self.env.state_dim()
    }
    fn state(&self) -> Vec<f64> {
        self.env.state()
    }
    fn reset_to_state(&mut self, state: &[f64]) -> Vec<f64> {
        self.elapsed_steps = 0;
        self.env.reset_to_state(state)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(self.max_episode_steps)
    }
}
