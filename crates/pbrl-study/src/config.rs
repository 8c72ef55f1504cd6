//! The study's TOML files: one task file per environment (`configs/tasks/*.toml`, every
//! hyper-parameter of docs/protocol.md §1–§5) and study files (`configs/studies/*.toml`) that declare
//! the grid. A study resolves into cells; each cell's resolved configuration is written into its
//! results directory, so a cell can be re-run from that file alone.
//!
//! Unknown keys and wrong types are errors naming the file, the key and the expected type
//! (serde's `deny_unknown_fields` and the `toml` crate's spans).

use crate::streams::{CellStreams, Draws};
pub use crate::task::{Quirks, SacCell, TaskConfig, TeacherSpec};
use anyhow::{Context, Result, bail};
pub use pbrl_results::{CellReward, cell_rel_dir};
pub use pbrl_reward::Method;
use pbrl_reward::{LabelFilter, OutputScale, PreferenceLoss, QuerySelection, RimeConfig, TieRule};
use pbrl_sac::SacConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `protocol = "paper"` (the authors' run, quirks included), `"clean"` (every quirk of
/// docs/protocol.md §6 switched off) or `"learning"` (clean, plus labels that accumulate, r̂
/// standardised and PPO at the task's published settings; docs/protocol.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    Paper,
    Clean,
    Learning,
}

impl Protocol {
    pub fn quirks(self) -> Quirks {
        match self {
            Protocol::Paper => Quirks::paper(),
            Protocol::Clean => Quirks::clean(),
            Protocol::Learning => Quirks::learning(),
        }
    }
}

/// A study's `[learning]` table, honoured by `protocol = "learning"` alone (docs/protocol.md
/// §8): the label budget, how it is spread over preference rounds, and whose PPO trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningTable {
    /// `"published"` (default): PPO's hyper-parameters, step budget and wrappers from the
    /// task's published run (`pbrl_ppo::published`: CleanRL's defaults, or RL Zoo's tuned
    /// settings where CleanRL publishes none); `"task"`: the task file's (the paper's).
    #[serde(default)]
    pub ppo: PpoSettings,
    /// Pairs the teacher labels in each preference round (default 100).
    #[serde(default = "default_pairs_per_round")]
    pub pairs_per_round: i64,
    /// Labels in all (default 1,000): `label_budget / pairs_per_round` preference rounds, the
    /// PPO budget split evenly between them.
    #[serde(default = "default_label_budget")]
    pub label_budget: i64,
    /// Evaluations of each agent per preference round (default 1): every ⌊iterations per round
    /// / evals_per_round⌋-th PPO iteration of a round, and its last.
    #[serde(default = "default_evals_per_round")]
    pub evals_per_round: i64,
}

fn default_pairs_per_round() -> i64 {
    100
}

fn default_label_budget() -> i64 {
    1000
}

fn default_evals_per_round() -> i64 {
    1
}

impl Default for LearningTable {
    fn default() -> Self {
        LearningTable {
            ppo: PpoSettings::default(),
            pairs_per_round: default_pairs_per_round(),
            label_budget: default_label_budget(),
            evals_per_round: default_evals_per_round(),
        }
    }
}

/// `[learning] ppo = …`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PpoSettings {
    #[default]
    Published,
    Task,
}

impl LearningTable {
    /// The number of preference rounds, checked: both counts positive, the budget a multiple
    /// of the pairs per round. Errors name the key.
    pub fn rounds(&self) -> Result<usize> {
        for (key, v) in [
            ("pairs_per_round", self.pairs_per_round),
            ("label_budget", self.label_budget),
            ("evals_per_round", self.evals_per_round),
        ] {
            if v <= 0 {
                bail!("learning.{key} = {v}; it must be a positive whole number");
            }
        }
        if self.label_budget % self.pairs_per_round != 0 {
            bail!(
                "learning.label_budget = {} is not a multiple of learning.pairs_per_round = {}; \
                 the budget is spread over whole preference rounds",
                self.label_budget,
                self.pairs_per_round
            );
        }
        Ok((self.label_budget / self.pairs_per_round) as usize)
    }

    /// `task` under the learning protocol: `rounds` preference rounds of `pairs_per_round`
    /// pairs; with published PPO, its settings and wrappers, and its step budget split evenly
    /// between the rounds (whole PPO iterations each: the published budget rounded down to a
    /// multiple of rounds × batch); `evals_per_round` evaluations per round.
    pub fn apply(&self, task: &mut TaskConfig) -> Result<()> {
        let rounds = self.rounds()?;
        task.outer_iterations = rounds;
        task.pairs = self.pairs_per_round as usize;
        if self.ppo == PpoSettings::Published {
            let p = task.published().ok_or_else(|| {
                anyhow::anyhow!(
                    "learning.ppo = \"published\": {} has no published PPO run in pbrl \
                     (pbrl_ppo::published); give learning.ppo = \"task\" to train with the task \
                     file's settings",
                    task.env_id
                )
            })?;
            task.ppo = (p.config)();
            task.stack = crate::task::EnvStack::Published;
            task.reward_clip = None;
            let iterations = p.steps / task.ppo.batch_size();
            task.ppo_iterations = iterations / rounds;
            if task.ppo_iterations == 0 {
                bail!(
                    "learning: {rounds} preference rounds (label_budget / pairs_per_round) \
                     exceed the {iterations} PPO iterations of {}'s published budget; give \
                     fewer rounds",
                    task.env_id
                );
            }
        }
        let evals = self.evals_per_round as usize;
        if evals > task.ppo_iterations {
            bail!(
                "learning.evals_per_round = {evals} exceeds the {} PPO iterations of a round of \
                 {}",
                task.ppo_iterations,
                task.env_id
            );
        }
        task.eval_every = task.ppo_iterations / evals;
        Ok(())
    }
}

/// Per-quirk overrides on top of the protocol's switches.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuirkOverrides {
    pub ties: Option<TieRule>,
    pub mask_padding: Option<bool>,
    pub shared_normalizer: Option<bool>,
    pub eval_same_start: Option<bool>,
    pub shared_training_env: Option<bool>,
    pub accumulate_labels: Option<bool>,
    pub normalize_reward: Option<bool>,
    pub segment_windows: Option<bool>,
    pub continue_envs: Option<bool>,
}

/// A study's `[teacher]` table: B-Pref's teacher parameters (ε comes from the grid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherTable {
    /// Rationality β of a stochastic teacher (absent: deterministic).
    pub beta: Option<f64>,
    /// Myopic discount γ (default 1: not myopic).
    #[serde(default = "one")]
    pub gamma: f64,
    pub skip_threshold: Option<f64>,
    pub equal_threshold: Option<f64>,
    /// The tie rule: the same switch as `[quirks] ties` (§6.1); give it in one place.
    pub ties: Option<TieRule>,
    /// `synthetic` (default), `human` (a person labels each round's pairs through `pbrl label
    /// CELL_DIR`, docs/labeling.md), `replay` (a person's labels recorded earlier) or
    /// `campaign` (an offline campaign's labelled pairs, `pairs` and `labels`).
    #[serde(default)]
    pub kind: crate::task::TeacherKind,
    /// `human`, `replay`, `campaign`: whose labels the cells train on.
    pub annotator: Option<String>,
    /// `replay`, `campaign`: the labels file, relative to the study file.
    pub labels: Option<PathBuf>,
    /// `campaign`: the pairs file the labels are of (`pbrl pairs`), relative to the study file.
    pub pairs: Option<PathBuf>,
}

