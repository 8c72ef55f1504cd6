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
    /// The environment's state (`Env::state`) before each step and after the last, `len + 1`
    /// of them where recorded (empty in segments made otherwise): what a human teacher's page
    /// draws. Nothing learns from them.
    pub states: Vec<Vec<f64>>,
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
        states: vec![env.state()],
    };
    for _ in 0..max_len {
        let a = policy(&obs);
        let s = env.step(&a);
        seg.states.push(env.state());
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

/// A segment of at most `max_len` consecutive steps from anywhere in one episode (Christiano et
/// al. 2017's clips; PEBBLE samples its segments from the agent's whole experience): the episode
/// rolled out from `reset(seed)` with `policy` to its end (termination or truncation: the
/// environment's time limit bounds it), then the window starting at `start(n)` among the
/// episode's `n = len − max_len + 1` windows (`start` returns an index below `n`; an episode
/// shorter than `max_len` is the whole segment). `ended` says the window holds the episode's
/// last step.
pub fn episode_window(
    env: &mut dyn Env,
    seed: u64,
    max_len: usize,
    policy: &mut dyn FnMut(&[f64]) -> Action,
    start: &mut dyn FnMut(usize) -> usize,
) -> Segment {
    // The whole episode: a segment that stops only where the episode does.
    let mut episode = rollout_segment(env, seed, usize::MAX, policy);
    let len = episode.len();
    let (from, to) = if len <= max_len {
        (0, len)
    } else {
        let k = start(len - max_len + 1);
        assert!(
            k + max_len <= len,
            "a window start of {k} leaves the episode"
        );
        (k, k + max_len)
    };
    // The observation after the window's last step is the next step's, or the episode's last.
    let final_obs = if to < len {
        episode.obs[to].clone()
    } else {
        std::mem::take(&mut episode.final_obs)
    };
    Segment {
        obs: episode.obs.drain(from..to).collect(),
        actions: episode.actions.drain(from..to).collect(),
        rewards: episode.rewards.drain(from..to).collect(),
        final_obs,
        ended: to == len,
        states: episode.states.drain(from..=to).collect(),
    }
}
