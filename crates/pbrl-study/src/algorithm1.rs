//! Algorithm 1 of the paper as the authors ran it (protocol.md §2), for one cell
//! (task, seed, ε): D outer iterations of (collect pairs → label → corrupt → train the reward
//! model → 48 PPO iterations on r̂, evaluated after each), plus, when asked (the ε = 0 cell),
//! the task-reward PPO baseline.
//!
//! Quirks 1–4 of protocol.md §6 are switches ([`Quirks`]); quirk 5 (accuracy against the
//! corrupted labels only) is not a run switch: every cell records the accuracy against both the
//! delivered and the true labels, and the correlation of r̂ with the true reward.

use pbrl_envs::wrappers::{
    ClipAction, ClipObservation, ClipReward, NormalizeObservation, RecordEpisodeStatistics,
    SharedRms,
};
use pbrl_envs::{Action, Env, make};
use pbrl_ppo::{EvalStats, IterationLog, Ppo, PpoConfig, RewardSource, evaluate};
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::{
    OutputScale, RewardModelConfig, RewardTrainer, TeacherConfig, TieRule, TrainConfig,
    TrainReport, collect_pair,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The switches of protocol.md §6 that this module implements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quirks {
    /// §6.1: ties "A preferred" and immune to corruption (paper), dropped, or 0.5.
    pub ties: TieRule,
    /// §6.2: padded rows add r̂ (paper: `false`) or are masked out.
    pub mask_padding: bool,
    /// §6.3 (MuJoCo tasks): `false` (paper) builds a fresh observation normaliser for every
    /// pair and every evaluation episode; `true` keeps one per agent, updated by its training
    /// environment and segment collection, frozen during evaluation.
    pub shared_normalizer: bool,
    /// §6.4: every evaluation episode starts from `reset(run seed)` (paper: `true`).
    pub eval_same_start: bool,
}

impl Quirks {
    pub fn paper() -> Self {
        Quirks {
            ties: TieRule::FirstPreferred,
            mask_padding: false,
            shared_normalizer: false,
            eval_same_start: true,
        }
    }

    pub fn clean() -> Self {
        Quirks {
            ties: TieRule::Drop,
            mask_padding: true,
            shared_normalizer: true,
            eval_same_start: false,
        }
    }
}

/// Everything one task's cells need (protocol.md §1–§5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    pub env_id: String,
    /// D.
    pub outer_iterations: usize,
    /// PPO iterations per outer iteration.
    pub ppo_iterations: usize,
    /// Pairs collected per outer iteration.
    pub pairs: usize,
    pub segment_len: usize,
    pub reward_model: RewardModelConfig,
    pub reward_train: TrainConfig,
    pub ppo: PpoConfig,
    pub eval_episodes: usize,
    /// MuJoCo tasks: clip the reward to this range, clip actions, normalise observations
    /// and clip them to ±10 (protocol.md §4); `None` for the discrete tasks.
    pub reward_clip: Option<(f64, f64)>,
}

impl TaskConfig {
    /// The paper's configuration of `env_id`.
    pub fn paper(env_id: &str) -> Option<Self> {
        let (continuous, pairs, reward_lr, scale, clip) = match env_id {
            "CartPole-v1" => (
                false,
                125,
                1e-4,
                OutputScale::Sigmoid { min: 0.0, max: 1.0 },
                None,
            ),
            "Acrobot-v1" => (false, 125, 1e-4, OutputScale::NegSigmoid, None),
            "InvertedPendulum-v4" => (
                true,
                250,
                3e-5,
                OutputScale::Sigmoid { min: 0.0, max: 1.0 },
                Some((0.0, 1.0)),
            ),
            "HalfCheetah-v4" => (
                true,
                250,
                3e-5,
                OutputScale::Sigmoid {
                    min: -10.0,
                    max: 10.0,
                },
                Some((-10.0, 10.0)),
            ),
            _ => return None,
        };
        Some(TaskConfig {
            env_id: env_id.to_string(),
            outer_iterations: 4,
            ppo_iterations: 48,
            pairs,
            segment_len: 50,
            reward_model: RewardModelConfig::paper(scale),
            reward_train: TrainConfig::paper(reward_lr),
            ppo: PpoConfig::paper(continuous),
            eval_episodes: 20,
            reward_clip: clip,
        })
    }

    /// PPO environment steps per outer iteration.
    pub fn steps_per_outer(&self) -> usize {
        self.ppo_iterations * self.ppo.batch_size()
    }