fn one() -> f64 {
    1.0
}

/// The methods a `[reward_loss]` table can name: the losses of `pbrl_reward::loss`, and the
/// label filters of `pbrl_reward::robust` (`rime`, `coteaching`, each with the paper's loss).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossKind {
    Bt,
    LabelSmoothing,
    Conservative,
    Unbiased,
    FlipAware,
    RandomResponse,
    Gce,
    Rime,
    Coteaching,
}

/// `queries = "…"`: which candidate pairs go to the teacher.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryKind {
    #[default]
    Uniform,
    Disagreement,
    Entropy,
}

/// The flat spelling of a method, from before the method tables (`pbrl_reward::Method`: `loss`,
/// `filter`, `queries`, `ensemble`): a study's `[reward_loss]` table, or a `[[methods]]` entry
/// with `kind = …` and its parameters beside it. Read so that the study files of published
/// results stay readable; new study files use `[method]`. `epsilon_hat`, the flip rate a
/// method assumes, defaults to each cell's own ε (the method is told the truth); a number
/// mis-specifies it on purpose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossTable {
    /// The method's name in a study's `[[methods]]` (default: the kind's name); its cells sit
    /// in `cells/ENV/NAME/…`.
    pub name: Option<String>,
    pub kind: LossKind,
    pub margin: Option<f64>,
    pub epsilon_hat: Option<f64>,
    pub q: Option<f64>,
    /// `coteaching`: the share of pairs forgotten at the end of the warm-up (default: the
    /// cell's ε), and the epochs (over the cell) it takes to get there (default 10).
    pub forget_rate: Option<f64>,
    pub warmup: Option<usize>,
    /// `rime`: its threshold's settings (defaults: its scripts').
    pub alpha: Option<f64>,
    pub beta_init: Option<f64>,
    pub beta_min: Option<f64>,
    pub decay_epochs: Option<usize>,
    pub tau: Option<f64>,
    /// Members of the reward model's ensemble (default 1; `rime` 3, as its scripts;
    /// `coteaching` is two models and takes no `ensemble`).
    pub ensemble: Option<usize>,
    /// Query selection (default `uniform`); `disagreement` and `entropy` rank `pool` × the
    /// task's pairs (default pool 10) by the ensemble's predictions.
    pub queries: Option<QueryKind>,
    pub pool: Option<usize>,
}

impl LossTable {
    /// The method's name: `name`, or the kind's.
    pub fn method_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| {
            serde_json::to_string(&self.kind)
                .unwrap_or_default()
                .trim_matches('"')
                .to_string()
        })
    }

    /// The method of a cell with corruption `epsilon`; errors name the table's key.
    pub fn resolve(&self, epsilon: f64) -> Result<Method> {
        let name = serde_json::to_string(&self.kind).unwrap_or_default();
        let given = [
            ("margin", self.margin.is_some()),
            ("epsilon_hat", self.epsilon_hat.is_some()),
            ("q", self.q.is_some()),
            ("forget_rate", self.forget_rate.is_some()),
            ("warmup", self.warmup.is_some()),
            ("alpha", self.alpha.is_some()),
            ("beta_init", self.beta_init.is_some()),
            ("beta_min", self.beta_min.is_some()),
            ("decay_epochs", self.decay_epochs.is_some()),
            ("tau", self.tau.is_some()),
            ("ensemble", self.ensemble.is_some()),
        ];
        let takes: &[&str] = match self.kind {
            LossKind::Bt => &["ensemble"],
            LossKind::LabelSmoothing => &["margin", "ensemble"],
            LossKind::Gce => &["q", "ensemble"],
            LossKind::Rime => &[
                "alpha",
                "beta_init",
                "beta_min",
                "decay_epochs",
                "tau",
                "ensemble",
            ],
            LossKind::Coteaching => &["forget_rate", "warmup"],
            _ => &["epsilon_hat", "ensemble"],
        };
        for (key, present) in given {
            if present && !takes.contains(&key) {
                bail!("reward_loss.{key} does not apply to kind = {name}");
            }
        }
        let need = |v: Option<f64>, key: &str| {
            v.with_context(|| format!("reward_loss.{key} is needed for kind = {name}"))
        };
        let e = self.epsilon_hat.unwrap_or(epsilon);
        let loss = match self.kind {
            LossKind::Bt | LossKind::Rime | LossKind::Coteaching => PreferenceLoss::Bt,
            LossKind::LabelSmoothing => PreferenceLoss::LabelSmoothing {
                margin: need(self.margin, "margin")?,
            },
            LossKind::Gce => PreferenceLoss::Gce {
                q: need(self.q, "q")?,
            },
            LossKind::Conservative => PreferenceLoss::Conservative { epsilon_hat: e },
            LossKind::Unbiased => PreferenceLoss::Unbiased { epsilon_hat: e },
            LossKind::FlipAware => PreferenceLoss::FlipAware { epsilon_hat: e },
            LossKind::RandomResponse => PreferenceLoss::RandomResponse { epsilon_hat: e },
        };
        loss.validate().map_err(|err| {
            let origin = if self.epsilon_hat.is_none() && err.field == "epsilon_hat" {
                format!(" (the cell's ε = {epsilon}, as reward_loss.epsilon_hat is not set)")
            } else {
                String::new()
            };
            anyhow::anyhow!("reward_{err}{origin}")
        })?;
        let filter = match self.kind {
            LossKind::Rime => {
                let d = RimeConfig::default();
                LabelFilter::Rime(RimeConfig {
                    alpha: self.alpha.unwrap_or(d.alpha),
                    beta_init: self.beta_init.unwrap_or(d.beta_init),
                    beta_min: self.beta_min.unwrap_or(d.beta_min),
                    decay_epochs: self.decay_epochs.unwrap_or(d.decay_epochs),
                    tau: self.tau.unwrap_or(d.tau),
                })
            }
            // Han et al. forget the noise rate's share after T_k = 10 epochs: by default the
            // cell's ε (the method is told the truth, as epsilon_hat), over 10 epochs.
            LossKind::Coteaching => LabelFilter::CoTeaching {
                forget_rate: self.forget_rate.unwrap_or(epsilon),
                warmup: self.warmup.unwrap_or(10),
            },
            _ => LabelFilter::None,
        };
        filter
            .validate()
            .map_err(|err| anyhow::anyhow!("reward_loss.{err}"))?;
        let default_ensemble = if self.kind == LossKind::Rime { 3 } else { 1 };
        let ensemble = filter
            .members()
            .unwrap_or(self.ensemble.unwrap_or(default_ensemble));
        anyhow::ensure!(
            ensemble >= 1,
            "reward_loss.ensemble = 0: an ensemble needs at least 1 member"
        );
        let pool = self.pool.unwrap_or(10);
        let queries = match self.queries.unwrap_or_default() {
            QueryKind::Uniform => {
                anyhow::ensure!(
                    self.pool.is_none(),
                    "reward_loss.pool applies to queries = \"disagreement\" or \"entropy\" only"
                );
                QuerySelection::Uniform
            }
            QueryKind::Disagreement => QuerySelection::Disagreement { pool },
            QueryKind::Entropy => QuerySelection::Entropy { pool },
        };
        queries
            .validate()
            .map_err(|err| anyhow::anyhow!("reward_loss.{err}"))?;
        anyhow::ensure!(
            queries.is_uniform() || ensemble >= 2,
            "reward_loss.queries = {:?} ranks pairs by the ensemble's disagreement; it needs \
             reward_loss.ensemble ≥ 2 (it is {ensemble})",
            self.queries.unwrap_or_default()
        );
        Ok(Method {
            name: None,
            loss,
            filter,
            queries,
            ensemble: (ensemble != 1).then_some(ensemble),
            epsilon_hat_scale: None,
        })
    }
}

