//! Trajectory segments, collected in pairs from the same start state.

use pbrl_envs::{Action, Env};

/// One segment: the observation before each action, the actions, the environment's rewards,
/// and the observation after the last step (the paper's padding row uses it).
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub obs: Vec<Vec<f64>>,
    pub actions: Vec<Action>,
    pub rewards: Vec<f64>,
    pub final_obs: Vec<f64>,
    /// The episode ended (terminated or truncated) within the segment.
    pub ended: bool,
}

impl Segment {
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The ground-truth return: the sum of the environment's rewards.
    pub fn ret(&self) -> f64 {
        self.rewards.iter().sum()
    }
}

/// Rolls out one segment from `reset(seed)`: at most `max_len` steps, stopping at termination
/// or truncation; `policy` chooses each action from the current observation.
pub fn rollout_segment(
    env: &mut dyn Env,
    seed: u64,
    max_len: usize,
    policy: &mut dyn FnMut(&[f64]) -> Action,
) -> Segment {
    let (mut obs, _) = env.reset(Some(seed));
    let mut seg = Segment {
        obs: Vec::new(),
        actions: Vec::new(),
        rewards: Vec::new(),
        final_obs: Vec::new(),
        ended: false,
    };
    for _ in 0..max_len {
        let a = policy(&obs);
        let s = env.step(&a);
        let done = s.done();
        seg.obs.push(std::mem::replace(&mut obs, s.obs));
        seg.actions.push(a);
        seg.rewards.push(s.reward);
        if done {
            seg.ended = true;
            break;
        }
    }
    seg.final_obs = obs;
    seg
}

/// The paper's pair: segment A from `reset(seed)`, then segment B from `reset(seed)` again
/// (the same start state), both with `policy`.
pub fn collect_pair(
    env: &mut dyn Env,
    seed: u64,
    max_len: usize,
    policy: &mut dyn FnMut(&[f64]) -> Action,
) -> (Segment, Segment) {
    let a = rollout_segment(env, seed, max_len, policy);
    let b = rollout_segment(env, seed, max_len, policy);
    (a, b)
}
