//! Every random generator of a cell, derived from what it is for.
//!
//! A generator is named by a [`StreamKey`]: the task, the study seed, the cell's ε (or, under
//! common random numbers, no ε at all), the agent (the PbRL agent, the task-reward baseline)
//! and the purpose (pair reset seeds, the teacher's draws, a learner's weights and updates, …).
//! Its 256-bit ChaCha seed is the SHA-256 digest of an unambiguous encoding of all five fields
//! (a version tag, then each field's tag byte, length and bytes), so two distinct keys get the
//! same generator only through a SHA-256 collision: on any grid a user can write, streams are
//! distinct by construction, and adding draws to one never shifts another.
//!
//! Why a hash and not `seed_from_u64(seed * K ^ purpose)`: such mixes collide across fields
//! (seed 0 with purpose p equals seed p' with purpose 0 for suitable values), which made the
//! reward model reuse the critic's draws and the baseline start from the PbRL agent's weights.
//!
//! The authors' code seeds one global generator per seed and lets it run across the ε passes,
//! so every (seed, ε) cell draws different numbers; [`Draws::Independent`] (the default) gives
//! each cell its own streams, the same structure. [`Draws::Common`] drops ε from the key: the ε
//! cells of a seed then share initial weights, pair start states, random actions and the
//! teacher's uniform draws (so the flipped pairs at ε = 0.05 are a subset of those at 0.2), a
//! paired comparison across ε with less seed noise.

use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Whether the ε cells of a seed draw their own numbers or the same ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Draws {
    /// Every (task, seed, ε) cell has its own streams (the authors' structure).
    #[default]
    Independent,
    /// The ε cells of a (task, seed) share their streams (`common_random_numbers = true`).
    Common,
}

/// Which agent of a cell a stream belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Agent {
    /// The agent trained on the learned reward, with its reward model and teacher.
    Pbrl,
    /// The task-reward baseline.
    Baseline,
}

/// What a stream is used for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// The reset seeds of the preference pairs.
    PairSeeds,
    /// The random (outer iteration 0) and policy actions of pair collection.
    PairActions,
    /// The teacher's draws (corruption, stochastic labels).
    Teacher,
    /// The reward model's initial weights, its 80/20 splits and shuffles.
    RewardModel,
    /// A learner's initial weights, actions and update shuffles (PPO or SAC).
    Learner,
    /// Evaluation: reset seeds and the policy's actions.
    Evaluation,
    /// Where each segment's window starts in its episode (quirk `segment_windows`).
    SegmentWindows,
}

impl Agent {
    pub const ALL: [Agent; 2] = [Agent::Pbrl, Agent::Baseline];

    fn name(self) -> &'static str {
        match self {
            Agent::Pbrl => "pbrl",
            Agent::Baseline => "baseline",
        }
    }
}

impl Purpose {
    pub const ALL: [Purpose; 7] = [
        Purpose::PairSeeds,
        Purpose::PairActions,
        Purpose::Teacher,
        Purpose::RewardModel,
        Purpose::Learner,
        Purpose::Evaluation,
        Purpose::SegmentWindows,
    ];

    fn name(self) -> &'static str {
        match self {
            Purpose::PairSeeds => "pair-seeds",
            Purpose::PairActions => "pair-actions",
            Purpose::Teacher => "teacher",
            Purpose::RewardModel => "reward-model",
            Purpose::Learner => "learner",
            Purpose::Evaluation => "evaluation",
            Purpose::SegmentWindows => "segment-windows",
        }
    }
}

/// The cell-level part of a stream's name: task, seed, ε and whether ε enters.
#[derive(Debug, Clone, PartialEq)]
pub struct CellStreams {
    pub env_id: String,
    pub seed: u64,
    pub epsilon: f64,
    pub draws: Draws,
    /// `"ppo"` or `"sac"`: the two studies' cells never share a stream.
    pub learner: &'static str,
}

/// One stream's full name.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamKey<'a> {
    pub cell: &'a CellStreams,
    pub agent: Agent,
    pub purpose: Purpose,
}

impl StreamKey<'_> {
    /// The encoded key: a version tag, then per field a tag byte, a little-endian u32 length
    /// and the bytes (ε as the bits of its f64, −0 read as 0; absent under common draws).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = b"pbrl-stream-v1".to_vec();
        let mut field = |tag: u8, bytes: &[u8]| {
            out.push(tag);
            out.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
            out.extend_from_slice(bytes);
        };
        let c = self.cell;
        field(b'l', c.learner.as_bytes());
        field(b't', c.env_id.as_bytes());
        field(b's', &c.seed.to_le_bytes());
        match c.draws {
            Draws::Independent => {
                let e = if c.epsilon == 0.0 { 0.0 } else { c.epsilon };
                field(b'e', &e.to_bits().to_le_bytes());
            }
            Draws::Common => field(b'c', &[]),
        }
        field(b'a', self.agent.name().as_bytes());
        field(b'p', self.purpose.name().as_bytes());
        out
    }

    /// The 256-bit generator seed: SHA-256 of [`StreamKey::encode`].
    pub fn seed_bytes(&self) -> [u8; 32] {
        Sha256::digest(self.encode()).into()
    }

    pub fn rng(&self) -> StdRng {
        StdRng::from_seed(self.seed_bytes())
    }
}

impl CellStreams {
    /// The generator for `purpose` of `agent` in this cell.
    pub fn rng(&self, agent: Agent, purpose: Purpose) -> StdRng {
        StreamKey {
            cell: self,
            agent,
            purpose,
        }
        .rng()
    }
}