/// An entry of `[[methods]]`: a method's tables (`pbrl_reward::Method`), or the flat spelling
/// (`kind = …`, [`LossTable`]) of study files written before them, and optionally the
/// `epsilons` it runs at (a subset of the study's; absent: all of them). An entry that mixes
/// the two spellings of the same setting is an error naming both.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodEntry {
    #[serde(flatten)]
    pub spelling: MethodSpelling,
    /// The study's ε values this method runs at (absent: every one): a method that cannot
    /// run at some ε (a misspecified ε̂ past 0.5) or whose cells there would repeat another's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilons: Option<Vec<f64>>,
}

/// The two spellings of a `[[methods]]` entry's method.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum MethodSpelling {
    Tables(Method),
    Flat(LossTable),
}

impl<'de> Deserialize<'de> for MethodEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        let epsilons = match table.remove("epsilons") {
            None => None,
            Some(v) => Some(
                Vec::<f64>::deserialize(v)
                    .map_err(|e| D::Error::custom(format!("epsilons: {e}")))?,
            ),
        };
        // The tables' keys: `loss` and `filter`, and `queries` as a table (the flat spelling's
        // `queries` is a string).
        let new_keys: Vec<&str> = ["loss", "filter", "queries"]
            .into_iter()
            .filter(|k| table.get(*k).is_some_and(|v| v.is_table()))
            .collect();
        let flat = table.contains_key("kind");
        let value = toml::Value::Table(table);
        let spelling = if flat {
            if let Some(k) = new_keys.first() {
                return Err(D::Error::custom(format!(
                    "`kind` (the flat spelling) and `{k}` (a method table) give the same \
                     setting; use the tables: loss = {{ kind = … }}, filter = {{ kind = … }}"
                )));
            }
            value
                .try_into()
                .map(MethodSpelling::Flat)
                .map_err(D::Error::custom)?
        } else {
            value
                .try_into()
                .map(MethodSpelling::Tables)
                .map_err(D::Error::custom)?
        };
        Ok(MethodEntry { spelling, epsilons })
    }
}

impl MethodEntry {
    /// Its name on the methods axis.
    pub fn name(&self) -> String {
        match &self.spelling {
            MethodSpelling::Tables(m) => m.display_name(),
            MethodSpelling::Flat(t) => t.method_name(),
        }
    }

    /// Its method in a cell with corruption `epsilon`.
    pub fn resolve(&self, epsilon: f64) -> Result<Method> {
        match &self.spelling {
            MethodSpelling::Tables(m) => Ok(m.resolve(epsilon)?),
            MethodSpelling::Flat(t) => t.resolve(epsilon),
        }
    }

    /// Whether it runs at the study's `epsilon`.
    pub fn runs_at(&self, epsilon: f64) -> bool {
        self.epsilons
            .as_ref()
            .is_none_or(|es| es.contains(&epsilon))
    }
}

/// Reductions of every task's budget (the quick profile); unset values keep the task file's.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskOverrides {
    pub outer_iterations: Option<usize>,
    pub ppo_iterations: Option<usize>,
    pub pairs: Option<usize>,
    pub eval_episodes: Option<usize>,
    /// Steps per PPO rollout (`ppo.num_steps`); the minibatch count is kept.
    pub num_steps: Option<usize>,
}

/// A study file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    pub name: String,
    pub protocol: Protocol,
    /// Task files, relative to the study file.
    pub tasks: Vec<PathBuf>,
    pub epsilons: Vec<f64>,
    pub seeds: Vec<u64>,
    /// Per-task replacements of `seeds`, by Gymnasium id (e.g. more seeds where a comparison
    /// needs them).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub seeds_by_task: BTreeMap<String, Vec<u64>>,
    /// Train the task-reward baseline in every ε = 0 cell (the paper: yes).
    #[serde(default = "yes")]
    pub baseline: bool,
    #[serde(default)]
    pub quirks: QuirkOverrides,
    #[serde(default)]
    pub overrides: TaskOverrides,
    /// The ε cells of a seed share their random streams (same initial weights, pairs,
    /// actions and teacher draws) for paired comparisons across ε; default `false`: every
    /// cell draws its own, as in the authors' runs.
    #[serde(default)]
    pub common_random_numbers: bool,
    /// The teacher (default: the paper's).
    pub teacher: Option<TeacherTable>,
    /// The reward-learning method of every cell (`pbrl_reward::Method`: `[method.loss]`,
    /// `[method.filter]`, `[method.queries]`, `method.ensemble`; default: the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// The same in the flat spelling of study files written before the method tables.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward_loss: Option<LossTable>,
    /// A methods axis instead (`[[methods]]`, each a method's tables with an optional `name`):
    /// every (task, ε, seed) cell once per method, on the same random streams (the same pairs,
    /// labels and initial weights), in `cells/ENV/METHOD/eps-ε/seed-N`.
    #[serde(default)]
    pub methods: Vec<MethodEntry>,
    /// Control series run beside the ε grid, one cell per task, control and seed (default:
    /// none): PPO on an untrained reward model, or on a constant reward. They tell whether a
    /// task's result depends on the preferences at all.
    #[serde(default)]
    pub controls: Vec<CellReward>,
    /// `"ppo"` (the main study, default) or `"sac"` (appendix E; needs a `[sac]` table).
    #[serde(default)]
    pub learner: Learner,
    /// The learning protocol's budget and PPO (`protocol = "learning"` only; its defaults
    /// without the table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learning: Option<LearningTable>,
    pub sac: Option<SacStudy>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Learner {
    #[default]
    Ppo,
    Sac,
}

