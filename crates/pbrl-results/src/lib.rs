//! The format of a pbrl results directory, which the runner (`pbrl-study`) writes and the
//! report and figures (`pbrl-report`) read: where a study's cells lie, what each file holds,
//! and reading completed cells back. It knows nothing of the learners: a cell's grid point is
//! read from its `config.toml` as a [`CellKey`], the rest of that file is the runner's.
//!
//! ```text
//! OUT/study.toml             the study as resolved
//! OUT/sweeps.tsv             one line per `pbrl sweep` that ran (its wall time)
//! OUT/cells/ENV_ID[/METHOD]/eps-ε/seed-N/     (controls: ENV_ID/untrained|constant/seed-N)
//!   config.toml   the resolved cell (written before the cell runs)
//!   ppo.csv       a row per PPO iteration and agent: evaluation and PPO statistics
//!   sac.csv       (appendix E, instead of ppo.csv) a row per evaluation and agent: evaluation
//!                 and SAC statistics of the step before it
//!   outer.csv     a row per outer iteration: reward-model loss, accuracies, flip rate, correlations
//!   timing.csv    a row per PPO iteration (evaluation, SAC) and agent: wall-clock times
//!   meta.json     commit, machine, backend, device, threads, wall time per phase
//!   carry.json    (quirk §6.6 only) what the next cell of the seed group starts from
//!   episodes.csv  a row per training episode and agent: its step, true return and length
//!   reward.csv    (cells whose agent trains on r̂) a row per outer iteration and agent: r̂'s
//!                 mean, std and share positive on the agent's own training transitions, and
//!                 its Pearson correlation with the true reward there
//!   tb/AGENT/events.out.tfevents.*   TensorBoard's view of the CSVs ([`tensorboard`]),
//!                 written as the cell runs, and by `pbrl tensorboard`; no reader reads it
//!   DONE          written last, by an atomic rename: the cell is complete
//! ```
//!
//! Published results may hold `ppo.csv.gz`, `sac.csv.gz` and `timing.csv.gz` instead
//! ([`compress_cell`]); every reader here takes either.
//!
//! `ppo.csv`, `sac.csv`, `outer.csv` and `reward.csv` are functions of the configuration, the seed and the
//! backend only, so the same cell run twice gives byte-identical files; everything measured in
//! seconds is kept in `timing.csv` and `meta.json`.

pub mod csv;
pub mod labels;
pub mod tensorboard;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const CONFIG: &str = "config.toml";
pub const MARKER: &str = "DONE";
pub const CARRY: &str = "carry.json";
pub const SWEEPS: &str = "sweeps.tsv";

/// What a cell's agent is trained on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellReward {
    /// The reward model trained on the teacher's preferences (Algorithm 1).
    #[default]
    Learned,
    /// The reward model as initialised, never trained: same architecture, scaling and
    /// initial weights as the learned cells' (the same stream), no pair collected.
    Untrained,
    /// The midpoint of the reward model's output range at every step (0.5 for CartPole's
    /// sigmoid, −0.5 for Acrobot's, 0 for the MuJoCo tasks' [−10, 10]).
    Constant,
}

impl CellReward {
    pub fn is_learned(&self) -> bool {
        *self == CellReward::Learned
    }

    /// The control's name (`untrained`, `constant`), as in study files and directories.
    pub fn name(self) -> &'static str {
        match self {
            CellReward::Learned => "learned",
            CellReward::Untrained => "untrained",
            CellReward::Constant => "constant",
        }
    }
}

/// `ENV_ID/eps-ε/seed-N`.
pub fn cell_rel_dir(env_id: &str, epsilon: f64, seed: u64) -> PathBuf {
    PathBuf::from(env_id)
        .join(format!("eps-{epsilon}"))
        .join(format!("seed-{seed}"))
}

/// A cell's directory under a study's `cells/`: `ENV_ID[/METHOD]/eps-ε/seed-N`, or
/// `ENV_ID/CONTROL/seed-N` for a control.
pub fn cell_dir(
    env_id: &str,
    method: Option<&str>,
    reward: CellReward,
    epsilon: f64,
    seed: u64,
) -> PathBuf {
    match reward {
        CellReward::Learned => {
            let base = match method {
                Some(m) => PathBuf::from(env_id).join(m),
                None => PathBuf::from(env_id),
            };
            base.join(cell_rel_dir("", epsilon, seed))
        }
        control => PathBuf::from(env_id)
            .join(control.name())
            .join(format!("seed-{seed}")),
    }
}

