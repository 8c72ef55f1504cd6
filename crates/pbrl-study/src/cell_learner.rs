//! The seam between Algorithm 1 ([`crate::cell`]) and the learners behind it
//! ([`crate::learners`]): the trait a learner implements and what it hands back. Below both,
//! so that neither imports the other.

use anyhow::Result;
use pbrl_envs::Action;
use pbrl_envs::wrappers::RunningMeanStd;
use pbrl_learner::{EvalStats, RewardSource};
use pbrl_results::PhaseTimes;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// What a learner does inside Algorithm 1. Implemented by each learner of [`crate::learners`];
/// a new learner implements it and registers in [`crate::learners::of`].
pub trait CellLearner {
    /// A fresh environment for one pair's segments, with the wrappers the agent acts behind.
    fn pair_env(&self) -> Box<dyn pbrl_envs::Env>;
    /// The agent's action on a pair's segment in outer iterations after the first (the first
    /// acts at random); `rng` is the cell's pair-action stream.
    fn pair_action(&mut self, obs: &[f64], rng: &mut StdRng) -> Action;
    /// Outer iteration `d`'s training of the PbRL agent on `reward`, evaluated as it goes
    /// (and, for a learner whose baseline trains alongside, the baseline's on the task's
    /// reward).
    fn train_outer(
        &mut self,
        d: usize,
        reward: &mut RewardSource<'_>,
        progress: &mut dyn FnMut(&str),
    ) -> Result<()>;
    /// After the last outer iteration (a baseline that trains apart runs here): what the
    /// learner recorded.
    fn finish(self: Box<Self>, progress: &mut dyn FnMut(&str)) -> Result<LearnerOutput>;
}

/// One evaluation of one agent.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// `"pbrl"` or `"baseline"`.
    pub agent: &'static str,
    pub outer: usize,
    /// The agent's environment steps when it was evaluated.
    pub steps: usize,
    pub eval: EvalStats,
}

/// A CSV file of a cell's results directory.
#[derive(Debug, Clone)]
pub struct Table {
    pub file: &'static str,
    pub csv: Vec<u8>,
}

/// What a learner recorded in a cell.
#[derive(Debug, Clone)]
pub struct LearnerOutput {
    /// Every evaluation, in the order they were made.
    pub evals: Vec<Evaluation>,
    /// The learning curves with the learner's statistics (`ppo.csv`, `sac.csv`): functions of
    /// the configuration, the seed and the backend only.
    pub curves: Table,
    /// The wall times behind them (`timing.csv`).
    pub timing: Table,
    /// The PbRL agent's training and evaluation times.
    pub pbrl_times: PhaseTimes,
    pub baseline_times: Option<PhaseTimes>,
    /// For the next cell of the seed group (§6.6 only).
    pub carry: Option<Carry>,
}

/// What a cell hands to the next cell of its seed group under §6.6: the observation
/// statistics of the training environments (one per environment, or one shared by all under
/// the clean §6.3; empty on tasks without a normaliser). Every ε pass starts with
/// `reset(seed)`, which restores everything else an environment holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Carry {
    pub observation_rms: Vec<RunningMeanStd>,
}