    /// A fresh environment with the task's wrappers; `RecordEpisodeStatistics` sits on the
    /// (clipped) environment reward, so recorded returns are the ground truth of protocol.md §2.
    /// `norm`: the observation statistics to use and whether this environment updates them
    /// (`None`: a normaliser of its own, the paper's behaviour).
    pub fn make_env(&self, norm: Option<(&SharedRms, bool)>) -> Box<dyn Env> {
        let env = make(&self.env_id).expect("task ids are checked when the config is loaded");
        match self.reward_clip {
            None => Box::new(RecordEpisodeStatistics::new(env)),
            Some((lo, hi)) => {
                let env =
                    ClipAction::new(RecordEpisodeStatistics::new(ClipReward::new(env, lo, hi)));
                let norm = match norm {
                    None => NormalizeObservation::new(env),
                    Some((rms, update)) => {
                        let mut n = NormalizeObservation::shared(env, rms.clone());
                        n.set_update(update);
                        n
                    }
                };
                Box::new(ClipObservation::new(norm, -10.0, 10.0))
            }
        }
    }
}

/// One PPO iteration of one agent, with the evaluation that followed it.
#[derive(Debug, Clone, Serialize)]
pub struct PpoRow {
    /// `"pbrl"` or `"baseline"`.
    pub agent: &'static str,
    pub outer: usize,
    /// Global PPO iteration, 1-based.
    pub iteration: usize,
    pub steps: usize,
    pub eval: EvalStats,
    pub log: IterationLog,
    /// Wall time of the evaluation.
    pub eval_secs: f64,
}

/// One outer iteration's preference data and reward-model training.
#[derive(Debug, Clone, Serialize)]
pub struct OuterRow {
    pub outer: usize,
    pub pairs: usize,
    pub ties: usize,
    pub report: TrainReport,
    pub collect_secs: f64,
    pub train_secs: f64,
}

/// Wall time of one agent's phases, in seconds. In appendix-E (SAC) cells `rollout` holds the
/// random warm-up steps and `ppo_update` the training steps (environment step and SAC update).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    pub pair_collection: f64,
    pub reward_training: f64,
    /// Environment steps, acting, and (PbRL) the learned reward of every step.
    pub rollout: f64,
    pub ppo_update: f64,
    pub evaluation: f64,
}

impl PhaseTimes {
    pub fn total(&self) -> f64 {
        self.pair_collection
            + self.reward_training
            + self.rollout
            + self.ppo_update
            + self.evaluation
    }

