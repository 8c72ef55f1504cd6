//! PPO in Algorithm 1 (the paper's learner): the PbRL agent and, in the ε = 0 cell, the
//! task-reward baseline, which trains first in every outer iteration.
//!
//! Under quirk 6 (`shared_training_env`) the cells of a (task, seed) form a *seed group*: one
//! training environment, with its observation statistics, is handed from cell to cell in the
//! study's ε order (the carried state, [`Carry`], is saved with each cell so a group resumes
//! at any cell), and in the ε = 0 cell the baseline trains on it first in every outer
//! iteration, continuing where the previous agent left it.

use crate::cell_learner::{
    Carry, CellLearner, EpisodeRow, Evaluation, LearnerOutput, Progress, RewardRow, Table,
    add_reward, episodes_table, live_rows, reward_table,
};
use crate::config::CellSpec;
use crate::streams::{Agent, CellStreams, Purpose};
use crate::task::{Quirks, TaskConfig};
use anyhow::Result;
use pbrl_envs::wrappers::{NormalizeObservation, SharedRms};
use pbrl_envs::{Action, Env, make};
use pbrl_learner::{EvalStats, RewardSource};
use pbrl_ppo::{IterationLog, Ppo, evaluate};
use pbrl_results::PhaseTimes;
use pbrl_results::csv::table;
use rand::RngExt;
use rand::rngs::StdRng;
use serde::Serialize;
use std::time::Instant;

/// One PPO iteration of one agent, with the evaluation that followed it.
#[derive(Debug, Clone)]
pub struct PpoRow {
    pub point: Evaluation,
    /// Global PPO iteration, 1-based.
    pub iteration: usize,
    pub log: IterationLog,
    /// Wall time of the evaluation.
    pub eval_secs: f64,
}

/// The leading columns of `ppo.csv`; the evaluation's, [`pbrl_ppo::UpdateStats`]' and
/// [`Episodes`]' follow.
#[derive(Serialize)]
struct RowKey {
    agent: &'static str,
    outer: usize,
    iteration: usize,
    steps: usize,
}

/// Training episodes that ended in the iteration's rollout, and their mean true return (NaN
/// when none ended).
#[derive(Serialize)]
struct Episodes {
    train_episodes: usize,
    train_return_mean: f64,
}

impl Episodes {
    fn of(episodes: &[(f64, usize)]) -> Self {
        let n = episodes.len();
        Episodes {
            train_episodes: n,
            train_return_mean: if n == 0 {
                f64::NAN
            } else {
                episodes.iter().map(|e| e.0).sum::<f64>() / n as f64
            },
        }
    }
}

/// The leading columns of `timing.csv`; [`pbrl_ppo::IterationTimes`]' and [`EvalTime`]'s
/// follow.
#[derive(Serialize)]
struct TimingKey {
    agent: &'static str,
    iteration: usize,
}

#[derive(Serialize)]
struct EvalTime {
    eval_secs: f64,
    /// Environment steps the evaluation simulated (its episodes' lengths).
    eval_steps: usize,
}

/// `ppo.csv` and `timing.csv` of `rows`.
fn tables(rows: &[PpoRow]) -> Result<(Table, Table)> {
    let curves = table(rows.iter().map(|r| {
        let key = RowKey {
            agent: r.point.agent,
            outer: r.point.outer,
            iteration: r.iteration,
            steps: r.point.steps,
        };
        (
            key,
            &r.point.eval,
            &r.log.stats,
            Episodes::of(&r.log.episodes),
        )
    }))?;
    let timing = table(rows.iter().map(|r| {
        let key = TimingKey {
            agent: r.point.agent,
            iteration: r.iteration,
        };
        let eval = EvalTime {
            eval_secs: r.eval_secs,
            eval_steps: r.point.eval.lengths.iter().sum(),
        };
        (key, &r.log.times, eval)
    }))?;
    Ok((
        Table {
            file: "ppo.csv",
            csv: curves,
        },
        Table {
            file: "timing.csv",
            csv: timing,
        },
    ))
}

