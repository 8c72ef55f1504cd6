//! What a cell's `config.toml` holds besides the grid point: the task ([`TaskConfig`],
//! docs/protocol.md §1–§5), the protocol's switches ([`Quirks`], §6), the teacher
//! ([`TeacherSpec`]) and, in appendix-E cells, the SAC side ([`SacCell`]).

use anyhow::Result;
use pbrl_envs::wrappers::{
    ClipAction, ClipObservation, ClipReward, NormalizeObservation, RecordEpisodeStatistics,
    SharedRms,
};
use pbrl_envs::{Env, make};
use pbrl_ppo::PpoConfig;
use pbrl_reward::{OutputScale, RewardModelConfig, TeacherConfig, TieRule, TrainConfig};
use pbrl_sac::SacConfig;
use serde::{Deserialize, Serialize};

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
    /// Not a quirk: the labels of every preference round kept, and each round's reward training
    /// run on all of them (Christiano et al. 2017; PEBBLE), where the paper trains on the
    /// round's own pairs alone (`false`, both protocols; not written when `false`).
    #[serde(default, skip_serializing_if = "is_false")]
    pub accumulate_labels: bool,
    /// Not a quirk: the learned reward handed to the learner standardised, (r̂ − μ) / σ, with μ
    /// and σ of r̂ over the transitions of the round's labelled pairs (Christiano et al. 2017
    /// normalise r̂ to unit spread); the paper hands r̂ as the model outputs it (`false`).
    #[serde(default, skip_serializing_if = "is_false")]
    pub normalize_reward: bool,
    /// Not a quirk: each segment a window of `segment_len` steps drawn uniformly from a whole
    /// episode of the acting policy (Christiano et al. 2017's clips; PEBBLE samples segments
    /// from all of the agent's experience), where the paper's are the first steps after
    /// `reset` (`false`; not written then), so that its reward model never sees the states of
    /// an episode's later steps.
    #[serde(default, skip_serializing_if = "is_false")]
    pub segment_windows: bool,
    /// Not a quirk: the PbRL agent's PPO training environment reset once, at the start of the
    /// first round, and continued across rounds, as CleanRL's PPO does over its one run; the
    /// paper's structure (§1), kept by every protocol, resets it with the run seed at the start
    /// of every round, so that each round's rollouts start from the same sequence of episode
    /// start states (`false`; not written then). PPO studies without the shared training
    /// environment (§6.6) only.
    #[serde(default, skip_serializing_if = "is_false")]
    pub continue_envs: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Quirks {
    pub fn paper() -> Self {
        Quirks {
            ties: TieRule::FirstPreferred,
            mask_padding: false,
            shared_normalizer: false,
            eval_same_start: true,
            shared_training_env: true,
            accumulate_labels: false,
            normalize_reward: false,
            segment_windows: false,
            continue_envs: false,
        }
    }

    /// The learning protocol's (docs/protocol.md §8): every quirk off, labels kept across
    /// rounds, r̂ standardised, segments from anywhere in an episode.
    pub fn learning() -> Self {
        Quirks {
            accumulate_labels: true,
            normalize_reward: true,
            segment_windows: true,
            ..Quirks::clean()
        }
    }

    pub fn clean() -> Self {
        Quirks {
            ties: TieRule::Drop,
            mask_padding: true,
            shared_normalizer: true,
            eval_same_start: false,
            shared_training_env: false,
            accumulate_labels: false,
            normalize_reward: false,
            segment_windows: false,
            continue_envs: false,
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
    /// The wrappers around the environment: the paper's (`reward_clip` decides; not written)
    /// or those of the task's published PPO run (the learning protocol, docs/protocol.md §8).
    #[serde(default, skip_serializing_if = "EnvStack::is_paper")]
    pub stack: EnvStack,
    /// PPO iterations between evaluations within an outer iteration, whose last is always
    /// evaluated (the paper: 1, every iteration; not written then).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub eval_every: usize,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Which wrappers a task's environments are built with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EnvStack {
    /// docs/protocol.md §4: with `reward_clip`, the reward clipped (and recorded clipped),
    /// actions clipped, observations normalised and clipped to ±10; without it, none.
    #[default]
    Paper,
    /// The stack of the task's published PPO run ([`pbrl_ppo::published`]): with its
    /// `normalize`, CleanRL's continuous stack (actions clipped, observations normalised and
    /// clipped to ±10, and for the task-reward baseline the reward normalised and clipped to
    /// ±10 as CleanRL and RL Zoo train); without it the environment as it is, continuous
    /// actions clipped to the space (as Stable-Baselines3 does). The recorded true reward is
    /// the environment's own, unclipped.
    Published,
}

impl EnvStack {
    pub fn is_paper(&self) -> bool {
        *self == EnvStack::Paper
    }
}

impl TaskConfig {
    /// Whether the task runs behind the paper's continuous-control wrappers (docs/protocol.md
    /// §4: reward and action clipping, observation normalisation and clipping), which
    /// `reward_clip` switches on: then each training environment has an observation
    /// normaliser.
    pub fn normalises_observations(&self) -> bool {
        match self.stack {
            EnvStack::Paper => self.reward_clip.is_some(),
            EnvStack::Published => self.published().is_some_and(|p| p.normalize),
        }
    }

    /// The task's published PPO run, if there is one.
    pub fn published(&self) -> Option<&'static pbrl_ppo::published::Published> {
        pbrl_ppo::published::published(&self.env_id)
    }

    /// Whether the task's environments normalise the observations the agent and the reward
    /// model see (the MuJoCo stack's `NormalizeObservation`, or the published stack's where it
    /// normalises).
    pub fn normalizes_observations(&self) -> bool {
        if self.stack == EnvStack::Published {
            return self.published().is_some_and(|p| p.normalize);
        }
        self.reward_clip.is_some()
    }

    /// Whether the task's actions are continuous (appendix E's SAC needs them).
    pub fn continuous_actions(&self) -> bool {
        pbrl_envs::registry::spec(&self.env_id).is_ok_and(|s| s.continuous_actions())
    }

    /// The paper's configuration of `env_id`.
    pub fn paper(env_id: &str) -> Option<Self> {
        let (continuous, pairs, reward_lr, scale, clip) = match env_id {
            // LunarLander-v3 is not in the paper: it gets the paper's discrete settings,
            // CartPole's, as LunarLanderContinuous-v3 gets HalfCheetah's (issue 31).
            "CartPole-v1" | "LunarLander-v3" => (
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
            // Pendulum-v1, Swimmer-v4 and Reacher-v4 are not in the paper: they get the paper's
            // settings for its dense-reward continuous task, HalfCheetah's, so that against a
            // discrete task the action type is what differs, not the protocol (issue 31).
            "HalfCheetah-v4"
            | "Pendulum-v1"
            | "Swimmer-v4"
            | "Reacher-v4"
            | "LunarLanderContinuous-v3" => (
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
            stack: EnvStack::Paper,
            eval_every: 1,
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
        self.stacked(norm, false)
    }

    /// A training environment of the task-reward baseline: [`TaskConfig::make_env`]'s, with
    /// the published stack's reward normalisation where it has one (the PbRL agent trains on
    /// r̂, so its environments need none).
    pub fn make_baseline_env(&self, norm: Option<(&SharedRms, bool)>) -> Box<dyn Env> {
        self.stacked(norm, true)
    }

    fn stacked(&self, norm: Option<(&SharedRms, bool)>, baseline: bool) -> Box<dyn Env> {
        if self.stack == EnvStack::Published {
            let p = self
                .published()
                .expect("the published stack is checked when the config is loaded");
            let reward_gamma = (baseline && p.normalize).then_some(self.ppo.gamma);
            return p.wrap(norm, reward_gamma);
        }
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
    /// Who labels: the synthetic teacher (default; not written), a person through `pbrl label`
    /// (`human`), a person's labels recorded earlier (`replay`), or an offline campaign's
    /// labelled pairs (`campaign`).
    #[serde(default, skip_serializing_if = "TeacherKind::is_synthetic")]
    pub kind: TeacherKind,
    /// `human`, `replay`, `campaign`: whose labels the cell trains on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub annotator: Option<String>,
    /// `replay`: the labels file (absolute; a human cell's `labels.jsonl`); `campaign`: the
    /// campaign's labels file (`pbrl label --pairs FILE --labels LABELS`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<std::path::PathBuf>,
    /// `campaign`: the campaign's pairs file (`pbrl pairs`; absolute).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pairs: Option<std::path::PathBuf>,
}

/// `[teacher] kind`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeacherKind {
    #[default]
    Synthetic,
    Human,
    Replay,
    Campaign,
}

impl TeacherKind {
    pub fn is_synthetic(&self) -> bool {
        *self == TeacherKind::Synthetic
    }
}

impl TeacherSpec {
    /// The paper's teacher: deterministic, not myopic, never skips, no "equal" band.
    pub fn paper() -> Self {
        TeacherSpec {
            beta: None,
            gamma: 1.0,
            skip_threshold: None,
            equal_threshold: None,
            kind: TeacherKind::Synthetic,
            annotator: None,
            labels: None,
            pairs: None,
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
