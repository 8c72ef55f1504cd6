//! The paper's appendix E: Algorithm 1 with SAC instead of PPO on the MuJoCo tasks
//! (docs/protocol.md §5, SAC paragraph), for one cell.
//!
//! Per outer iteration: pairs (random actions in the first, the SAC agent's stochastic policy
//! afterwards) → teacher → reward-model training (the study's `[sac] reward_scale`, by default
//! the model's raw linear output, is already in the cell's task) → a fresh empty
//! replay buffer and `steps_per_outer` SAC steps on r̂, the first `learning_starts` of them with
//! uniform random actions, the training environment reset with the run seed. Evaluation every
//! `eval_every` agent steps: `eval_episodes` episodes on the true reward, each from its own random
//! reset seed. The ε = 0 cell adds the task-reward SAC baseline: `baseline_steps` steps in one
//! continuous run (one buffer, one warm-up). No observation normalisation and no clipping
//! wrappers (§4).

use crate::algorithm1::{
    OuterRow, PairRngs, PhaseTimes, TaskConfig, preference_round, teacher_and_training,
};
use crate::config::CellSpec;
use crate::streams::{Agent, Purpose};
use anyhow::Result;
use pbrl_envs::{Action, Env, make};
use pbrl_ppo::{EvalStats, RewardSource};
use pbrl_reward::RewardTrainer;
use pbrl_reward::model::ActionEncoding;
use pbrl_sac::{Losses, Sac, SacConfig};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The SAC settings of one appendix-E cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacCell {
    pub config: SacConfig,
    /// SAC steps per outer iteration (the authors' README: 15,000).
    pub steps_per_outer: usize,
    /// Agent steps between evaluations.
    pub eval_every: usize,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Evaluate with `tanh(mean)` instead of the stochastic policy.
    pub eval_deterministic: bool,
    /// Steps of the task-reward baseline, one continuous run.
    pub baseline_steps: usize,
}

impl SacCell {
    /// docs/protocol.md §5: 15,000 steps per outer iteration (5,000 random), evaluation every 500
    /// steps on 10 episodes, a 58,001-step baseline.
    pub fn paper() -> Self {
        SacCell {
            config: SacConfig::paper(),
            steps_per_outer: 15_000,
            eval_every: 500,
            eval_episodes: 10,
            eval_deterministic: false,
            baseline_steps: 58_001,
        }
    }

    pub fn validate(&self) -> Result<()> {
        self.config.validate()?;
        for (k, v) in [
            ("steps_per_outer", self.steps_per_outer),
            ("eval_every", self.eval_every),
            ("eval_episodes", self.eval_episodes),
            ("baseline_steps", self.baseline_steps),
        ] {
            anyhow::ensure!(v >= 1, "[sac] {k} = 0; it must be at least 1");
        }
        Ok(())
    }
}