/// Wall time of one agent's phases, in seconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    pub pair_collection: f64,
    pub reward_training: f64,
    /// PPO: environment steps, acting, and (PbRL) the learned reward of every step. SAC: the
    /// random warm-up steps.
    pub rollout: f64,
    /// PPO: the updates. SAC: the training steps (environment step and update).
    #[serde(alias = "ppo_update")]
    pub update: f64,
    pub evaluation: f64,
}

impl PhaseTimes {
    pub fn total(&self) -> f64 {
        self.pair_collection + self.reward_training + self.rollout + self.update + self.evaluation
    }
}

/// The task of a [`CellKey`].
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TaskKey {
    pub env_id: String,
    /// The budget, for the records a complete cell must hold (absent: not checked).
    #[serde(default)]
    pub outer_iterations: Option<usize>,
    #[serde(default)]
    pub ppo_iterations: Option<usize>,
    /// PPO iterations between evaluations within an outer iteration, whose last is always
    /// evaluated (absent: 1, every iteration).
    #[serde(default)]
    pub eval_every: Option<usize>,
    /// Pairs per outer iteration (with `outer_iterations`, the cell's label budget).
    #[serde(default)]
    pub pairs: Option<usize>,
}

/// The evaluations of one outer iteration of `ppo_iterations` PPO iterations evaluated every
/// `eval_every` and at its last.
pub fn evals_per_outer(ppo_iterations: usize, eval_every: usize) -> usize {
    let e = eval_every.max(1);
    ppo_iterations / e + usize::from(!ppo_iterations.is_multiple_of(e))
}

/// An appendix-E cell's `[sac]` table: the budget its records must show.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SacKey {
    pub steps_per_outer: usize,
    pub eval_every: usize,
    pub baseline_steps: usize,
}

/// The grid point of a cell, as its `config.toml` records it (the other keys are the
/// runner's, ignored here).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CellKey {
    pub study: String,
    pub seed: u64,
    pub epsilon: f64,
    /// The reward-learning method's name, in a study with a methods axis: `method.name` (or,
    /// in cells written before the method tables, `method` itself).
    #[serde(default, deserialize_with = "method_name")]
    pub method: Option<String>,
    #[serde(default)]
    pub reward: CellReward,
    /// Whether the cell trains the task-reward baseline too.
    #[serde(default)]
    pub baseline: bool,
    pub task: TaskKey,
    /// Present in appendix-E (SAC) cells.
    #[serde(default, rename = "sac")]
    sac_table: Option<SacKey>,
}

/// A cell's `method`: its name as a string (cells written before the method tables), or the
/// `name` of its `[method]` table (every other key of it ignored).
fn method_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    #[derive(Deserialize)]
    struct Table {
        #[serde(default)]
        name: Option<String>,
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Spelling {
        Name(String),
        Table(Table),
    }
    Ok(match Option::<Spelling>::deserialize(d)? {
        None => None,
        Some(Spelling::Name(n)) => Some(n),
        Some(Spelling::Table(t)) => t.name,
    })
}

impl CellKey {
    /// The evaluations each agent of a complete cell has recorded at least, by its budget:
    /// PPO after every `eval_every`-th iteration and each outer iteration's last, SAC every
    /// `eval_every` steps (`None`: an older
    /// config without the budget keys, not checked).
    pub fn expected_evals(&self) -> Option<Vec<(&'static str, usize)>> {
        let outer = self.task.outer_iterations?;
        let (pbrl, baseline) = match &self.sac_table {
            Some(s) if s.eval_every > 0 => (
                outer * (s.steps_per_outer / s.eval_every),
                s.baseline_steps / s.eval_every,
            ),
            Some(_) => return None,
            None => {
                let n = outer
                    * evals_per_outer(self.task.ppo_iterations?, self.task.eval_every.unwrap_or(1));
                (n, n)
            }
        };
        let mut out = vec![("pbrl", pbrl)];
        if self.baseline {
            out.push(("baseline", baseline));
        }
        Some(out)
    }

    /// `"SAC"` for appendix-E cells, `"PPO"` otherwise.
    pub fn learner(&self) -> &'static str {
        if self.sac_table.is_some() {
            "SAC"
        } else {
            "PPO"
        }
    }

    /// The cell's directory under `cells/`.
    pub fn rel_dir(&self) -> PathBuf {
        cell_dir(
            &self.task.env_id,
            self.method.as_deref(),
            self.reward,
            self.epsilon,
            self.seed,
        )
    }
}