/// A study's `[sac]` table: the appendix-E settings, with per-task step budgets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SacStudy {
    /// SAC's hyper-parameters (default: the paper's appendix values).
    #[serde(default = "SacConfig::paper")]
    pub config: SacConfig,
    pub steps_per_outer: usize,
    /// Per-task replacements of `steps_per_outer`, by Gymnasium id.
    #[serde(default)]
    pub steps_per_outer_by_task: BTreeMap<String, usize>,
    pub eval_every: usize,
    pub eval_episodes: usize,
    #[serde(default)]
    pub eval_deterministic: bool,
    pub baseline_steps: usize,
    /// How the reward model's output becomes SAC's reward; it replaces the task file's
    /// `[reward_model.scale]` in every cell (each cell's config.toml shows it). Default: the
    /// raw linear output, as in the authors' SAC code.
    #[serde(default = "raw")]
    pub reward_scale: OutputScale,
}

fn raw() -> OutputScale {
    OutputScale::Raw
}

impl SacStudy {
    fn cell(&self, env_id: &str) -> SacCell {
        SacCell {
            config: self.config.clone(),
            steps_per_outer: self
                .steps_per_outer_by_task
                .get(env_id)
                .copied()
                .unwrap_or(self.steps_per_outer),
            eval_every: self.eval_every,
            eval_episodes: self.eval_episodes,
            eval_deterministic: self.eval_deterministic,
            baseline_steps: self.baseline_steps,
        }
    }
}

/// One cell, fully resolved: what `pbrl cell` runs and what its results directory records.
/// Read through [`CellFile`], which also takes the flat method keys of the cells written
/// before the method tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CellFile")]
pub struct CellSpec {
    pub study: String,
    pub protocol: Protocol,
    pub seed: u64,
    pub epsilon: f64,
    pub baseline: bool,
    pub quirks: Quirks,
    #[serde(default)]
    pub teacher: TeacherSpec,
    /// The reward-learning method, resolved for this cell (its name on a methods axis, the
    /// loss with its assumed flip rate, the filter, the queries, the ensemble size); absent
    /// (and not written) for the paper's.
    #[serde(default, skip_serializing_if = "Method::is_paper")]
    pub method: Method,
    /// What the PPO agent trains on; absent (and not written) for the learned reward. A
    /// control cell has no teacher draws and no baseline; its ε is 0 and unused.
    #[serde(default, skip_serializing_if = "CellReward::is_learned")]
    pub reward: CellReward,
    /// Independent or common random numbers across the ε cells of a seed.
    #[serde(default)]
    pub draws: Draws,
    /// Under §6.6: the ε of the cell of the same (task, seed) whose training environment this
    /// cell continues (absent for the first cell of a seed group).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub continues: Option<f64>,
    pub task: TaskConfig,
    /// Present in appendix-E cells: SAC replaces PPO (`task.ppo` and `task.ppo_iterations`
    /// are then unused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sac: Option<SacCell>,
}

/// A cell's `config.toml` as read: [`CellSpec`]'s keys, with the method as its table
/// (`[method]`) or, in cells written before the method tables, as the flat keys `loss`,
/// `filter`, `ensemble`, `queries` and `method = "NAME"`. A file that mixes the two spellings
/// is an error naming both.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellFile {
    study: String,
    protocol: Protocol,
    seed: u64,
    epsilon: f64,
    baseline: bool,
    quirks: Quirks,
    #[serde(default)]
    teacher: TeacherSpec,
    #[serde(default)]
    method: Option<MethodField>,
    #[serde(default)]
    loss: Option<PreferenceLoss>,
    #[serde(default)]
    filter: Option<LabelFilter>,
    #[serde(default)]
    ensemble: Option<usize>,
    #[serde(default)]
    queries: Option<QuerySelection>,
    #[serde(default)]
    reward: CellReward,
    #[serde(default)]
    draws: Draws,
    #[serde(default)]
    continues: Option<f64>,
    task: TaskConfig,
    #[serde(default)]
    sac: Option<SacCell>,
}

/// A cell's `method`: its table, or (the flat spelling) its name alone.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum MethodField {
    Name(String),
    Table(Method),
}

impl TryFrom<CellFile> for CellSpec {
    type Error = String;

    fn try_from(f: CellFile) -> Result<Self, String> {
        let flat: Vec<&str> = [
            ("loss", f.loss.is_some()),
            ("filter", f.filter.is_some()),
            ("ensemble", f.ensemble.is_some()),
            ("queries", f.queries.is_some()),
        ]
        .into_iter()
        .filter_map(|(k, given)| given.then_some(k))
        .collect();
        let method = match f.method {
            Some(MethodField::Table(m)) => {
                if let Some(k) = flat.first() {
                    return Err(format!(
                        "`{k}` (the flat spelling) and `method.{k}` (the method table) give the \
                         same setting; keep the [method] table"
                    ));
                }
                m
            }
            name => Method {
                name: match name {
                    Some(MethodField::Name(n)) => Some(n),
                    _ => None,
                },
                loss: f.loss.unwrap_or_default(),
                filter: f.filter.unwrap_or_default(),
                queries: f.queries.unwrap_or_default(),
                ensemble: f.ensemble.filter(|&n| n != 1),
                epsilon_hat_scale: None,
            },
        };
        Ok(CellSpec {
            study: f.study,
            protocol: f.protocol,
            seed: f.seed,
            epsilon: f.epsilon,
            baseline: f.baseline,
            quirks: f.quirks,
            teacher: f.teacher,
            method,
            reward: f.reward,
            draws: f.draws,
            continues: f.continues,
            task: f.task,
            sac: f.sac,
        })
    }
}

impl CellSpec {
    /// `ENV_ID/eps-ε/seed-N`, the cell's directory under a study's `cells/`.
    pub fn rel_dir(&self) -> PathBuf {
        pbrl_results::cell_dir(
            &self.task.env_id,
            self.method.name.as_deref(),
            self.reward,
            self.epsilon,
            self.seed,
        )
    }

    /// A lone PPO cell of `task` under `protocol` (study "run", no baseline, the paper's
    /// teacher, independent streams, first of its seed group); set the fields to vary it.
    pub fn new(task: TaskConfig, seed: u64, epsilon: f64, protocol: Protocol) -> Self {
        CellSpec {
            study: "run".into(),
            protocol,
            seed,
            epsilon,
            baseline: false,
            quirks: protocol.quirks(),
            teacher: TeacherSpec::paper(),
            method: Method::default(),
            reward: CellReward::Learned,
            draws: Draws::Independent,
            continues: None,
            task,
            sac: None,
        }
    }

    /// The names of the cell's random streams.
    pub fn streams(&self) -> CellStreams {
        CellStreams {
            env_id: self.task.env_id.clone(),
            seed: self.seed,
            epsilon: self.epsilon,
            draws: self.draws,
            learner: if self.sac.is_some() { "sac" } else { "ppo" },
        }
    }

