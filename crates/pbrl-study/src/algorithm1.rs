//! Algorithm 1 of the paper as the authors ran it (docs/protocol.md §2), for one cell
//! (task, seed, ε): D outer iterations of (collect pairs → label → corrupt → train the reward
//! model → 48 PPO iterations on r̂, evaluated after each), plus, when asked (the ε = 0 cell),
//! the task-reward PPO baseline.
//!
//! Quirks 1–4 and 6 of the protocol (docs/protocol.md §6) are switches ([`Quirks`]); quirk 5
//! (accuracy against the corrupted labels only) is not a run switch: every cell records the
//! accuracy against both the delivered and the true labels, and the correlation of r̂ with the
//! true reward.
//!
//! Under quirk 6 (`shared_training_env`) the cells of a (task, seed) form a *seed group*: one
//! training environment, with its observation statistics, is handed from cell to cell in the
//! study's ε order (the carried state, [`Carry`], is saved with each cell so a group resumes
//! at any cell), and in the ε = 0 cell the baseline trains on it first in every outer
//! iteration, continuing where the previous agent left it.

use crate::config::{CellSpec, RewardSource as StudyReward};
use crate::streams::{Agent, CellStreams, Purpose};
use pbrl_envs::wrappers::{
    ClipAction, ClipObservation, ClipReward, NormalizeObservation, RecordEpisodeStatistics,
    RunningMeanStd, SharedRms,
};
use pbrl_envs::{Action, Env, make};
use pbrl_ppo::{EvalStats, IterationLog, Ppo, PpoConfig, RewardSource, evaluate};
use pbrl_reward::model::ActionEncoding;
use pbrl_reward::{
    OutputScale, RewardModelConfig, RewardTrainer, TeacherConfig, TieRule, TrainConfig,
    TrainReport, collect_pair,
};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The switches of the protocol's §6 that this module implements.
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
    /// §6.6: one training environment per (task, seed), its observation statistics included,
    /// used in turn by the baseline and the PbRL agents of every ε (paper: `true`); `false`
    /// gives every agent an environment of its own.
    pub shared_training_env: bool,
}

impl Quirks {
    pub fn paper() -> Self {
        Quirks {
            ties: TieRule::FirstPreferred,
            mask_padding: false,
            shared_normalizer: false,
            eval_same_start: true,
            shared_training_env: true,
        }
    }

    pub fn clean() -> Self {
        Quirks {
            ties: TieRule::Drop,
            mask_padding: true,
            shared_normalizer: true,
            eval_same_start: false,
            shared_training_env: false,
        }
    }
}

/// Everything one task's cells need (docs/protocol.md §1–§5).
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
    /// and clip them to ±10 (docs/protocol.md §4); `None` for the discrete tasks.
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
    /// (clipped) environment reward, so recorded returns are the ground truth of docs/protocol.md §2.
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
    /// Pairs collected.
    pub collected: usize,
    /// Pairs the teacher labelled (a teacher may drop ties or skip queries).
    pub pairs: usize,
    /// Collected pairs whose (myopic) true returns are equal.
    pub ties: usize,
    pub report: TrainReport,
    /// Environment steps of the collected segments.
    pub collect_steps: usize,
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
    /// For the next cell of the seed group (§6.6 only).
    pub carry: Option<Carry>,
}

/// The teacher settings of a study's `[teacher]` table (B-Pref's parameters; the paper's
/// teacher is [`TeacherSpec::paper`]). ε comes from the grid and the tie rule from quirk §6.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherSpec {
    /// Rationality β of a stochastic (Bradley–Terry) teacher; absent: deterministic.
    pub beta: Option<f64>,
    /// Myopic discount γ (1: not myopic).
    pub gamma: f64,
    /// Skip a query when both returns are below this.
    pub skip_threshold: Option<f64>,
    /// Label 0.5/0.5 when the returns differ by less than this.
    pub equal_threshold: Option<f64>,
}

impl TeacherSpec {
    /// The paper's teacher: deterministic, not myopic, never skips, no "equal" band.
    pub fn paper() -> Self {
        TeacherSpec {
            beta: None,
            gamma: 1.0,
            skip_threshold: None,
            equal_threshold: None,
        }
    }

    /// The teacher of a cell with corruption `epsilon` and tie rule `ties`.
    pub fn config(&self, epsilon: f64, ties: TieRule) -> TeacherConfig {
        TeacherConfig {
            beta: self.beta,
            gamma: self.gamma,
            skip_threshold: self.skip_threshold,
            equal_threshold: self.equal_threshold,
            flip_prob: epsilon,
            ties,
        }
    }
}

impl Default for TeacherSpec {
    fn default() -> Self {
        Self::paper()
    }
}