/// The grid point of the cell in `dir`.
pub fn read_key(dir: &Path) -> Result<CellKey> {
    let path = dir.join(CONFIG);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}: malformed", path.display()))
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OuterCsvRow {
    pub outer: usize,
    /// Pairs collected; of them, `pairs` labelled by the teacher and `ties` with equal true
    /// returns.
    pub collected: usize,
    pub pairs: usize,
    pub ties: usize,
    pub train_pairs: usize,
    pub val_pairs: usize,
    /// Loss and accuracies of the last epoch.
    pub final_loss: f64,
    pub final_train_accuracy: f64,
    /// Pooled validation accuracy (every validation pair counted once), best over the epochs,
    /// against the delivered labels.
    pub best_val_accuracy: f64,
    /// Pooled, against the true labels, at the same epoch.
    pub val_accuracy_true: f64,
    /// The paper's Fig. 8 number as the authors computed it: the mean of per-batch
    /// accuracies (batches of 32 and the remainder, equal sums count as "A preferred"), best
    /// over the epochs, against the delivered labels.
    pub paper_val_accuracy: f64,
    /// The same mean of batch accuracies against the true labels, at that epoch.
    pub paper_val_accuracy_true: f64,
    pub effective_flip_rate: f64,
    pub pearson: f64,
    pub spearman: f64,
    /// Under a label filter (RIME, co-teaching): the training pairs it flipped or left out in
    /// the last epoch, and their precision and recall against the pairs the teacher really
    /// flipped. Absent (no column) without a filter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flagged: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flag_precision: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flag_recall: Option<f64>,
    /// Under one of B-Pref's teachers (stochastic, myopic, skip, equal): the round's labels'
    /// distance from a perfect teacher's (`pbrl_reward::label_error`: a wrong label 1, an
    /// "equal" one ½, over the pairs whose true returns differ), the teacher's ε-equivalent.
    /// Absent (no column) under the paper's teacher.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_error: Option<f64>,
}

/// One point of a learning curve, whatever the learner: the columns every learner's curves
/// file (`ppo.csv`, `sac.csv`) begins with that the report reads (the rest are the
/// learner's own statistics, which no report reads; serde skips them).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EvalPoint {
    pub agent: String,
    pub steps: usize,
    pub eval_mean: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OuterTimes {
    pub pair_collection: f64,
    pub reward_training: f64,
    /// Environment steps of the pairs' segments (absent in cells recorded before it was).
    #[serde(default)]
    pub pair_steps: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Meta {
    pub pbrl_version: String,
    /// The commit of the code that computed the cell (`-dirty` with uncommitted changes;
    /// absent in cells recorded before it was).
    #[serde(default)]
    pub commit: String,
    /// The machine: CPU model and logical cores (absent in cells recorded before it was).
    #[serde(default)]
    pub machine: String,
    /// The CPU's floating-point kernel level (`pbrl_nn::backend::kernel_level`, e.g. `x86_64
    /// avx2+fma (no avx512f)`): at another level the same seed computes other last digits
    /// (absent in cells recorded before it was).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub kernels: String,
    pub backend: String,
    pub device: String,
    pub threads: usize,
    pub wall_secs: f64,
    /// The CPU time the cell's process spent on it, user and system, all threads (Linux;
    /// absent elsewhere and in cells recorded before it was): its cost whatever shared the
    /// machine, where `wall_secs × threads` is an upper bound on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_secs: Option<f64>,
    pub pbrl: PhaseTimes,
    pub baseline: Option<PhaseTimes>,
    pub outer: Vec<OuterTimes>,
}

/// Writes `bytes` to `path` through a temporary file and a rename, so that `path` is either
/// absent or complete.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))
}

pub fn is_done(dir: &Path) -> bool {
    dir.join(MARKER).is_file()
}

/// What `out/sweeps.tsv` records: the sweeps' total wall time, how many sweeps there were and
/// how many cells they computed between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepsRecord {
    pub wall_secs: f64,
    pub sweeps: usize,
    pub computed: usize,
}