    /// The results directory of the cell this one continues (§6.6), given this cell's.
    pub fn previous_dir(&self, dir: &Path) -> Option<PathBuf> {
        let e = self.continues?;
        // `dir` is CELLS/ENV_ID[/METHOD]/eps-ε/seed-N: the previous cell is its sibling.
        let method_dir = dir.parent()?.parent()?;
        Some(method_dir.join(cell_rel_dir("", e, self.seed)))
    }

    pub fn validate(&self, origin: &Path) -> Result<()> {
        let e = self.epsilon;
        if !(0.0..=1.0).contains(&e) {
            bail!("{}: epsilon = {e} is outside [0, 1]", origin.display());
        }
        validate_task(&self.task).with_context(|| origin.display().to_string())?;
        self.teacher
            .config(e, self.quirks.ties)
            .validate()
            .with_context(|| origin.display().to_string())?;
        self.method
            .loss
            .validate()
            .with_context(|| origin.display().to_string())?;
        if let Some(p) = self.continues {
            anyhow::ensure!(
                self.quirks.shared_training_env && p != e,
                "{}: continues = {p} needs quirks.shared_training_env = true and another ε",
                origin.display()
            );
        }
        if let Some(sac) = &self.sac {
            sac.validate()
                .with_context(|| origin.display().to_string())?;
            anyhow::ensure!(
                self.task.continuous_actions(),
                "{}: appendix E (SAC) needs continuous actions; {} has discrete ones",
                origin.display(),
                self.task.env_id
            );
        }
        Ok(())
    }
}

/// A resolved study: its name, where it came from, and its cells in grid order.
#[derive(Debug, Clone)]
pub struct Study {
    pub name: String,
    pub source: PathBuf,
    pub file: StudyFile,
    pub cells: Vec<CellSpec>,
}

/// Measured seconds of one paper-budget PbRL agent per task on one core (docs/benchmarks.md),
/// for scheduling only: a task not listed counts as the slowest.
const SECONDS_PER_AGENT: &[(&str, f64)] = &[
    ("CartPole-v1", 71.0),
    ("Acrobot-v1", 78.0),
    ("InvertedPendulum-v4", 134.0),
    ("HalfCheetah-v4", 320.0),
    // The tasks beyond the paper: `bench floor`'s medians of session 17 (docs/benchmarks.md,
    // another machine), scaled by HalfCheetah's 320 / 173.4 s onto the rows above.
    ("Swimmer-v4", 594.0),
    ("Reacher-v4", 89.0),
    ("LunarLanderContinuous-v3", 82.0),
    ("LunarLander-v3", 78.0),
    ("Pendulum-v1", 55.0),
];

/// A rough cost of a cell, to start the longest work first: the task's measured cost per
/// environment step times the agents' steps.
pub fn relative_cost(spec: &CellSpec) -> f64 {
    let per_agent = SECONDS_PER_AGENT
        .iter()
        .find(|(id, _)| *id == spec.task.env_id)
        .map_or_else(
            || SECONDS_PER_AGENT.iter().map(|e| e.1).fold(0.0, f64::max),
            |(_, s)| *s,
        );
    let t = &spec.task;
    let steps = match &spec.sac {
        Some(sac) => (t.outer_iterations * sac.steps_per_outer) as f64 * 5.0,
        None => (t.outer_iterations * t.ppo_iterations * t.ppo.batch_size()) as f64,
    };
    per_agent * steps / 393_216.0 * if spec.baseline { 1.8 } else { 1.0 }
}

