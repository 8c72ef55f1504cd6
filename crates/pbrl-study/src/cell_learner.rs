//! The seam between Algorithm 1 ([`crate::cell`]) and the learners behind it
//! ([`crate::learners`]): the trait a learner implements and what it hands back. Below both,
//! so that neither imports the other.

use anyhow::Result;
use pbrl_envs::Action;
use pbrl_envs::wrappers::RunningMeanStd;
use pbrl_learner::{EvalStats, RewardSource, RewardSums};
use pbrl_results::PhaseTimes;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};

/// What a running cell tells whoever runs it: a short description of each phase (a progress
/// bar's message), and each row of its CSV files as it is made (`table` holds the file's
/// header and the new rows), for a live view of the run (TensorBoard's event files).
pub trait Progress {
    fn phase(&mut self, text: &str);
    fn rows(&mut self, _table: &Table) {}
}

/// A closure hears the phases and nothing else.
impl<F: FnMut(&str)> Progress for F {
    fn phase(&mut self, text: &str) {
        self(text)
    }
}

/// Hands a learner's rows just made to `progress`: the training episodes that ended since its
/// previous row, then the curves and timing rows (a live view; rows that cannot be serialised
/// are left to the CSVs, which are written from all rows at the end).
pub fn live_rows(
    progress: &mut dyn Progress,
    episodes: &[EpisodeRow],
    tables: Result<(Table, Table)>,
) {
    if let Ok(t) = episodes_table(episodes) {
        progress.rows(&t);
    }
    if let Ok((curves, timing)) = tables {
        progress.rows(&curves);
        progress.rows(&timing);
    }
}

/// One training episode of one agent, a row of `episodes.csv`: the agent's step count it is
/// logged at (SAC: the step it ended at; PPO: the end of the iteration in whose rollout it
/// ended), its true return and its length.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeRow {
    pub agent: &'static str,
    pub steps: usize,
    pub episodic_return: f64,
    pub episodic_length: usize,
}

/// `episodes.csv` of `rows` (its header even without rows).
pub fn episodes_table(rows: &[EpisodeRow]) -> Result<Table> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(["agent", "steps", "episodic_return", "episodic_length"])?;
    for r in rows {
        w.serialize(r)?;
    }
    Ok(Table {
        file: "episodes.csv",
        csv: w.into_inner().map_err(|e| e.into_error())?,
    })
}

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
        progress: &mut dyn Progress,
    ) -> Result<()>;
    /// After the last outer iteration (a baseline that trains apart runs here): what the
    /// learner recorded.
    fn finish(self: Box<Self>, progress: &mut dyn Progress) -> Result<LearnerOutput>;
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
    /// Every training episode (`episodes.csv`).
    pub episodes: Table,
    /// The PbRL agent's training and evaluation times.
    pub pbrl_times: PhaseTimes,
    pub baseline_times: Option<PhaseTimes>,
    /// For the next cell of the seed group (§6.6 only).
    pub carry: Option<Carry>,
    /// What the learned reward paid on the PbRL agent's own transitions, per outer iteration
    /// (`reward.csv`; a cell whose agent trains on no learned reward has none).
    pub reward: Option<Table>,
}

/// What r̂ paid on one agent's training transitions in one outer iteration, summed as they
/// were made.
#[derive(Debug, Clone)]
pub struct RewardRow {
    pub agent: &'static str,
    pub outer: usize,
    pub sums: RewardSums,
}

#[derive(Serialize)]
struct RewardKey {
    agent: &'static str,
    outer: usize,
}

/// Adds `sums` to the row of (`agent`, `outer`), the last one of `rows` or a new one.
pub fn add_reward(rows: &mut Vec<RewardRow>, agent: &'static str, outer: usize, sums: &RewardSums) {
    match rows.last_mut() {
        Some(r) if r.agent == agent && r.outer == outer => r.sums.merge(sums),
        _ => rows.push(RewardRow {
            agent,
            outer,
            sums: *sums,
        }),
    }
}

/// `reward.csv` of `rows`: per agent and outer iteration, r̂'s mean, standard deviation and
/// share of positive steps on the agent's own training transitions, and its Pearson
/// correlation with the true per-step reward there (docs/results-format.md); `None` without rows.
pub fn reward_table(rows: &[RewardRow]) -> Result<Option<Table>> {
    if rows.is_empty() {
        return Ok(None);
    }
    let csv = pbrl_results::csv::table(rows.iter().map(|r| {
        (
            RewardKey {
                agent: r.agent,
                outer: r.outer,
            },
            r.sums.summary(),
        )
    }))?;
    Ok(Some(Table {
        file: "reward.csv",
        csv,
    }))
}

/// What a cell hands to the next cell of its seed group under §6.6: the observation
/// statistics of the training environments (one per environment, or one shared by all under
/// the clean §6.3; empty on tasks without a normaliser). Every ε pass starts with
/// `reset(seed)`, which restores everything else an environment holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Carry {
    pub observation_rms: Vec<RunningMeanStd>,
}
