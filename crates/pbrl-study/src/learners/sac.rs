//! SAC in Algorithm 1: the paper's appendix E (docs/protocol.md §5, SAC paragraph).
//!
//! Per outer iteration, after the preference round (pairs acted by the SAC agent's stochastic
//! policy after the first; the study's `[sac] reward_scale`, by default the model's raw linear
//! output, is already in the cell's task): a fresh empty replay buffer and `steps_per_outer`
//! SAC steps on r̂, the first `learning_starts` of them with uniform random actions, the
//! training environment reset with the run seed. Evaluation every `eval_every` agent steps:
//! `eval_episodes` episodes on the true reward, each from its own random reset seed. The ε = 0
//! cell adds the task-reward SAC baseline after the outer loop: `baseline_steps` steps in one
//! continuous run (one buffer, one warm-up). No observation normalisation and no clipping
//! wrappers (§4).

use crate::cell_learner::{
    CellLearner, EpisodeRow, Evaluation, LearnerOutput, Progress, RewardRow, Table, add_reward,
    episodes_table, live_rows, reward_table,
};
use crate::config::CellSpec;
use crate::streams::{Agent, CellStreams, Purpose};
use crate::task::{SacCell, TaskConfig};
use anyhow::Result;
use pbrl_envs::{Action, Env, make};
use pbrl_learner::{RewardSource, RewardSums};
use pbrl_results::PhaseTimes;
use pbrl_results::csv::table;
use pbrl_sac::{Losses, Sac};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::Serialize;
use std::time::Instant;

/// One evaluation of one SAC agent, with the training statistics of the step before it.
#[derive(Debug, Clone)]
pub struct SacRow {
    pub point: Evaluation,
    /// `None` before the first update.
    pub losses: Option<Losses>,
    /// Training episodes that ended since the previous row, and their mean true return.
    pub episodes: Episodes,
    /// Those episodes one by one, each at the step it ended at.
    pub ended: Vec<EpisodeRow>,
    pub eval_secs: f64,
    /// Agent steps per second of wall time since the previous row (training only, the
    /// evaluation excluded).
    pub sps: f64,
}

/// The leading columns of `sac.csv` and `timing.csv`.
#[derive(Debug, Clone, Serialize)]
struct RowKey {
    agent: &'static str,
    outer: usize,
    steps: usize,
}

#[derive(Debug, Clone, Serialize)]
struct TimingRow {
    agent: &'static str,
    steps: usize,
    eval_secs: f64,
    sps: f64,
}

/// Training episodes that ended since the previous evaluation, and their mean true return
/// (NaN when none ended).
#[derive(Debug, Clone, Serialize)]
pub struct Episodes {
    pub train_episodes: usize,
    pub train_return_mean: f64,
}

/// `sac.csv` (losses NaN before the first update) and `timing.csv` of `rows`.
fn tables(rows: &[SacRow]) -> Result<(Table, Table)> {
    let nan = Losses::nan();
    let curves = table(rows.iter().map(|r| {
        let key = RowKey {
            agent: r.point.agent,
            outer: r.point.outer,
            steps: r.point.steps,
        };
        (
            key,
            &r.point.eval,
            r.losses.as_ref().unwrap_or(&nan),
            &r.episodes,
        )
    }))?;
    let timing = table(rows.iter().map(|r| {
        (TimingRow {
            agent: r.point.agent,
            steps: r.point.steps,
            eval_secs: r.eval_secs,
            sps: r.sps,
        },)
    }))?;
    Ok((
        Table {
            file: "sac.csv",
            csv: curves,
        },
        Table {
            file: "timing.csv",
            csv: timing,
        },
    ))
}

fn plain_env(task: &TaskConfig) -> Box<dyn Env> {
    make(&task.env_id).expect("task ids are checked when the config is loaded")
}

/// One SAC agent of a cell while it trains.
struct SacAgent {
    name: &'static str,
    sac: Sac,
    eval_rng: StdRng,
    times: PhaseTimes,
}

