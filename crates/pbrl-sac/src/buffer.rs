//! The replay buffer (Stable-Baselines3's `ReplayBuffer` as CleanRL uses it: one environment,
//! `handle_timeout_termination=False`, uniform sampling with replacement over what is stored).

use rand::{Rng, RngExt};

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    /// 1 when the transition terminated the episode (a truncation is not a termination).
    dones: Vec<f32>,
}

/// A buffer's contents, borrowed.
#[derive(Debug)]
pub struct BufferParts<'a> {
    pub capacity: usize,
    pub pos: usize,
    pub len: usize,
    pub obs: &'a [f32],
    pub next_obs: &'a [f32],
    pub actions: &'a [f32],
    pub rewards: &'a [f32],
    pub dones: &'a [f32],
}

/// A sampled minibatch, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub obs: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<f32>,
}

impl ReplayBuffer {
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            pos: 0,
            len: 0,
            // Grown as transitions arrive, so that a large capacity costs nothing up front.
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            dones: Vec::new(),
        }
    }

    /// Its contents and position (a checkpoint's).
    pub fn parts(&self) -> BufferParts<'_> {
        BufferParts {
            capacity: self.capacity,
            pos: self.pos,
            len: self.len,
            obs: &self.obs,
            next_obs: &self.next_obs,
            actions: &self.actions,
            rewards: &self.rewards,
            dones: &self.dones,
        }
    }

    /// The buffer [`parts`](Self::parts) described: `[obs, next_obs, actions, rewards, dones]`
    /// of `rewards.len()` transitions, the next written at `pos`.
    pub fn from_parts(
        capacity: usize,
        obs_dim: usize,
        act_dim: usize,
        pos: usize,
        [obs, next_obs, actions, rewards, dones]: [Vec<f32>; 5],
    ) -> Self {
        let len = rewards.len();
        assert!(
            len <= capacity
                && pos < capacity
                && obs.len() == len * obs_dim
                && next_obs.len() == len * obs_dim
                && actions.len() == len * act_dim
                && dones.len() == len,
            "replay buffer parts of inconsistent sizes"
        );
        ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            pos,
            len,
            obs,
            next_obs,
            actions,
            rewards,
            dones,
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores one transition, overwriting the oldest once full.
    pub fn add(&mut self, obs: &[f32], next_obs: &[f32], action: &[f32], reward: f32, done: bool) {
        debug_assert_eq!((obs.len(), action.len()), (self.obs_dim, self.act_dim));
        let d = if done { 1.0 } else { 0.0 };
        if self.len < self.capacity {
            self.obs.extend_from_slice(obs);
            self.next_obs.extend_from_slice(next_obs);
            self.actions.extend_from_slice(action);
            self.rewards.push(reward);
            self.dones.push(d);
            self.len += 1;
        } else {
            let (o, a) = (self.pos * self.obs_dim, self.pos * self.act_dim);
            self.obs[o..o + self.obs_dim].copy_from_slice(obs);
            self.next_obs[o..o + self.obs_dim].copy_from_slice(next_obs);
            self.actions[a..a + self.act_dim].copy_from_slice(action);
            self.rewards[self.pos] = reward;
            self.dones[self.pos] = d;
        }
        self.pos = (self.pos + 1) % self.capacity;
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Batch {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let mut b = Batch {
            obs: Vec::with_capacity(n * self.obs_dim),
            next_obs: Vec::with_capacity(n * self.obs_dim),
            actions: Vec::with_capacity(n * self.act_dim),
            rewards: Vec::with_capacity(n),
            dones: Vec::with_capacity(n),
        };
        for _ in 0..n {
            let i = rng.random_range(0..self.len);
            let (o, a) = (i * self.obs_dim, i * self.act_dim);
            b.obs.extend_from_slice(&self.obs[o..o + self.obs_dim]);
            b.next_obs
                .extend_from_slice(&self.next_obs[o..o + self.obs_dim]);
            b.actions
                .extend_from_slice(&self.actions[a..a + self.act_dim]);
            b.rewards.push(self.rewards[i]);
            b.dones.push(self.dones[i]);
        }
        b
    }
}