/// The sweeps recorded in `out/sweeps.tsv` (`None` without the file).
pub fn sweeps_record(out: &Path) -> Option<SweepsRecord> {
    let text = std::fs::read_to_string(out.join(SWEEPS)).ok()?;
    let mut record = SweepsRecord {
        wall_secs: 0.0,
        sweeps: 0,
        computed: 0,
    };
    for line in text.lines().skip(1) {
        let mut fields = line.split('\t').skip(1);
        if let Some(secs) = fields.next().and_then(|f| f.parse::<f64>().ok()) {
            record.wall_secs += secs;
            record.sweeps += 1;
            record.computed += fields.next().and_then(|f| f.parse().ok()).unwrap_or(0);
        }
    }
    Some(record)
}

/// A completed cell read back from disk.
#[derive(Debug, Clone)]
pub struct CellRecord {
    pub dir: PathBuf,
    /// The grid point of the cell, from its `config.toml`.
    pub spec: CellKey,
    /// The learning curves of the cell's agents, from `ppo.csv` or `sac.csv`.
    pub evals: Vec<EvalPoint>,
    pub outer: Vec<OuterCsvRow>,
    pub meta: Meta,
}

/// The per-iteration CSVs of a cell, which [`compress_cell`] gzips in published results.
pub const COMPRESSIBLE: [&str; 4] = ["ppo.csv", "sac.csv", "timing.csv", "episodes.csv"];

/// The path of `path` gzipped: `ppo.csv` → `ppo.csv.gz`.
fn gz_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".gz");
    PathBuf::from(name)
}

/// The contents of `path`, or of `path.gz` decompressed when only that is there.
pub fn read_maybe_gz(path: &Path) -> Result<Vec<u8>> {
    use std::io::Read;
    if path.is_file() {
        return std::fs::read(path).with_context(|| format!("cannot read {}", path.display()));
    }
    let gz = gz_path(path);
    let file = std::fs::File::open(&gz)
        .with_context(|| format!("cannot read {} (nor {})", path.display(), gz.display()))?;
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(file)
        .read_to_end(&mut out)
        .with_context(|| format!("{}: not a gzip file", gz.display()))?;
    Ok(out)
}

/// The rows of the CSV at `path` (or `path.gz`).
pub fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let bytes = read_maybe_gz(path)?;
    ::csv::Reader::from_reader(bytes.as_slice())
        .deserialize()
        .collect::<Result<Vec<T>, _>>()
        .with_context(|| format!("{}: malformed row", path.display()))
}

/// Gzips the per-iteration CSVs ([`COMPRESSIBLE`]) of the complete cell in `dir` in place
/// (`ppo.csv` → `ppo.csv.gz`, the original removed), for publishing: every reader of this crate
/// reads either form. Deterministic (no file name or time in the header), so the same cell
/// gives the same bytes. Returns the files compressed.
pub fn compress_cell(dir: &Path) -> Result<usize> {
    use std::io::Write;
    anyhow::ensure!(is_done(dir), "{} is not a complete cell", dir.display());
    let mut n = 0;
    for name in COMPRESSIBLE {
        let path = dir.join(name);
        if !path.is_file() {
            continue;
        }
        let bytes =
            std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut enc = flate2::GzBuilder::new()
            .mtime(0)
            .write(Vec::new(), flate2::Compression::best());
        enc.write_all(&bytes)?;
        write_atomic(&gz_path(&path), &enc.finish()?)?;
        std::fs::remove_file(&path).with_context(|| format!("cannot remove {}", path.display()))?;
        n += 1;
    }
    Ok(n)
}

/// A cell's `meta.json`.
pub fn read_meta(dir: &Path) -> Result<Meta> {
    let path = dir.join("meta.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: malformed", path.display()))
}

pub fn read_cell(dir: &Path) -> Result<CellRecord> {
    let meta = read_meta(dir)?;
    let spec = read_key(dir)?;
    let curves = if spec.learner() == "SAC" {
        "sac.csv"
    } else {
        "ppo.csv"
    };
    let mut evals: Vec<EvalPoint> = read_csv(&dir.join(curves))?;
    // A PPO iteration that was not evaluated (`eval_every` > 1) has its row, with NaN in the
    // evaluation's columns; an evaluation's mean return is never NaN.
    evals.retain(|p| !p.eval_mean.is_nan());
    let outer: Vec<OuterCsvRow> = read_csv(&dir.join("outer.csv"))?;
    check_records(dir, curves, &spec, &evals, &outer)?;
    Ok(CellRecord {
        dir: dir.to_path_buf(),
        spec,
        evals,
        outer,
        meta,
    })
}