/// The training episodes of `rows`, each at its iteration's step count.
fn episode_rows(rows: &[PpoRow]) -> Vec<EpisodeRow> {
    rows.iter()
        .flat_map(|r| {
            r.log.episodes.iter().map(|&(ret, len)| EpisodeRow {
                agent: r.point.agent,
                steps: r.point.steps,
                episodic_return: ret,
                episodic_length: len,
            })
        })
        .collect()
}

fn add_iteration(times: &mut PhaseTimes, row: &PpoRow) {
    let t = &row.log.times;
    times.rollout += t.rollout_secs + t.reward_secs;
    times.update += t.update_secs;
    times.evaluation += row.eval_secs;
}

/// The observation statistics behind one set of training environments: none on tasks
/// without a normaliser; else one per environment (paper §6.3), or one for all of them that
/// pair collection and evaluation use too (clean §6.3).
#[derive(Debug, Clone)]
struct Normalisers {
    handles: Vec<SharedRms>,
    shared: bool,
}

impl Normalisers {
    fn new(task: &TaskConfig, quirks: &Quirks, carry: Option<&Carry>) -> anyhow::Result<Self> {
        let shared = quirks.shared_normalizer;
        let count = match (task.normalises_observations(), shared) {
            (false, _) => 0,
            (true, true) => 1,
            (true, false) => task.ppo.num_envs,
        };
        let dim = make(&task.env_id)
            .expect("task ids are checked when the config is loaded")
            .observation_space()
            .flat_dim();
        let handles: Vec<SharedRms> = (0..count)
            .map(|_| NormalizeObservation::<Box<dyn Env>>::new_shared_rms(dim))
            .collect();
        if let Some(c) = carry {
            anyhow::ensure!(
                c.observation_rms.len() == count
                    && c.observation_rms.iter().all(|r| r.mean.len() == dim),
                "the carried state holds {} observation statistics; this cell needs {count} of \
                 dimension {dim}",
                c.observation_rms.len()
            );
            for (h, r) in handles.iter().zip(&c.observation_rms) {
                *h.lock().expect("normaliser lock") = r.clone();
            }
        }
        Ok(Normalisers { handles, shared })
    }

    /// The training environments, one per `num_envs`; the baseline's with the task's reward
    /// normalisation where its stack has one.
    fn train_envs(&self, task: &TaskConfig, baseline: bool) -> Vec<Box<dyn Env>> {
        (0..task.ppo.num_envs)
            .map(|i| {
                let h = self
                    .handles
                    .get(if self.shared { 0 } else { i })
                    .map(|r| (r, true));
                if baseline {
                    task.make_baseline_env(h)
                } else {
                    task.make_env(h)
                }
            })
            .collect()
    }

    /// The statistics pair collection and evaluation use (clean §6.3); `None`: a fresh
    /// normaliser per environment (paper).
    fn agent_rms(&self) -> Option<&SharedRms> {
        self.handles.first().filter(|_| self.shared)
    }

    fn carry(&self) -> Carry {
        Carry {
            observation_rms: self
                .handles
                .iter()
                .map(|h| h.lock().expect("normaliser lock").clone())
                .collect(),
        }
    }
}

fn eval_agent(
    task: &TaskConfig,
    ppo: &Ppo,
    rms: Option<&SharedRms>,
    seed: u64,
    quirks: &Quirks,
    rng: &mut StdRng,
) -> (EvalStats, f64) {
    let t = Instant::now();
    // Frozen statistics during evaluation (clean §6.3); a fresh normaliser per episode (paper).
    let envs = (0..task.eval_episodes)
        .map(|_| task.make_env(rms.map(|r| (r, false))))
        .collect();
    let seeds: Vec<Option<u64>> = (0..task.eval_episodes)
        .map(|_| {
            Some(if quirks.eval_same_start {
                seed
            } else {
                rng.random_range(0..=65534)
            })
        })
        .collect();
    let stats = evaluate(ppo.host_agent(), envs, &seeds, false, rng);
    (stats, t.elapsed().as_secs_f64())
}