/// The teacher of a cell and its reward training (the task's, with the padding length, the
/// padding switch of §6.2 and the study's loss).
pub(crate) fn teacher_and_training(
    spec: &CellSpec,
) -> anyhow::Result<(TeacherConfig, TrainConfig)> {
    let teacher = spec.teacher.config(spec.epsilon, spec.quirks.ties);
    teacher.validate()?;
    let train = TrainConfig {
        mask_padding: spec.quirks.mask_padding,
        segment_len: spec.task.segment_len,
        loss: spec.loss,
        ..spec.task.reward_train.clone()
    };
    Ok((teacher, train))
}

/// The generators of one preference round.
pub(crate) struct PairRngs {
    pub pairs: StdRng,
    pub teacher: StdRng,
}

impl PairRngs {
    pub(crate) fn of(streams: &CellStreams) -> Self {
        PairRngs {
            pairs: streams.rng(Agent::Pbrl, Purpose::PairSeeds),
            teacher: streams.rng(Agent::Pbrl, Purpose::Teacher),
        }
    }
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
    let mut ties = 0;
    let mut collect_steps = 0;
    for _ in 0..task.pairs {
        let reset_seed = rngs.pairs.random_range(0..=65534u64);
        let mut env = make_env();
        let (a, b) = collect_pair(&mut *env, reset_seed, task.segment_len, &mut *policy);
        collect_steps += a.len() + b.len();
        // Counted among the collected pairs, so that ties a teacher drops are counted too.
        ties += usize::from(teacher.teacher_return(&a) == teacher.teacher_return(&b));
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
    // A teacher may label none of the pairs (under the clean tie rule every Acrobot pair is a
    // tie, dropped): the reward model then stays as it was this outer iteration.
    let report = if pairs.is_empty() {
        progress(&format!(
            "outer {}/{d_total}: no labelled pair; the reward model is not trained",
            d + 1
        ));
        TrainReport::untrained()
    } else {
        trainer.train(&pairs)?
    };
    let train_secs = t.elapsed().as_secs_f64();
    times.pair_collection += collect_secs;
    times.reward_training += train_secs;
    Ok(OuterRow {
        outer: d,
        collected: task.pairs,
        pairs: pairs.len(),
        ties,
        report,
        collect_steps,
        collect_secs,
        train_secs,
    })
}

/// What a cell hands to the next cell of its seed group under §6.6: the observation
/// statistics of the training environments (one per environment, or one shared by all under
/// the clean §6.3; empty on tasks without a normaliser). Every ε pass starts with
/// `reset(seed)`, which restores everything else an environment holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Carry {
    pub observation_rms: Vec<RunningMeanStd>,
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
        let count = match (task.reward_clip.is_some(), shared) {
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

    /// The training environments, one per `num_envs`.
    fn train_envs(&self, task: &TaskConfig) -> Vec<Box<dyn Env>> {
        (0..task.ppo.num_envs)
            .map(|i| {
                let h = self.handles.get(if self.shared { 0 } else { i });
                task.make_env(h.map(|r| (r, true)))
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

/// One agent of a cell while it trains: its learner, the statistics it evaluates with, and
/// its evaluation stream.
struct Trainee {
    name: &'static str,
    ppo: Ppo,
    rms: Option<SharedRms>,
    eval_rng: StdRng,
    times: PhaseTimes,
}

impl Trainee {
    /// One outer iteration's PPO iterations, `first..first + ppo_iterations` (global,
    /// 1-based), on `reward`, each followed by an evaluation.
    fn train(
        &mut self,
        spec: &CellSpec,
        d: usize,
        first: usize,
        reward: &mut RewardSource<'_>,
        rows: &mut Vec<PpoRow>,
        progress: &mut dyn FnMut(&str),
    ) {
        let task = &spec.task;
        let total = task.outer_iterations * task.ppo_iterations;
        let Trainee {
            name,
            ppo,
            rms,
            eval_rng,
            times,
        } = self;
        progress(&format!(
            "outer {}/{}: {name} PPO iteration {first}/{total}",
            d + 1,
            task.outer_iterations,
        ));
        ppo.train(
            first..first + task.ppo_iterations,
            total,
            reward,
            |ppo, k, log| {
                let (eval, eval_secs) =
                    eval_agent(task, ppo, rms.as_ref(), spec.seed, &spec.quirks, eval_rng);
                let row = PpoRow {
                    agent: name,
                    outer: d,
                    iteration: k,
                    steps: log.global_step,
                    eval,
                    log,
                    eval_secs,
                };
                times.add_iteration(&row);
                rows.push(row);
                if k + 1 < first + task.ppo_iterations {
                    progress(&format!(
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

/// The middle of the reward model's output range: the constant control's reward.
pub fn midpoint(scale: OutputScale) -> f32 {
    match scale {
        OutputScale::Sigmoid { min, max } => ((min + max) / 2.0) as f32,
        OutputScale::NegSigmoid => -0.5,
        OutputScale::Raw => 0.0,
    }
}

/// Runs one cell. `carry` is what the previous cell of its seed group left (§6.6; `None` for
/// the first cell of a group, or without §6.6). `progress` hears a short phase description as
/// the cell advances.
pub fn run_cell(
    spec: &CellSpec,
    carry: Option<&Carry>,
    device: &burn::tensor::Device,
    progress: &mut dyn FnMut(&str),
) -> anyhow::Result<CellResult> {
    let (task, seed, quirks) = (&spec.task, spec.seed, &spec.quirks);
    let (teacher, train_cfg) = teacher_and_training(spec)?;
    let streams = spec.streams();
    let mut rngs = PairRngs::of(&streams);
    let mut act_rng = streams.rng(Agent::Pbrl, Purpose::PairActions);
    let norms = Normalisers::new(task, quirks, carry)?;
    let probe = task.make_env(None);
    let obs_dim = probe.observation_space().flat_dim();
    let space = probe.action_space().clone();
    let mut trainer = RewardTrainer::new(
        &task.reward_model,
        train_cfg,
        obs_dim,
        ActionEncoding::from_space(&space),
        device,
        streams.rng(Agent::Pbrl, Purpose::RewardModel),
    )?;
    let new_ppo = |envs, agent| {
        Ppo::new(
            task.ppo.clone(),
            envs,
            seed,
            streams.rng(agent, Purpose::Learner),
            device,
        )
    };
    let mut pbrl = Trainee {
        name: "pbrl",
        ppo: new_ppo(norms.train_envs(task), Agent::Pbrl)?,
        rms: norms.agent_rms().cloned(),
        eval_rng: streams.rng(Agent::Pbrl, Purpose::Evaluation),
        times: PhaseTimes::default(),
    };
    // The baseline's own environments; under §6.6 it trains on the PbRL agent's instead and
    // these stand by, untouched after their reset.
    let base_norms = Normalisers::new(task, quirks, None)?;
    let mut baseline = if spec.baseline {
        Some(Trainee {
            name: "baseline",
            ppo: new_ppo(base_norms.train_envs(task), Agent::Baseline)?,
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
    let mut ppo_rows = Vec::new();
    let mut outer_rows = Vec::new();
    for d in 0..task.outer_iterations {
        // A fresh environment for every pair; its normaliser is fresh too (paper §6.3) or
        // the agent's (clean).
        let make_env = || task.make_env(norms.agent_rms().map(|r| (r, true)));
        let host = pbrl.ppo.host_agent().clone();
        let mut policy = |obs: &[f64]| -> Action {
            if d == 0 {
                space.sample(&mut act_rng)
            } else {
                let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
                host.action(&o, false, &mut act_rng)
            }
        };
        // A control cell collects no pairs and trains no reward model.
        if spec.reward.is_learned() {
            let row = preference_round(
                task,
                d,
                &teacher,
                &mut trainer,
                &mut rngs,
                &make_env,
                &mut policy,
                &mut pbrl.times,
                progress,
            )?;
            outer_rows.push(row);
        }
        let first = d * task.ppo_iterations + 1;
        if let Some(base) = &mut baseline {
            // The task-reward baseline trains first. Under §6.6 it continues on the shared
            // environment exactly where the previous agent left it (no reset); otherwise on
            // its own environment, reset once when it was made.
            if quirks.shared_training_env {
                base.ppo.exchange_envs(&mut pbrl.ppo);
            }
            base.train(
                spec,
                d,
                first,
                &mut RewardSource::Env,
                &mut ppo_rows,
                progress,
            );
            if quirks.shared_training_env {
                base.ppo.exchange_envs(&mut pbrl.ppo);
            }
        }
        // The PbRL agent's training env is reset with the run seed every outer iteration.
        pbrl.ppo.reset_envs(seed);
        let constant = midpoint(task.reward_model.scale);
        let mut reward = |obs: &[f32], actions: &[Action]| match spec.reward {
            // The untrained control's model is the learned cells' initial one, never trained.
            StudyReward::Learned | StudyReward::Untrained => trainer.reward(obs, actions),
            StudyReward::Constant => vec![constant; actions.len()],
        };
        pbrl.train(
            spec,
            d,
            first,
            &mut RewardSource::Learned(&mut reward),
            &mut ppo_rows,
            progress,
        );
    }
    Ok(CellResult {
        ppo: ppo_rows,
        outer: outer_rows,
        pbrl_times: pbrl.times,
        baseline_times: baseline.map(|b| b.times),
        carry: quirks.shared_training_env.then(|| norms.carry()),
    })
}
