//! Several environments stepped together.
//!
//! - [`SyncVectorEnv`]: Gymnasium 0.29's `SyncVectorEnv` (what CleanRL's published runs used):
//!   an environment whose episode ends is reset *in the same step*; the step returns the first
//!   observation of the new episode and keeps the last one of the old in `final_obs`.
//! - [`EpisodeBatch`]: each of N environments runs exactly one episode to its end, the rest
//!   waiting; used for evaluation in lockstep.

use crate::env::{Env, Info};
use crate::spaces::{Action, Space};

/// The result of stepping every environment of a [`SyncVectorEnv`] once.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep {
    /// Observation after the step; for an environment whose episode ended, the first
    /// observation of its next episode.
    pub obs: Vec<Vec<f64>>,
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// `infos["final_observation"]`: the last observation of an episode that ended this step.
    pub final_obs: Vec<Option<Vec<f64>>>,
    /// `infos["final_info"]`: the info of the step that ended an episode.
    pub final_info: Vec<Option<Info>>,
    /// The step's info, or the reset's for an environment whose episode ended.
    pub infos: Vec<Info>,
}

#[derive(Debug)]
pub struct SyncVectorEnv<E = Box<dyn Env>> {
    envs: Vec<E>,
}

impl<E: Env> SyncVectorEnv<E> {
    /// Panics on an empty list or on environments with different spaces.
    pub fn new(envs: Vec<E>) -> Self {
        assert!(
            !envs.is_empty(),
            "a vector environment needs at least one environment"
        );
        let (o, a) = (envs[0].observation_space(), envs[0].action_space());
        assert!(
            envs.iter()
                .all(|e| e.observation_space() == o && e.action_space() == a),
            "all environments of a vector environment must share their spaces"
        );
        SyncVectorEnv { envs }
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    pub fn single_observation_space(&self) -> &Space {
        self.envs[0].observation_space()
    }

    pub fn single_action_space(&self) -> &Space {
        self.envs[0].action_space()
    }

    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// `reset(seed=s)` seeds environment i with `s + i`; `reset()` continues each stream.
    pub fn reset(&mut self, seed: Option<u64>) -> (Vec<Vec<f64>>, Vec<Info>) {
        self.envs
            .iter_mut()
            .enumerate()
            .map(|(i, e)| e.reset(seed.map(|s| s + i as u64)))
            .unzip()
    }

    pub fn step(&mut self, actions: &[Action]) -> VecStep {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        let n = self.envs.len();
        let mut out = VecStep {
            obs: Vec::with_capacity(n),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            final_obs: Vec::with_capacity(n),
            final_info: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
        };
        for (env, action) in self.envs.iter_mut().zip(actions) {
            let step = env.step(action);
            let (obs, final_obs, final_info, info) = if step.done() {
                let (obs, info) = env.reset(None);
                (obs, Some(step.obs), Some(step.info), info)
            } else {
                (step.obs, None, None, step.info)
            };
            out.obs.push(obs);
            out.rewards.push(step.reward);
            out.terminated.push(step.terminated);
            out.truncated.push(step.truncated);
            out.final_obs.push(final_obs);
            out.final_info.push(final_info);
            out.infos.push(info);
        }
        out
    }
}

/// One step of one environment of an [`EpisodeBatch`].
#[derive(Debug, Clone, PartialEq)]
pub struct BatchStep {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// N environments, each running one episode to its end: finished environments are not
/// stepped again (no autoreset). Episode returns and lengths are accumulated.
#[derive(Debug)]
pub struct EpisodeBatch<E = Box<dyn Env>> {
    envs: Vec<E>,
    obs: Vec<Vec<f64>>,
    active: Vec<bool>,
    returns: Vec<f64>,
    lengths: Vec<usize>,
}

impl<E: Env> EpisodeBatch<E> {
    /// Resets environment i with `seeds[i]` (one seed per environment).
    pub fn new(mut envs: Vec<E>, seeds: &[Option<u64>]) -> Self {
        assert_eq!(envs.len(), seeds.len(), "one seed per environment");
        let obs = envs
            .iter_mut()
            .zip(seeds)
            .map(|(e, s)| e.reset(*s).0)
            .collect();
        let n = envs.len();
        EpisodeBatch {
            envs,
            obs,
            active: vec![true; n],
            returns: vec![0.0; n],
            lengths: vec![0; n],
        }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Current observation of each environment (the last one for finished episodes).
    pub fn obs(&self) -> &[Vec<f64>] {
        &self.obs
    }

    /// Which environments are still running.
    pub fn active(&self) -> &[bool] {
        &self.active
    }

    pub fn all_done(&self) -> bool {
        !self.active.iter().any(|&a| a)
    }

    /// Steps every active environment with its action (`actions[i]` is ignored, and may be
    /// anything, for finished ones). Returns `None` for environments that were not stepped.
    pub fn step(&mut self, actions: &[Action]) -> Vec<Option<BatchStep>> {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        (0..self.envs.len())
            .map(|i| {
                if !self.active[i] {
                    return None;
                }
                let s = self.envs[i].step(&actions[i]);
                self.returns[i] += s.reward;
                self.lengths[i] += 1;
                self.active[i] = !s.done();
                self.obs[i].clone_from(&s.obs);
                Some(BatchStep {
                    obs: s.obs,
                    reward: s.reward,
                    terminated: s.terminated,
                    truncated: s.truncated,
                })
            })
            .collect()
    }

    /// Undiscounted return of each episode so far.
    pub fn returns(&self) -> &[f64] {
        &self.returns
    }

    pub fn lengths(&self) -> &[usize] {
        &self.lengths
    }
}