    fn add_iteration(&mut self, row: &PpoRow) {
        self.rollout += row.log.rollout_secs + row.log.reward_secs;
        self.ppo_update += row.log.update_secs;
        self.evaluation += row.eval_secs;
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct CellResult {
    pub ppo: Vec<PpoRow>,
    pub outer: Vec<OuterRow>,
    pub pbrl_times: PhaseTimes,
    pub baseline_times: Option<PhaseTimes>,
}

/// Independent streams derived from the cell's seed, one per use, so that adding draws to one
/// use never shifts another.
pub(crate) fn stream(seed: u64, purpose: u64) -> StdRng {
    StdRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ purpose)
}

/// The teacher of a cell (the paper's, with ε and the tie rule) and its reward training
/// (the task's, with the padding switch).
pub(crate) fn teacher_and_training(
    task: &TaskConfig,
    epsilon: f64,
    quirks: &Quirks,
) -> anyhow::Result<(TeacherConfig, TrainConfig)> {
    let teacher = TeacherConfig {
        ties: quirks.ties,
        ..TeacherConfig::paper(epsilon)
    };
    teacher.validate()?;
    let train = TrainConfig {
        mask_padding: quirks.mask_padding,
        segment_len: task.segment_len,
        ..task.reward_train.clone()
    };
    Ok((teacher, train))
}

/// The generators of one preference round.
pub(crate) struct PairRngs {
    pub pairs: StdRng,
    pub teacher: StdRng,
}

/// Steps 1–4 of Algorithm 1 for outer iteration `d`: `task.pairs` pairs from fresh
/// environments (`make_env`) and random reset seeds, acted by `policy`, labelled and corrupted
/// by `teacher`, then one reward-model training call. Records the phases' wall time.
#[allow(clippy::too_many_arguments)]
pub(crate) fn preference_round(
    task: &TaskConfig,
    d: usize,
    teacher: &TeacherConfig,
    trainer: &mut RewardTrainer,
    rngs: &mut PairRngs,
    make_env: &dyn Fn() -> Box<dyn Env>,
    policy: &mut dyn FnMut(&[f64]) -> Action,
    times: &mut PhaseTimes,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<OuterRow> {
    let d_total = task.outer_iterations;
    progress(&format!(
        "outer {}/{d_total}: collecting {} pairs",
        d + 1,
        task.pairs
    ));
    let t = Instant::now();
    let mut pairs = Vec::with_capacity(task.pairs);
    for _ in 0..task.pairs {
        let reset_seed = rngs.pairs.random_range(0..=65534u64);
        let mut env = make_env();
        let (a, b) = collect_pair(&mut *env, reset_seed, task.segment_len, &mut *policy);
        if let Some(p) = teacher.label(a, b, &mut rngs.teacher) {
            pairs.push(p);
        }
    }
    let collect_secs = t.elapsed().as_secs_f64();
    progress(&format!(
        "outer {}/{d_total}: training the reward model",
        d + 1
    ));
    let t = Instant::now();
    let report = trainer.train(&pairs)?;
    let train_secs = t.elapsed().as_secs_f64();
    times.pair_collection += collect_secs;
    times.reward_training += train_secs;
    Ok(OuterRow {
        outer: d,
        pairs: pairs.len(),
        ties: pairs.iter().filter(|p| p.tie).count(),
        report,
        collect_secs,
        train_secs,
    })
}

/// One agent's observation statistics under the clean §6.3 (`None` under the paper's).
fn agent_rms(task: &TaskConfig, quirks: &Quirks) -> Option<SharedRms> {
    (quirks.shared_normalizer && task.reward_clip.is_some()).then(|| {
        let dim = make(&task.env_id)
            .expect("task ids are checked when the config is loaded")
            .observation_space()
            .flat_dim();
        NormalizeObservation::<Box<dyn Env>>::new_shared_rms(dim)
    })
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

/// Runs one cell. `progress` hears a short phase description as the cell advances.
pub fn run_cell(
    task: &TaskConfig,
    seed: u64,
    epsilon: f64,
    quirks: &Quirks,
    with_baseline: bool,
    device: &burn::tensor::Device,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<CellResult> {
    let (teacher, train_cfg) = teacher_and_training(task, epsilon, quirks)?;
    let mut rngs = PairRngs {
        pairs: stream(seed, 1),
        teacher: stream(seed, 2),
    };
    let (mut act_rng, mut eval_rng) = (stream(seed, 3), stream(seed, 4));
    let rms = agent_rms(task, quirks);
    let train_env = task.make_env(rms.as_ref().map(|r| (r, true)));
    let mut ppo = Ppo::new(task.ppo.clone(), vec![train_env], seed, device)?;
    let probe = task.make_env(None);
    let obs_dim = probe.observation_space().flat_dim();
    let space = probe.action_space().clone();
    let mut trainer = RewardTrainer::new(
        &task.reward_model,
        train_cfg,
        obs_dim,
        ActionEncoding::from_space(&space),
        device,
        seed,
    )?;
    let total = task.outer_iterations * task.ppo_iterations;
    let mut result = CellResult {
        ppo: Vec::new(),
        outer: Vec::new(),
        pbrl_times: PhaseTimes::default(),
        baseline_times: None,
    };
    let d_total = task.outer_iterations;
    for d in 0..d_total {
        // A fresh environment for every pair; its normaliser is fresh too (paper §6.3) or
        // the agent's (clean).
        let make_env = || task.make_env(rms.as_ref().map(|r| (r, true)));
        let host = ppo.host_agent().clone();
        let mut policy = |obs: &[f64]| -> Action {
            if d == 0 {
                space.sample(&mut act_rng)
            } else {
                let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
                host.act(&o, false, &mut act_rng).action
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
        // The PbRL agent's training env is reset with the run seed every outer iteration.
        ppo.reset_envs(seed);
        for i in 0..task.ppo_iterations {
            let k = d * task.ppo_iterations + i + 1;
            progress(&format!(
                "outer {}/{d_total}: PPO iteration {k}/{total}",
                d + 1
            ));
            let lr = pbrl_nn::optim::annealed_lr(task.ppo.learning_rate, k, total);
            let mut reward = |obs: &[f32], actions: &[Action]| trainer.reward(obs, actions);
            let log = ppo.iteration(&mut RewardSource::Learned(&mut reward), lr);
            let (eval, eval_secs) =
                eval_agent(task, &ppo, rms.as_ref(), seed, quirks, &mut eval_rng);
            let row = PpoRow {
                agent: "pbrl",
                outer: d,
                iteration: k,
                steps: log.global_step,
                eval,
                log,
                eval_secs,
            };
            result.pbrl_times.add_iteration(&row);
            result.ppo.push(row);
        }
    }
    if with_baseline {
        // The task-reward baseline: same hyper-parameters, its env reset once at the start.
        let base_rms = agent_rms(task, quirks);
        let env = task.make_env(base_rms.as_ref().map(|r| (r, true)));
        let mut base = Ppo::new(task.ppo.clone(), vec![env], seed, device)?;
        let mut base_eval_rng = stream(seed, 5);
        let mut times = PhaseTimes::default();
        for k in 1..=total {
            progress(&format!("baseline: PPO iteration {k}/{total}"));
            let lr = pbrl_nn::optim::annealed_lr(task.ppo.learning_rate, k, total);
            let log = base.iteration(&mut RewardSource::Env, lr);
            let (eval, eval_secs) = eval_agent(
                task,
                &base,
                base_rms.as_ref(),
                seed,
                quirks,
                &mut base_eval_rng,
            );
            let row = PpoRow {
                agent: "baseline",
                outer: (k - 1) / task.ppo_iterations,
                iteration: k,
                steps: log.global_step,
                eval,
                log,
                eval_secs,
            };
            times.add_iteration(&row);
            result.ppo.push(row);
        }
        result.baseline_times = Some(times);
    }
    Ok(result)
}