/// The evaluation columns of an iteration that was not evaluated: NaN (readers skip them).
fn not_evaluated() -> EvalStats {
    EvalStats {
        returns: Vec::new(),
        lengths: Vec::new(),
        mean: f64::NAN,
        std: f64::NAN,
        min: f64::NAN,
        max: f64::NAN,
    }
}

/// One agent of a cell while it trains: its learner, the statistics it evaluates with, and
/// its evaluation stream.
struct PpoAgent {
    name: &'static str,
    ppo: Ppo,
    rms: Option<SharedRms>,
    eval_rng: StdRng,
    times: PhaseTimes,
}

impl PpoAgent {
    /// One outer iteration's PPO iterations, `first..first + ppo_iterations` (global,
    /// 1-based), on `reward`, each followed by an evaluation every `eval_every` iterations and
    /// at the round's last; what r̂ paid goes into `rewards`.
    #[allow(clippy::too_many_arguments)]
    fn train(
        &mut self,
        spec: &CellSpec,
        d: usize,
        first: usize,
        reward: &mut RewardSource<'_>,
        rows: &mut Vec<PpoRow>,
        rewards: &mut Vec<RewardRow>,
        progress: &mut dyn Progress,
    ) {
        let task = &spec.task;
        let total = task.outer_iterations * task.ppo_iterations;
        let PpoAgent {
            name,
            ppo,
            rms,
            eval_rng,
            times,
        } = self;
        progress.phase(&format!(
            "outer {}/{}: {name} PPO iteration {first}/{total}",
            d + 1,
            task.outer_iterations,
        ));
        ppo.train(
            first..first + task.ppo_iterations,
            total,
            reward,
            |ppo, k, log| {
                if let Some(sums) = &log.learned {
                    add_reward(rewards, name, d, sums);
                }
                // Every `eval_every`-th iteration of the outer iteration, and its last.
                let nth = k + 1 - first;
                let (eval, eval_secs) =
                    if nth.is_multiple_of(task.eval_every) || nth == task.ppo_iterations {
                        eval_agent(task, ppo, rms.as_ref(), spec.seed, &spec.quirks, eval_rng)
                    } else {
                        (not_evaluated(), 0.0)
                    };
                let row = PpoRow {
                    point: Evaluation {
                        agent: name,
                        outer: d,
                        steps: log.global_step,
                        eval,
                    },
                    iteration: k,
                    log,
                    eval_secs,
                };
                add_iteration(times, &row);
                rows.push(row);
                let last = &rows[rows.len() - 1..];
                live_rows(progress, &episode_rows(last), tables(last));
                if k + 1 < first + task.ppo_iterations {
                    progress.phase(&format!(
                        "outer {}/{}: {name} PPO iteration {}/{total}",
                        d + 1,
                        task.outer_iterations,
                        k + 1
                    ));
                }
            },
        );
    }
}

/// The PPO learner of a cell: the PbRL agent, the baseline (ε = 0 cells), the rows.
pub(crate) struct PpoLearner<'a> {
    spec: &'a CellSpec,
    norms: Normalisers,
    pbrl: PpoAgent,
    baseline: Option<PpoAgent>,
    rows: Vec<PpoRow>,
    rewards: Vec<RewardRow>,
}