/// One evaluation of one SAC agent, with the training statistics of the step before it.
#[derive(Debug, Clone, Serialize)]
pub struct SacRow {
    pub agent: &'static str,
    pub outer: usize,
    pub steps: usize,
    pub eval: EvalStats,
    pub losses: Option<Losses>,
    /// Training episodes that ended since the previous row, and their mean true return.
    pub train_episodes: usize,
    pub train_return_mean: f64,
    pub eval_secs: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SacCellResult {
    pub rows: Vec<SacRow>,
    pub outer: Vec<OuterRow>,
    pub pbrl_times: PhaseTimes,
    pub baseline_times: Option<PhaseTimes>,
}

fn plain_env(task: &TaskConfig) -> Box<dyn Env> {
    make(&task.env_id).expect("task ids are checked when the config is loaded")
}

/// Trains `agent` for `steps` steps, evaluating every `eval_every` of its own steps.
#[allow(clippy::too_many_arguments)]
fn train(
    agent: &mut Sac,
    name: &'static str,
    outer: usize,
    steps: usize,
    cell: &SacCell,
    task: &TaskConfig,
    reward: &mut RewardSource<'_>,
    eval_rng: &mut StdRng,
    times: &mut PhaseTimes,
    rows: &mut Vec<SacRow>,
    progress: &mut dyn FnMut(&str),
    label: &str,
) {
    let mut episodes: Vec<f64> = Vec::new();
    let mut t = Instant::now();
    for k in 0..steps {
        let log = agent.step(reward);
        if let Some((g, _)) = log.episode {
            episodes.push(g);
        }
        if agent.global_step.is_multiple_of(cell.eval_every) {
            let train_secs = t.elapsed().as_secs_f64();
            if log.losses.is_some() {
                times.ppo_update += train_secs;
            } else {
                times.rollout += train_secs;
            }
            progress(&format!("{label}: step {}/{steps}", k + 1));
            let te = Instant::now();
            let envs = (0..cell.eval_episodes).map(|_| plain_env(task)).collect();
            let seeds: Vec<Option<u64>> = (0..cell.eval_episodes)
                .map(|_| Some(eval_rng.random_range(0..=65534u64)))
                .collect();
            let eval = agent.evaluate(envs, &seeds, cell.eval_deterministic);
            let eval_secs = te.elapsed().as_secs_f64();
            times.evaluation += eval_secs;
            let n = episodes.len();
            rows.push(SacRow {
                agent: name,
                outer,
                steps: agent.global_step,
                eval,
                losses: log.losses,
                train_episodes: n,
                train_return_mean: if n == 0 {
                    f64::NAN
                } else {
                    episodes.iter().sum::<f64>() / n as f64
                },
                eval_secs,
            });
            episodes.clear();
            t = Instant::now();
        }
    }
    times.ppo_update += t.elapsed().as_secs_f64();
}

/// Runs one appendix-E cell. `spec.task` supplies the pairs, segment length, reward model (its
/// output is used raw) and reward training; `cell` (its `spec.sac`) the SAC side.
pub fn run_sac_cell(
    spec: &CellSpec,
    cell: &SacCell,
    device: &burn::tensor::Device,
    progress: &mut dyn FnMut(&str),
) -> Result<SacCellResult> {
    cell.validate()?;
    let (task, seed) = (&spec.task, spec.seed);
    let (teacher, train_cfg) = teacher_and_training(spec)?;
    let streams = spec.streams();
    let mut rngs = PairRngs::of(&streams);
    let mut act_rng = streams.rng(Agent::Pbrl, Purpose::PairActions);
    let mut eval_rng = streams.rng(Agent::Pbrl, Purpose::Evaluation);
    let new_sac = |agent| {
        Sac::new(
            cell.config.clone(),
            plain_env(task),
            seed,
            streams.rng(agent, Purpose::Learner),
            device,
        )
    };
    let mut agent = new_sac(Agent::Pbrl)?;
    let probe = plain_env(task);
    let space = probe.action_space().clone();
    let mut trainer = RewardTrainer::new(
        &task.reward_model,
        train_cfg,
        probe.observation_space().flat_dim(),
        ActionEncoding::from_space(&space),
        device,
        streams.rng(Agent::Pbrl, Purpose::RewardModel),
    )?;
    let mut result = SacCellResult {
        rows: Vec::new(),
        outer: Vec::new(),
        pbrl_times: PhaseTimes::default(),
        baseline_times: None,
    };
    let d_total = task.outer_iterations;
    for d in 0..d_total {
        let make_env = || plain_env(task);
        let mut policy = |obs: &[f64]| -> Action {
            if d == 0 {
                space.sample(&mut act_rng)
            } else {
                let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
                let a = agent.act_batch(&o, false);
                Action::Continuous(a.into_iter().map(f64::from).collect())
            }
        };
        let row = preference_round(
            task,
            d,
            &teacher,
            &mut trainer,
            &mut rngs,
            &make_env,
            &mut policy,
            &mut result.pbrl_times,
            progress,
        )?;
        result.outer.push(row);
        agent.reset_buffer();
        agent.reset_env(seed);
        let mut reward = |obs: &[f32], actions: &[Action]| trainer.reward(obs, actions);
        let label = format!("outer {}/{d_total}: SAC", d + 1);
        train(
            &mut agent,
            "pbrl",
            d,
            cell.steps_per_outer,
            cell,
            task,
            &mut RewardSource::Learned(&mut reward),
            &mut eval_rng,
            &mut result.pbrl_times,
            &mut result.rows,
            progress,
            &label,
        );
    }
    if spec.baseline {
        let mut base = new_sac(Agent::Baseline)?;
        let mut base_eval_rng = streams.rng(Agent::Baseline, Purpose::Evaluation);
        let mut times = PhaseTimes::default();
        train(
            &mut base,
            "baseline",
            0,
            cell.baseline_steps,
            cell,
            task,
            &mut RewardSource::Env,
            &mut base_eval_rng,
            &mut times,
            &mut result.rows,
            progress,
            "baseline SAC",
        );
        result.baseline_times = Some(times);
    }
    Ok(result)
}