/// A complete cell's records must be there: at least the evaluations its budget implies for
/// each agent (an empty file, one holding only its header, or a gzip of something else has
/// none), and a row per outer iteration of a learned cell. An error names the file: a reader
/// never leaves such a cell out silently.
fn check_records(
    dir: &Path,
    curves: &str,
    spec: &CellKey,
    evals: &[EvalPoint],
    outer: &[OuterCsvRow],
) -> Result<()> {
    let file = dir.join(curves);
    anyhow::ensure!(
        !evals.is_empty(),
        "{}: the cell is complete but its curves file holds no evaluation (empty, only a \
         header, or not this CSV)",
        file.display()
    );
    if let Some(expected) = spec.expected_evals() {
        for (agent, n) in expected {
            let have = evals.iter().filter(|e| e.agent == agent).count();
            anyhow::ensure!(
                have >= n,
                "{}: agent {agent} has {have} evaluation(s); the cell's config.toml implies {n}",
                file.display()
            );
        }
    }
    if spec.reward.is_learned()
        && let Some(d) = spec.task.outer_iterations
    {
        anyhow::ensure!(
            outer.len() >= d,
            "{}: {} row(s) for the {d} outer iterations of the cell's config.toml",
            dir.join("outer.csv").display(),
            outer.len()
        );
    }
    Ok(())
}

/// Every completed cell under `root/cells` (cells without their marker are skipped), in path
/// order.
pub fn read_study(root: &Path) -> Result<Vec<CellRecord>> {
    let cells = root.join("cells");
    anyhow::ensure!(
        cells.is_dir(),
        "{} holds no results (no cells/ directory); run `pbrl sweep` first",
        root.display()
    );
    let mut dirs = Vec::new();
    let mut stack = vec![cells];
    while let Some(d) = stack.pop() {
        if d.join(CONFIG).is_file() {
            if is_done(&d) {
                dirs.push(d);
            }
            continue;
        }
        for entry in
            std::fs::read_dir(&d).with_context(|| format!("cannot list {}", d.display()))?
        {
            let p = entry?.path();
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    dirs.sort();
    dirs.iter().map(|d| read_cell(d)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pbrl-results-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join("ppo.csv"),
            "agent,steps,eval_mean\npbrl,64,1.5\npbrl,128,NaN\n",
        )
        .unwrap();
        std::fs::write(d.join("outer.csv"), "outer\n0\n").unwrap();
        d
    }

    #[test]
    fn compressed_cells_read_as_they_were_and_compress_the_same_every_time() {
        let (a, b) = (cell("a"), cell("b"));
        let before: Vec<EvalPoint> = read_csv(&a.join("ppo.csv")).unwrap();
        assert!(compress_cell(&a).is_err(), "an incomplete cell is refused");
        for d in [&a, &b] {
            std::fs::write(d.join(MARKER), "complete\n").unwrap();
            assert_eq!(compress_cell(d).unwrap(), 1);
        }
        assert!(!a.join("ppo.csv").exists() && a.join("ppo.csv.gz").is_file());
        assert!(a.join("outer.csv").is_file(), "outer.csv stays as it is");
        let after: Vec<EvalPoint> = read_csv(&a.join("ppo.csv")).unwrap();
        assert_eq!(format!("{before:?}"), format!("{after:?}"));
        assert_eq!(
            std::fs::read(a.join("ppo.csv.gz")).unwrap(),
            std::fs::read(b.join("ppo.csv.gz")).unwrap()
        );
        let e = read_csv::<EvalPoint>(&a.join("sac.csv")).unwrap_err();
        assert!(format!("{e:#}").contains("sac.csv.gz"), "{e:#}");
    }

    #[test]
    fn the_sweeps_record_sums_wall_time_and_computed_cells() {
        let d = cell("sweeps");
        assert_eq!(sweeps_record(&d), None, "no sweeps.tsv, no record");
        std::fs::write(
            d.join(SWEEPS),
            "commit\twall_secs\tcomputed\tinterrupted\nabc\t10.5\t3\tfalse\ndef\t4.5\t2\ttrue\n",
        )
        .unwrap();
        let r = sweeps_record(&d).unwrap();
        assert_eq!((r.wall_secs, r.sweeps, r.computed), (15.0, 2, 5));
    }
}