impl<'a> PpoLearner<'a> {
    pub fn new(
        spec: &'a CellSpec,
        carry: Option<&Carry>,
        streams: &CellStreams,
        device: &burn::tensor::Device,
    ) -> Result<Self> {
        let (task, seed, quirks) = (&spec.task, spec.seed, &spec.quirks);
        let norms = Normalisers::new(task, quirks, carry)?;
        let new_ppo = |envs, agent| {
            Ppo::new(
                task.ppo.clone(),
                envs,
                seed,
                streams.rng(agent, Purpose::Learner),
                device,
            )
        };
        let pbrl = PpoAgent {
            name: "pbrl",
            ppo: new_ppo(norms.train_envs(task, false), Agent::Pbrl)?,
            rms: norms.agent_rms().cloned(),
            eval_rng: streams.rng(Agent::Pbrl, Purpose::Evaluation),
            times: PhaseTimes::default(),
        };
        // The baseline's own environments; under §6.6 it trains on the PbRL agent's instead
        // and these stand by, untouched after their reset.
        let base_norms = Normalisers::new(task, quirks, None)?;
        let baseline = if spec.baseline {
            Some(PpoAgent {
                name: "baseline",
                ppo: new_ppo(base_norms.train_envs(task, true), Agent::Baseline)?,
                rms: if quirks.shared_training_env {
                    norms.agent_rms().cloned()
                } else {
                    base_norms.agent_rms().cloned()
                },
                eval_rng: streams.rng(Agent::Baseline, Purpose::Evaluation),
                times: PhaseTimes::default(),
            })
        } else {
            None
        };
        Ok(PpoLearner {
            spec,
            norms,
            pbrl,
            baseline,
            rows: Vec::new(),
            rewards: Vec::new(),
        })
    }
}

impl CellLearner for PpoLearner<'_> {
    fn pair_env(&self) -> Box<dyn Env> {
        // A fresh environment for every pair; its normaliser is fresh too (paper §6.3) or
        // the agent's (clean).
        self.spec
            .task
            .make_env(self.norms.agent_rms().map(|r| (r, true)))
    }

    fn pair_action(&mut self, obs: &[f64], rng: &mut StdRng) -> Action {
        let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
        self.pbrl.ppo.host_agent().action(&o, false, rng)
    }

    fn train_outer(
        &mut self,
        d: usize,
        reward: &mut RewardSource<'_>,
        progress: &mut dyn Progress,
    ) -> Result<()> {
        let spec = self.spec;
        let first = d * spec.task.ppo_iterations + 1;
        if let Some(base) = &mut self.baseline {
            // The task-reward baseline trains first. Under §6.6 it continues on the shared
            // environment exactly where the previous agent left it (no reset); otherwise on
            // its own environment, reset once when it was made.
            let shared = spec.quirks.shared_training_env;
            if shared {
                base.ppo.exchange_envs(&mut self.pbrl.ppo);
            }
            base.train(
                spec,
                d,
                first,
                &mut RewardSource::Env,
                &mut self.rows,
                &mut self.rewards,
                progress,
            );
            if shared {
                base.ppo.exchange_envs(&mut self.pbrl.ppo);
            }
        }
        // The PbRL agent's training env is reset with the run seed every outer iteration (the
        // paper's structure), or only before the first with `continue_envs`.
        if d == 0 || !spec.quirks.continue_envs {
            self.pbrl.ppo.reset_envs(spec.seed);
        }
        self.pbrl.train(
            spec,
            d,
            first,
            reward,
            &mut self.rows,
            &mut self.rewards,
            progress,
        );
        Ok(())
    }

    fn finish(self: Box<Self>, _progress: &mut dyn Progress) -> Result<LearnerOutput> {
        let (curves, timing) = tables(&self.rows)?;
        Ok(LearnerOutput {
            evals: self
                .rows
                .iter()
                .filter(|r| !r.point.eval.mean.is_nan())
                .map(|r| r.point.clone())
                .collect(),
            curves,
            timing,
            episodes: episodes_table(&episode_rows(&self.rows))?,
            pbrl_times: self.pbrl.times,
            baseline_times: self.baseline.map(|b| b.times),
            carry: self
                .spec
                .quirks
                .shared_training_env
                .then(|| self.norms.carry()),
            reward: reward_table(&self.rewards)?,
        })
    }
}
