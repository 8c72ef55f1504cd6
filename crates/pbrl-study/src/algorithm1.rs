//! Algorithm 1 of the paper as the authors ran it (protocol.md §2), for one cell
//! (task, seed, ε): D outer iterations of (collect pairs → label → corrupt → train the reward
//! model → 48 PPO iterations on r̂, evaluated after each), plus, when asked (the ε = 0 cell),
//! the task-reward PPO baseline.
//!
//! Status: the library core of the study. Quirks 1, 2 and 4 of protocol.md §6 are switches
//! ([`Quirks`]); quirk 3 (a fresh MuJoCo observation normaliser for every pair and every
//! evaluation episode) is always the paper's behaviour here — its clean variant (one
//! normaliser per agent) is not built yet. Results directories, resume, sweeps and figures are
//! not built yet either.

use pbrl_envs::wrappers::{
    ClipAction, ClipObservation, ClipReward, NormalizeObservation, RecordEpisodeStatistics,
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

/// The switches of protocol.md §6 that this module implements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quirks {
    /// §6.1: ties "A preferred" and immune to corruption (paper), dropped, or 0.5.
    pub ties: TieRule,
    /// §6.2: padded rows add r̂ (paper: `false`) or are masked out.
    pub mask_padding: bool,
    /// §6.4: every evaluation episode starts from `reset(run seed)` (paper: `true`).
    pub eval_same_start: bool,
}

impl Quirks {
    pub fn paper() -> Self {
        Quirks {
            ties: TieRule::FirstPreferred,
            mask_padding: false,
            eval_same_start: true,
        }
    }

    pub fn clean() -> Self {
        Quirks {
            ties: TieRule::Drop,
            mask_padding: true,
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
    pub fn make_env(&self) -> Box<dyn Env> {
        let env = make(&self.env_id).expect("task ids are registered");
        match self.reward_clip {
            None => Box::new(RecordEpisodeStatistics::new(env)),
            Some((lo, hi)) => {
                let env = RecordEpisodeStatistics::new(ClipReward::new(env, lo, hi));
                Box::new(ClipObservation::new(
                    NormalizeObservation::new(ClipAction::new(env)),
                    -10.0,
                    10.0,
                ))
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
}

/// One outer iteration's preference data and reward-model training.
#[derive(Debug, Clone, Serialize)]
pub struct OuterRow {
    pub outer: usize,
    pub pairs: usize,
    pub ties: usize,
    pub report: TrainReport,
}

#[derive(Debug, Clone, Serialize)]
pub struct CellResult {
    pub ppo: Vec<PpoRow>,
    pub outer: Vec<OuterRow>,
}

/// Independent streams derived from the cell's seed, one per use, so that adding draws to one
/// use never shifts another.
fn stream(seed: u64, purpose: u64) -> StdRng {
    StdRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ purpose)
}

fn eval_agent(
    task: &TaskConfig,
    ppo: &Ppo,
    seed: u64,
    quirks: &Quirks,
    rng: &mut StdRng,
) -> EvalStats {
    let envs = (0..task.eval_episodes).map(|_| task.make_env()).collect();
    let seeds: Vec<Option<u64>> = (0..task.eval_episodes)
        .map(|_| {
            Some(if quirks.eval_same_start {
                seed
            } else {
                rng.random_range(0..=65534)
            })
        })
        .collect();
    evaluate(ppo.host_agent(), envs, &seeds, false, rng)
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
    let teacher = TeacherConfig {
        ties: quirks.ties,
        ..TeacherConfig::paper(epsilon)
    };
    teacher.validate()?;
    let train_cfg = TrainConfig {
        mask_padding: quirks.mask_padding,
        segment_len: task.segment_len,
        ..task.reward_train.clone()
    };
    let (mut pair_rng, mut teacher_rng, mut act_rng, mut eval_rng) = (
        stream(seed, 1),
        stream(seed, 2),
        stream(seed, 3),
        stream(seed, 4),
    );
    let mut ppo = Ppo::new(task.ppo.clone(), vec![task.make_env()], seed, device)?;
    let probe = task.make_env();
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
    };
    for d in 0..task.outer_iterations {
        progress(&format!(
            "outer {}/{}: collecting {} pairs",
            d + 1,
            task.outer_iterations,
            task.pairs
        ));
        let mut pairs = Vec::with_capacity(task.pairs);
        for _ in 0..task.pairs {
            let reset_seed = pair_rng.random_range(0..=65534u64);
            // Quirk 3 (always on here): a fresh environment, and normaliser, for every pair.
            let mut env = task.make_env();
            let host = ppo.host_agent().clone();
            let mut policy = |obs: &[f64]| -> Action {
                if d == 0 {
                    space.sample(&mut act_rng)
                } else {
                    let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
                    host.act(&o, false, &mut act_rng).action
                }
            };
            let (a, b) = collect_pair(&mut *env, reset_seed, task.segment_len, &mut policy);
            if let Some(p) = teacher.label(a, b, &mut teacher_rng) {
                pairs.push(p);
            }
        }
        progress(&format!(
            "outer {}/{}: training the reward model",
            d + 1,
            task.outer_iterations
        ));
        let report = trainer.train(&pairs)?;
        result.outer.push(OuterRow {
            outer: d,
            pairs: pairs.len(),
            ties: pairs.iter().filter(|p| p.tie).count(),
            report,
        });
        // The PbRL agent's training env is reset with the run seed every outer iteration.
        ppo.reset_envs(seed);
        for i in 0..task.ppo_iterations {
            let k = d * task.ppo_iterations + i + 1;
            progress(&format!(
                "outer {}/{}: PPO iteration {k}/{total}",
                d + 1,
                task.outer_iterations
            ));
            let lr = pbrl_nn::optim::annealed_lr(task.ppo.learning_rate, k, total);
            let mut reward = |obs: &[f32], actions: &[Action]| trainer.reward(obs, actions);
            let log = ppo.iteration(&mut RewardSource::Learned(&mut reward), lr);
            let eval = eval_agent(task, &ppo, seed, quirks, &mut eval_rng);
            result.ppo.push(PpoRow {
                agent: "pbrl",
                outer: d,
                iteration: k,
                steps: log.global_step,
                eval,
                log,
            });
        }
    }
    if with_baseline {
        // The task-reward baseline: same hyper-parameters, its env reset once at the start.
        let mut base = Ppo::new(task.ppo.clone(), vec![task.make_env()], seed, device)?;
        let mut base_eval_rng = stream(seed, 5);
        for k in 1..=total {
            progress(&format!("baseline: PPO iteration {k}/{total}"));
            let lr = pbrl_nn::optim::annealed_lr(task.ppo.learning_rate, k, total);
            let log = base.iteration(&mut RewardSource::Env, lr);
            let eval = eval_agent(task, &base, seed, quirks, &mut base_eval_rng);
            let outer = (k - 1) / task.ppo_iterations;
            result.ppo.push(PpoRow {
                agent: "baseline",
                outer,
                iteration: k,
                steps: log.global_step,
                eval,
                log,
            });
        }
    }
    Ok(result)
}