impl SacAgent {
    /// `steps` steps on `reward`, evaluating every `eval_every` of the agent's own steps.
    /// `times.rollout` gets the random warm-up steps, `times.update` the training steps
    /// (environment step and update).
    #[allow(clippy::too_many_arguments)]
    fn train(
        &mut self,
        outer: usize,
        steps: usize,
        cell: &SacCell,
        task: &TaskConfig,
        reward: &mut RewardSource<'_>,
        rows: &mut Vec<SacRow>,
        rewards: &mut Vec<RewardRow>,
        progress: &mut dyn Progress,
        label: &str,
    ) {
        let mut episodes: Vec<f64> = Vec::new();
        let mut ended: Vec<EpisodeRow> = Vec::new();
        let mut t = Instant::now();
        let mut since = self.sac.global_step;
        for k in 0..steps {
            let log = self.sac.step(reward);
            if let Some((r, t)) = log.learned {
                add_reward(rewards, self.name, outer, &RewardSums::of(&[r], &[t]));
            }
            if let Some((g, len)) = log.episode {
                episodes.push(g);
                ended.push(EpisodeRow {
                    agent: self.name,
                    steps: self.sac.global_step,
                    episodic_return: g,
                    episodic_length: len,
                });
            }
            if self.sac.global_step.is_multiple_of(cell.eval_every) {
                let train_secs = t.elapsed().as_secs_f64();
                if log.losses.is_some() {
                    self.times.update += train_secs;
                } else {
                    self.times.rollout += train_secs;
                }
                progress.phase(&format!("{label}: step {}/{steps}", k + 1));
                let te = Instant::now();
                let envs = (0..cell.eval_episodes).map(|_| plain_env(task)).collect();
                let seeds: Vec<Option<u64>> = (0..cell.eval_episodes)
                    .map(|_| Some(self.eval_rng.random_range(0..=65534u64)))
                    .collect();
                let eval = self.sac.evaluate(envs, &seeds, cell.eval_deterministic);
                let eval_secs = te.elapsed().as_secs_f64();
                self.times.evaluation += eval_secs;
                let n = episodes.len();
                rows.push(SacRow {
                    point: Evaluation {
                        agent: self.name,
                        outer,
                        steps: self.sac.global_step,
                        eval,
                    },
                    losses: log.losses,
                    episodes: Episodes {
                        train_episodes: n,
                        train_return_mean: if n == 0 {
                            f64::NAN
                        } else {
                            episodes.iter().sum::<f64>() / n as f64
                        },
                    },
                    ended: std::mem::take(&mut ended),
                    eval_secs,
                    sps: (self.sac.global_step - since) as f64 / train_secs,
                });
                let last = &rows[rows.len() - 1..];
                live_rows(progress, &last[0].ended, tables(last));
                episodes.clear();
                since = self.sac.global_step;
                t = Instant::now();
            }
        }
        self.times.update += t.elapsed().as_secs_f64();
    }
}

/// The SAC learner of an appendix-E cell.
pub(crate) struct SacLearner<'a> {
    spec: &'a CellSpec,
    cell: &'a SacCell,
    streams: &'a CellStreams,
    device: burn::tensor::Device,
    pbrl: SacAgent,
    rows: Vec<SacRow>,
    rewards: Vec<RewardRow>,
}

impl<'a> SacLearner<'a> {
    pub fn new(
        spec: &'a CellSpec,
        cell: &'a SacCell,
        streams: &'a CellStreams,
        device: &burn::tensor::Device,
    ) -> Result<Self> {
        cell.validate()?;
        let pbrl = SacAgent {
            name: "pbrl",
            sac: Self::new_sac(spec, cell, streams, device, Agent::Pbrl)?,
            eval_rng: streams.rng(Agent::Pbrl, Purpose::Evaluation),
            times: PhaseTimes::default(),
        };
        Ok(SacLearner {
            spec,
            cell,
            streams,
            device: device.clone(),
            pbrl,
            rows: Vec::new(),
            rewards: Vec::new(),
        })
    }

    fn new_sac(
        spec: &CellSpec,
        cell: &SacCell,
        streams: &CellStreams,
        device: &burn::tensor::Device,
        agent: Agent,
    ) -> Result<Sac> {
        Sac::new(
            cell.config.clone(),
            plain_env(&spec.task),
            spec.seed,
            streams.rng(agent, Purpose::Learner),
            device,
        )
        .map_err(Into::into)
    }
}

impl CellLearner for SacLearner<'_> {
    fn pair_env(&self) -> Box<dyn Env> {
        plain_env(&self.spec.task)
    }

    fn pair_action(&mut self, obs: &[f64], _rng: &mut StdRng) -> Action {
        // SAC's stochastic policy draws from the agent's own stream.
        let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        let a = self.pbrl.sac.act_batch(&o, false);
        Action::Continuous(a.into_iter().map(f64::from).collect())
    }

    fn train_outer(
        &mut self,
        d: usize,
        reward: &mut RewardSource<'_>,
        progress: &mut dyn Progress,
    ) -> Result<()> {
        let task = &self.spec.task;
        self.pbrl.sac.reset_buffer();
        self.pbrl.sac.reset_env(self.spec.seed);
        let label = format!("outer {}/{}: SAC", d + 1, task.outer_iterations);
        self.pbrl.train(
            d,
            self.cell.steps_per_outer,
            self.cell,
            task,
            reward,
            &mut self.rows,
            &mut self.rewards,
            progress,
            &label,
        );
        Ok(())
    }

    fn finish(mut self: Box<Self>, progress: &mut dyn Progress) -> Result<LearnerOutput> {
        let baseline_times = if self.spec.baseline {
            let mut base = SacAgent {
                name: "baseline",
                sac: Self::new_sac(
                    self.spec,
                    self.cell,
                    self.streams,
                    &self.device,
                    Agent::Baseline,
                )?,
                eval_rng: self.streams.rng(Agent::Baseline, Purpose::Evaluation),
                times: PhaseTimes::default(),
            };
            base.train(
                0,
                self.cell.baseline_steps,
                self.cell,
                &self.spec.task,
                &mut RewardSource::Env,
                &mut self.rows,
                &mut self.rewards,
                progress,
                "baseline SAC",
            );
            Some(base.times)
        } else {
            None
        };
        let (curves, timing) = tables(&self.rows)?;
        let ended: Vec<EpisodeRow> = self.rows.iter().flat_map(|r| r.ended.clone()).collect();
        Ok(LearnerOutput {
            evals: self.rows.iter().map(|r| r.point.clone()).collect(),
            curves,
            timing,
            episodes: episodes_table(&ended)?,
            pbrl_times: self.pbrl.times,
            baseline_times,
            carry: None,
            reward: reward_table(&self.rewards)?,
        })
    }
}