impl Study {
    /// The units of work of a sweep, longest first (ties in grid order): under §6.6 a seed
    /// group (a task and seed's cells in the study's ε order, sharing one training
    /// environment, so one worker runs them in turn), otherwise one cell each. Indices into
    /// `cells`.
    pub fn units(&self) -> Vec<Vec<usize>> {
        let mut units: Vec<Vec<usize>> = Vec::new();
        let mut group_of: BTreeMap<(String, Option<String>, u64), usize> = BTreeMap::new();
        for (i, c) in self.cells.iter().enumerate() {
            if c.quirks.shared_training_env {
                let key = (c.task.env_id.clone(), c.method.name.clone(), c.seed);
                if let Some(&u) = group_of.get(&key) {
                    units[u].push(i);
                    continue;
                }
                group_of.insert(key, units.len());
            }
            units.push(vec![i]);
        }
        let cost = |u: &Vec<usize>| {
            u.iter()
                .map(|&i| relative_cost(&self.cells[i]))
                .sum::<f64>()
        };
        units.sort_by(|a, b| cost(b).total_cmp(&cost(a)));
        units
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Parses TOML into `T`, naming the file in every error (the `toml` crate's message names the
/// key, the expected type and the line).
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    toml::from_str(text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

fn validate_task(task: &TaskConfig) -> Result<()> {
    if pbrl_envs::registry::spec(&task.env_id).is_err() {
        bail!(
            "env_id = {:?} is not a registered environment (`pbrl env list` shows them)",
            task.env_id
        );
    }
    let positive = [
        ("outer_iterations", task.outer_iterations),
        ("ppo_iterations", task.ppo_iterations),
        ("pairs", task.pairs),
        ("segment_len", task.segment_len),
        ("eval_episodes", task.eval_episodes),
    ];
    for (key, v) in positive {
        if v == 0 {
            bail!("{key} = 0; it must be at least 1");
        }
    }
    if let Some((lo, hi)) = task.reward_clip
        && !(lo < hi)
    {
        bail!("reward_clip = [{lo}, {hi}]; the lower bound must be below the upper");
    }
    if task.eval_every == 0 {
        bail!("eval_every = 0; it must be at least 1");
    }
    if task.stack == crate::task::EnvStack::Published {
        if task.published().is_none() {
            bail!(
                "stack = \"published\": {} has no published PPO run in pbrl \
                 (pbrl_ppo::published)",
                task.env_id
            );
        }
        if task.reward_clip.is_some() {
            bail!(
                "stack = \"published\" and reward_clip: the published stack clips no true \
                 reward; remove reward_clip"
            );
        }
    }
    task.ppo.validate().context("[ppo]")?;
    task.reward_train.validate().context("[reward_train]")?;
    Ok(())
}

/// Loads and checks a task file.
pub fn load_task(path: &Path) -> Result<TaskConfig> {
    let task: TaskConfig = parse_toml(path, &read(path)?)?;
    validate_task(&task).with_context(|| path.display().to_string())?;
    Ok(task)
}

/// Loads a study file and its task files, and resolves the grid into cells: the grid checked
/// ([`check_grid`]), the protocol's switches and the teacher resolved ([`resolve_quirks`]), the
/// learner resolved ([`resolve_learner`]), then every task's cells expanded ([`expand_cells`]).
pub fn load_study(path: &Path) -> Result<Study> {
    let file: StudyFile = parse_toml(path, &read(path)?)?;
    check_grid(&file, path)?;
    let (mut quirks, teacher) = resolve_quirks(&file, path)?;
    let sac = resolve_learner(&file, &mut quirks, path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut cells = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    let ids: Vec<String> = file
        .tasks
        .iter()
        .map(|rel| load_task(&base.join(rel)).map(|t| t.env_id))
        .collect::<Result<_>>()?;
    if let Some(t) = file.seeds_by_task.keys().find(|t| !ids.contains(t)) {
        bail!(
            "{}: seeds_by_task names {t:?}, which is none of the study's tasks ({})",
            path.display(),
            ids.join(", ")
        );
    }
    for rel in &file.tasks {
        let task = load_task_for(&file, sac, &base.join(rel), path)?;
        if !seen.insert(task.env_id.clone()) {
            bail!("{}: tasks: {} is listed twice", path.display(), task.env_id);
        }
        let resolved = Resolved {
            file: &file,
            quirks: &quirks,
            teacher: &teacher,
            sac,
            path,
        };
        cells.extend(expand_cells(&resolved, &task)?);
    }
    Ok(Study {
        name: file.name.clone(),
        source: path.to_path_buf(),
        file,
        cells,
    })
}

/// The grid of a study file, checked: tasks, seeds and ε or controls present, each ε in
/// [0, 1], nothing listed twice, method names usable as directories, one way to give the loss.
fn check_grid(file: &StudyFile, path: &Path) -> Result<()> {
    let at = |key: &str| format!("{}: {key}", path.display());
    if file.tasks.is_empty()
        || (file.epsilons.is_empty() && file.controls.is_empty())
        || file.seeds.is_empty()
    {
        bail!(
            "{}: tasks and seeds must each list at least one value, and epsilons or controls \
             at least one",
            path.display()
        );
    }
    if file.method.is_some() && file.reward_loss.is_some() {
        bail!(
            "{}: [method] and [reward_loss] (its flat spelling, from before the method tables) \
             give the same setting; keep [method]",
            path.display()
        );
    }
    if !file.methods.is_empty() && (file.reward_loss.is_some() || file.method.is_some()) {
        bail!(
            "{}: give either [method] (one method for every cell) or [[methods]] (a methods \
             axis), not both",
            path.display()
        );
    }
    for (i, m) in file.methods.iter().enumerate() {
        let name = m.name();
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            bail!(
                "{}: methods[{i}].name = {name:?}: use letters, digits, '_' and '-' (it names \
                 a directory)",
                path.display()
            );
        }
        if ["untrained", "constant"].contains(&name.as_str()) {
            bail!(
                "{}: methods[{i}] is named {name:?}, the directory of a control's cells; give \
                 it another name",
                path.display()
            );
        }
        if file.methods[..i].iter().any(|o| o.name() == name) {
            bail!(
                "{}: two methods are named {name:?}; give them distinct names",
                at("methods")
            );
        }
        if let Some(es) = &m.epsilons {
            let key = format!("methods[{i}].epsilons ({name})");
            if es.is_empty() {
                bail!(
                    "{}: empty; leave it out to run the method at every ε",
                    at(&key)
                );
            }
            if let Some(e) = es.iter().find(|e| !file.epsilons.contains(e)) {
                bail!(
                    "{}: {e} is not one of the study's epsilons {:?} (a method's ε values are \
                     a subset of the grid, so that its cells share the others' random streams)",
                    at(&key),
                    file.epsilons
                );
            }
            if es.iter().enumerate().any(|(j, e)| es[..j].contains(e)) {
                bail!("{}: {es:?} names an ε twice", at(&key));
            }
        }
    }
    if let Some(c) = file.controls.iter().find(|c| c.is_learned()) {
        bail!(
            "{}: {:?} is not a control (untrained, constant; the learned reward is the ε grid)",
            at("controls"),
            c.name()
        );
    }
    for (i, c) in file.controls.iter().enumerate() {
        if file.controls[..i].contains(c) {
            bail!("{}: {} is listed twice", at("controls"), c.name());
        }
    }
    for (i, &e) in file.epsilons.iter().enumerate() {
        if !(0.0..=1.0).contains(&e) {
            bail!("{} = {e} is outside [0, 1]", at("epsilons"));
        }
        if file.epsilons[..i].contains(&e) {
            bail!("{}: {e} is listed twice", at("epsilons"));
        }
    }
    for (key, seeds) in std::iter::once(("seeds".to_string(), &file.seeds)).chain(
        file.seeds_by_task
            .iter()
            .map(|(t, v)| (format!("seeds_by_task.{t:?}"), v)),
    ) {
        if seeds.is_empty() {
            bail!("{}: lists no seed", at(&key));
        }
        for (i, s) in seeds.iter().enumerate() {
            if seeds[..i].contains(s) {
                bail!("{}: {s} is listed twice", at(&key));
            }
        }
    }
    check_learning(file, path)
}

/// The learning protocol's keys where they can be honoured: the `[learning]` table only under
/// `protocol = "learning"`, which sets the rounds, pairs and PPO budget itself (so the budget
/// overrides that would contradict it are errors), and trains PPO.
fn check_learning(file: &StudyFile, path: &Path) -> Result<()> {
    let at = |key: &str| format!("{}: {key}", path.display());
    if file.protocol != Protocol::Learning {
        if file.learning.is_some() {
            bail!(
                "{}: [learning] is honoured by protocol = \"learning\" only; protocol = {:?} \
                 trains each task file's PPO for its own rounds and pairs",
                path.display(),
                file.protocol
            );
        }
        return Ok(());
    }
    let learning = file.learning.clone().unwrap_or_default();
    learning
        .rounds()
        .with_context(|| path.display().to_string())?;
    if file.learner == Learner::Sac {
        bail!(
            "{}: protocol = \"learning\" trains PPO; appendix E's SAC studies use \"paper\" \
             or \"clean\"",
            at("learner")
        );
    }
    let o = &file.overrides;
    for (key, given) in [
        ("outer_iterations", o.outer_iterations.is_some()),
        ("pairs", o.pairs.is_some()),
        (
            "ppo_iterations",
            o.ppo_iterations.is_some() && learning.ppo == PpoSettings::Published,
        ),
        (
            "num_steps",
            o.num_steps.is_some() && learning.ppo == PpoSettings::Published,
        ),
    ] {
        if given {
            bail!(
                "{}: under protocol = \"learning\" the rounds and pairs come from \
                 learning.label_budget and learning.pairs_per_round, and (learning.ppo = \
                 \"published\") PPO's budget from the published run; remove the override",
                at(&format!("overrides.{key}"))
            );
        }
    }
    Ok(())
}

/// The protocol's quirk switches with the study's overrides, and the teacher (whose tie rule
/// is the same switch as `[quirks] ties`).
fn resolve_quirks(file: &StudyFile, path: &Path) -> Result<(Quirks, TeacherSpec)> {
    let mut quirks = file.protocol.quirks();
    let q = &file.quirks;
    if let Some(v) = q.ties {
        quirks.ties = v;
    }
    for (given, switch) in [
        (q.mask_padding, &mut quirks.mask_padding),
        (q.shared_normalizer, &mut quirks.shared_normalizer),
        (q.eval_same_start, &mut quirks.eval_same_start),
        (q.shared_training_env, &mut quirks.shared_training_env),
        (q.accumulate_labels, &mut quirks.accumulate_labels),
        (q.normalize_reward, &mut quirks.normalize_reward),
        (q.segment_windows, &mut quirks.segment_windows),
        (q.continue_envs, &mut quirks.continue_envs),
    ] {
        if let Some(v) = given {
            *switch = v;
        }
    }
    let mut teacher = TeacherSpec::paper();
    if let Some(t) = &file.teacher {
        if let Some(ties) = t.ties {
            if q.ties.is_some_and(|v| v != ties) {
                bail!(
                    "{}: [teacher] ties and [quirks] ties are the same switch (§6.1) and differ; \
                     give it in one place",
                    path.display()
                );
            }
            quirks.ties = ties;
        }
        teacher = TeacherSpec {
            beta: t.beta,
            gamma: t.gamma,
            skip_threshold: t.skip_threshold,
            equal_threshold: t.equal_threshold,
            kind: t.kind,
            annotator: t.annotator.clone(),
            labels: t.labels.as_ref().map(|l| beside(path, l)),
            pairs: t.pairs.as_ref().map(|l| beside(path, l)),
        };
        check_human(t, file, path)?;
        teacher
            .config(0.0, quirks.ties)
            .validate()
            .with_context(|| format!("{}: teacher", path.display()))?;
    }
    Ok((quirks, teacher))
}

/// A campaign teacher on `task`: its files read and checked against the task
/// ([`crate::campaign::campaign_pairs`]), a task whose observations reach the reward model as
/// they were recorded (a normalising stack would show the model observations scaled by the
/// agent's running statistics, which the campaign's raw ones are not) and no methods axis
/// (informative queries are refused in [`expand_cells`]).
fn check_campaign(r: &Resolved, task: &TaskConfig) -> Result<()> {
    let at = |key: &str| format!("{}: {key}", r.path.display());
    if task.normalizes_observations() {
        bail!(
            "{}: kind = \"campaign\" on {}: this protocol's {} environments normalise the \
             observations the reward model sees, and a campaign's pairs hold raw ones; a \
             campaign trains tasks whose observations are not normalised (CartPole, Acrobot, \
             LunarLander)",
            at("teacher.kind"),
            task.env_id,
            task.env_id
        );
    }
    if !r.file.methods.is_empty() {
        bail!(
            "{}: kind = \"campaign\": the campaign's pairs are the same for every method; a \
             methods axis does not apply",
            at("teacher.kind")
        );
    }
    crate::campaign::campaign_pairs(r.teacher, &task.env_id, task.segment_len, r.quirks.ties)
        .with_context(|| at("teacher"))?;
    Ok(())
}

/// `rel`, a path given relative to the study file `path`, made absolute.
fn beside(path: &Path, rel: &Path) -> PathBuf {
    path.parent()
        .unwrap_or(Path::new("."))
        .join(rel)
        .canonicalize()
        .unwrap_or_else(|_| rel.to_path_buf())
}

/// A human, replayed or campaign teacher's keys: an annotator, a labels file for `replay` and
/// `campaign` (and only there), a pairs file for `campaign` (and only there), none of the
/// synthetic teacher's parameters, and ε = 0 alone (the person is the corruption).
fn check_human(t: &TeacherTable, file: &StudyFile, path: &Path) -> Result<()> {
    use crate::task::TeacherKind;
    let at = |key: &str| format!("{}: teacher.{key}", path.display());
    if t.kind == TeacherKind::Synthetic {
        for (key, given) in [
            ("annotator", t.annotator.is_some()),
            ("labels", t.labels.is_some()),
            ("pairs", t.pairs.is_some()),
        ] {
            if given {
                bail!(
                    "{}: applies to kind = \"human\", \"replay\" or \"campaign\" only",
                    at(key)
                );
            }
        }
        return Ok(());
    }
    let kind = match t.kind {
        TeacherKind::Human => "human",
        TeacherKind::Replay => "replay",
        TeacherKind::Campaign => "campaign",
        TeacherKind::Synthetic => unreachable!("returned above"),
    };
    if t.annotator.as_deref().is_none_or(|a| a.trim().is_empty()) {
        bail!(
            "{}: kind = \"{kind}\" needs the annotator whose labels count",
            at("annotator")
        );
    }
    let campaign = t.kind == TeacherKind::Campaign;
    for (key, file, wanted, what) in [
        (
            "labels",
            &t.labels,
            campaign || t.kind == TeacherKind::Replay,
            "the labels file to train on",
        ),
        (
            "pairs",
            &t.pairs,
            campaign,
            "the pairs file its labels are of",
        ),
    ] {
        match (wanted, file) {
            (true, None) => bail!("{}: kind = \"{kind}\" needs {what}", at(key)),
            (true, Some(l)) => {
                let full = path.parent().unwrap_or(Path::new(".")).join(l);
                if !full.is_file() {
                    bail!("{}: {} is not a file", at(key), full.display());
                }
            }
            (false, Some(_)) => bail!(
                "{}: does not apply to kind = \"{kind}\" ({})",
                at(key),
                if key == "labels" {
                    "kind = \"replay\" or \"campaign\" only"
                } else {
                    "kind = \"campaign\" only"
                }
            ),
            (false, None) => {}
        }
    }
    for (key, given) in [
        ("beta", t.beta.is_some()),
        ("skip_threshold", t.skip_threshold.is_some()),
        ("equal_threshold", t.equal_threshold.is_some()),
        ("gamma", t.gamma != 1.0),
    ] {
        if given {
            bail!(
                "{}: a parameter of the synthetic teacher; a person's labels are theirs",
                at(key)
            );
        }
    }
    if file.epsilons != [0.0] {
        bail!(
            "{}: epsilons = {:?}; a human or replayed teacher's study runs at ε = 0 alone (the \
             person's own mistakes are the corruption it measures)",
            path.display(),
            file.epsilons
        );
    }
    Ok(())
}

/// The study's `[sac]` table for a SAC study (`None`: PPO); a SAC study trains every cell on
/// an environment of its own, so §6.6 is switched off in `quirks`.
fn resolve_learner<'a>(
    file: &'a StudyFile,
    quirks: &mut Quirks,
    path: &Path,
) -> Result<Option<&'a SacStudy>> {
    match (file.learner, &file.sac) {
        (Learner::Ppo, None) => {
            // Under §6.6 the agents of a seed take turns on one environment, each from where
            // the last left it: there is no one agent's run to continue.
            if quirks.continue_envs && quirks.shared_training_env {
                bail!(
                    "{}: quirks.continue_envs needs quirks.shared_training_env = false (under \
                     §6.6 the baseline and the ε passes share one training environment)",
                    path.display()
                );
            }
            Ok(None)
        }
        (Learner::Sac, Some(s)) => {
            // §6.6 is about PPO's observation normaliser, which SAC cells do not have: each
            // SAC cell trains on an environment of its own.
            if file.quirks.shared_training_env == Some(true) {
                bail!(
                    "{}: quirks.shared_training_env applies to PPO studies only (SAC cells have \
                     no observation normaliser to share)",
                    path.display()
                );
            }
            if file.quirks.continue_envs == Some(true) {
                bail!(
                    "{}: quirks.continue_envs applies to PPO studies only (a SAC cell resets its \
                     environment and its replay buffer every outer iteration)",
                    path.display()
                );
            }
            quirks.shared_training_env = false;
            Ok(Some(s))
        }
        (Learner::Ppo, Some(_)) => {
            bail!("{}: a [sac] table needs learner = \"sac\"", path.display())
        }
        (Learner::Sac, None) => bail!(
            "{}: learner = \"sac\" needs a [sac] table (steps_per_outer, eval_every, \
             eval_episodes, baseline_steps)",
            path.display()
        ),
    }
}

/// A task file of the study with the study's budget overrides (and, under SAC, its reward
/// scale), checked.
fn load_task_for(
    file: &StudyFile,
    sac: Option<&SacStudy>,
    task_path: &Path,
    path: &Path,
) -> Result<TaskConfig> {
    let at = |key: &str| format!("{}: {key}", path.display());
    let mut task = load_task(task_path)?;
    let o = &file.overrides;
    task.outer_iterations = o.outer_iterations.unwrap_or(task.outer_iterations);
    task.ppo_iterations = o.ppo_iterations.unwrap_or(task.ppo_iterations);
    task.pairs = o.pairs.unwrap_or(task.pairs);
    task.eval_episodes = o.eval_episodes.unwrap_or(task.eval_episodes);
    task.ppo.num_steps = o.num_steps.unwrap_or(task.ppo.num_steps);
    validate_task(&task).with_context(|| at("overrides"))?;
    if file.protocol == Protocol::Learning {
        file.learning
            .clone()
            .unwrap_or_default()
            .apply(&mut task)
            .with_context(|| at("learning"))?;
        validate_task(&task).with_context(|| at("learning"))?;
    }
    if let Some(s) = sac {
        s.cell(&task.env_id).validate().with_context(|| at("sac"))?;
        task.reward_model.scale = s.reward_scale;
        if !task.continuous_actions() {
            bail!(
                "{}: appendix E (SAC) needs continuous actions; {} has discrete ones",
                at("tasks"),
                task.env_id
            );
        }
    }
    Ok(task)
}

/// What every cell of a study shares once resolved.
struct Resolved<'a> {
    file: &'a StudyFile,
    quirks: &'a Quirks,
    teacher: &'a TeacherSpec,
    sac: Option<&'a SacStudy>,
    path: &'a Path,
}

/// The cells of one task: its ε × seed grid once per method (once without a methods axis),
/// then its controls, each on a training environment of its own (§6.6 chains the ε cells of a
/// seed; a control is not one of them).
fn expand_cells(r: &Resolved, task: &TaskConfig) -> Result<Vec<CellSpec>> {
    let (file, quirks) = (r.file, r.quirks);
    let at = |key: &str| format!("{}: {key}", r.path.display());
    if r.teacher.kind == crate::task::TeacherKind::Campaign {
        check_campaign(r, task)?;
    }
    let draws = if file.common_random_numbers {
        Draws::Common
    } else {
        Draws::Independent
    };
    let cell = |epsilon: f64, seed: u64, method: Method| CellSpec {
        study: file.name.clone(),
        protocol: file.protocol,
        seed,
        epsilon,
        baseline: false,
        quirks: quirks.clone(),
        teacher: r.teacher.clone(),
        method,
        reward: CellReward::Learned,
        draws,
        continues: None,
        task: task.clone(),
        sac: r.sac.map(|s| s.cell(&task.env_id)),
    };
    // Without a methods axis, one pass with the study's method; with one, a pass per method.
    let single = |epsilon: f64| -> Result<Method> {
        match (&file.method, &file.reward_loss) {
            (Some(m), _) => Ok(m.resolve(epsilon).with_context(|| at("method"))?),
            (None, Some(t)) => t.resolve(epsilon).with_context(|| at("reward_loss")),
            (None, None) => Ok(Method::default()),
        }
    };
    let seeds = file.seeds_by_task.get(&task.env_id).unwrap_or(&file.seeds);
    let mut cells = Vec::new();
    let passes: Vec<Option<&MethodEntry>> = if file.methods.is_empty() {
        vec![None]
    } else {
        file.methods.iter().map(Some).collect()
    };
    if quirks.shared_training_env
        && let Some(i) = file.methods.iter().position(|m| m.epsilons.is_some())
    {
        bail!(
            "{}: the shared training environment (§6.6) chains a seed's ε cells in the \
             grid's order, so a method cannot skip some of them; give [quirks] \
             shared_training_env = false or leave the method's epsilons out",
            at(&format!("methods[{i}].epsilons"))
        );
    }
    for entry in passes {
        for (j, &epsilon) in file.epsilons.iter().enumerate() {
            if entry.is_some_and(|m| !m.runs_at(epsilon)) {
                continue;
            }
            let method = match entry {
                None => single(epsilon)?,
                Some(m) => Method {
                    name: Some(m.name()),
                    ..m.resolve(epsilon).with_context(|| at("methods"))?
                },
            };
            for &seed in seeds {
                cells.push(CellSpec {
                    baseline: file.baseline && epsilon == 0.0,
                    continues: (quirks.shared_training_env && j > 0).then(|| file.epsilons[j - 1]),
                    ..cell(epsilon, seed, method.clone())
                });
            }
        }
    }
    for &control in &file.controls {
        if r.sac.is_some() {
            bail!("{}: controls apply to PPO studies only", at("controls"));
        }
        for &seed in seeds {
            let mut c = cell(0.0, seed, Method::default());
            c.quirks.shared_training_env = false;
            c.reward = control;
            cells.push(c);
        }
    }
    if r.teacher.kind == crate::task::TeacherKind::Campaign
        && cells.iter().any(|c| !c.method.queries.is_uniform())
    {
        bail!(
            "{}: kind = \"campaign\": the campaign's pairs are fixed, so informative queries \
             (which rank a round's own candidates) do not apply",
            at("teacher.kind")
        );
    }
    Ok(cells)
}

/// Reads a cell's resolved `config.toml`.
pub fn load_cell(path: &Path) -> Result<CellSpec> {
    let spec: CellSpec = parse_toml(path, &read(path)?)?;
    spec.validate(path)?;
    Ok(spec)
}

/// The TOML text of a value (cells and task files are written with this).
pub fn to_toml<T: Serialize>(value: &T) -> Result<String> {
    toml::to_string_pretty(value).context("serialising a configuration to TOML")
}
