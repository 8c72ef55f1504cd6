//! One results directory per cell, and reading them back.
//!
//! ```text
//! cells/ENV_ID/eps-ε/seed-N/
//!   config.toml   the resolved CellSpec (written before the cell runs)
//!   ppo.csv       a row per PPO iteration and agent: evaluation and PPO statistics
//!   sac.csv       (appendix E, instead of ppo.csv) a row per evaluation and agent: evaluation
//!                 and SAC statistics of the step before it
//!   outer.csv     a row per outer iteration: reward-model loss, accuracies, flip rate, correlations
//!   timing.csv    a row per PPO iteration and agent: wall-clock times and steps per second
//!   meta.json     backend, device, threads, wall time per phase
//!   carry.json    (quirk §6.6 only) what the next cell of the seed group starts from: the
//!                 training environments' observation statistics
//!   DONE          written last, by an atomic rename: the cell is complete
//! ```
//!
//! `ppo.csv` and `outer.csv` are functions of the configuration, the seed and the backend only,
//! so the same cell run twice gives byte-identical files; everything measured in seconds is kept
//! in `timing.csv` and `meta.json`.

use crate::algorithm1::{Carry, CellResult, OuterRow, PhaseTimes, run_cell};
use crate::appendix_e::{SacCellResult, run_sac_cell};
use crate::config::{CellSpec, load_cell, to_toml};
use anyhow::{Context, Result};
use pbrl_nn::BackendInfo;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub const CONFIG: &str = "config.toml";
pub const MARKER: &str = "DONE";
pub const CARRY: &str = "carry.json";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoCsvRow {
    pub agent: String,
    pub outer: usize,
    pub iteration: usize,
    pub steps: usize,
    pub eval_mean: f64,
    pub eval_std: f64,
    pub eval_min: f64,
    pub eval_max: f64,
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub old_approx_kl: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub explained_variance: f64,
    pub learning_rate: f64,
    pub gradient_steps: usize,
    /// Training episodes that ended in this iteration's rollout, and their mean true return
    /// (NaN when none ended).
    pub train_episodes: usize,
    pub train_return_mean: f64,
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
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacCsvRow {
    pub agent: String,
    pub outer: usize,
    pub steps: usize,
    pub eval_mean: f64,
    pub eval_std: f64,
    pub eval_min: f64,
    pub eval_max: f64,
    pub qf1_loss: f64,
    pub qf2_loss: f64,
    pub qf1_value: f64,
    pub qf2_value: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    pub alpha_loss: f64,
    pub train_episodes: usize,
    pub train_return_mean: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacTimingCsvRow {
    pub agent: String,
    pub steps: usize,
    pub eval_secs: f64,
}

/// One point of a learning curve, whatever the learner.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalPoint {
    pub agent: String,
    pub steps: usize,
    pub eval_mean: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingCsvRow {
    pub agent: String,
    pub iteration: usize,
    pub sps: f64,
    pub rollout_secs: f64,
    pub rollout_env_secs: f64,
    pub rollout_policy_secs: f64,
    pub reward_secs: f64,
    pub update_secs: f64,
    pub eval_secs: f64,
    /// Environment steps the evaluation simulated (its episodes' lengths).
    pub eval_steps: usize,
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
    pub backend: String,
    pub device: String,
    pub threads: usize,
    pub wall_secs: f64,
    pub pbrl: PhaseTimes,
    pub baseline: Option<PhaseTimes>,
    pub outer: Vec<OuterTimes>,
}

/// "CPU model, N cores": `/proc/cpuinfo`'s model name where there is one, and the logical
/// cores the process may use.
fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{model}, {cores} cores")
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

/// Makes `dir` hold exactly `spec`'s config, clearing what an unfinished earlier run left.
/// Refuses a completed cell.
pub fn prepare_cell_dir(dir: &Path, spec: &CellSpec) -> Result<()> {
    anyhow::ensure!(!is_done(dir), "{} is already complete", dir.display());
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_atomic(&dir.join(CONFIG), to_toml(spec)?.as_bytes())
}

fn csv_bytes<T: Serialize>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner().map_err(|e| e.into_error())?)
}

pub fn ppo_rows(result: &CellResult) -> Vec<PpoCsvRow> {
    result
        .ppo
        .iter()
        .map(|r| {
            let n = r.log.episodes.len();
            let mean = if n == 0 {
                f64::NAN
            } else {
                r.log.episodes.iter().map(|e| e.0).sum::<f64>() / n as f64
            };
            PpoCsvRow {
                agent: r.agent.to_string(),
                outer: r.outer,
                iteration: r.iteration,
                steps: r.steps,
                eval_mean: r.eval.mean,
                eval_std: r.eval.std,
                eval_min: r.eval.min,
                eval_max: r.eval.max,
                policy_loss: r.log.policy_loss,
                value_loss: r.log.value_loss,
                entropy: r.log.entropy,
                old_approx_kl: r.log.old_approx_kl,
                approx_kl: r.log.approx_kl,
                clip_fraction: r.log.clip_fraction,
                explained_variance: r.log.explained_variance,
                learning_rate: r.log.learning_rate,
                gradient_steps: r.log.gradient_steps,
                train_episodes: n,
                train_return_mean: mean,
            }
        })
        .collect()
}

fn sac_rows(result: &SacCellResult) -> Vec<SacCsvRow> {
    result
        .rows
        .iter()
        .map(|r| {
            let l = r.losses.clone().unwrap_or(pbrl_sac::Losses {
                qf1_loss: f64::NAN,
                qf2_loss: f64::NAN,
                qf1_value: f64::NAN,
                qf2_value: f64::NAN,
                actor_loss: f64::NAN,
                alpha: f64::NAN,
                alpha_loss: f64::NAN,
            });
            SacCsvRow {
                agent: r.agent.to_string(),
                outer: r.outer,
                steps: r.steps,
                eval_mean: r.eval.mean,
                eval_std: r.eval.std,
                eval_min: r.eval.min,
                eval_max: r.eval.max,
                qf1_loss: l.qf1_loss,
                qf2_loss: l.qf2_loss,
                qf1_value: l.qf1_value,
                qf2_value: l.qf2_value,
                actor_loss: l.actor_loss,
                alpha: l.alpha,
                alpha_loss: l.alpha_loss,
                train_episodes: r.train_episodes,
                train_return_mean: r.train_return_mean,
            }
        })
        .collect()
}

pub fn outer_rows(outer: &[OuterRow]) -> Vec<OuterCsvRow> {
    outer
        .iter()
        .map(|o| {
            let last = o.report.epochs.last();
            OuterCsvRow {
                outer: o.outer,
                collected: o.collected,
                pairs: o.pairs,
                ties: o.ties,
                train_pairs: o.report.train_pairs,
                val_pairs: o.report.val_pairs,
                final_loss: last.map_or(f64::NAN, |e| e.loss),
                final_train_accuracy: last.map_or(f64::NAN, |e| e.train_accuracy),
                best_val_accuracy: o.report.best_val_accuracy,
                val_accuracy_true: o.report.val_accuracy_true,
                paper_val_accuracy: o.report.best_val_accuracy_batch_mean,
                paper_val_accuracy_true: o.report.val_accuracy_batch_mean_true,
                effective_flip_rate: o.report.effective_flip_rate,
                pearson: o.report.pearson,
                spearman: o.report.spearman,
            }
        })
        .collect()
}

fn timing_rows(result: &CellResult) -> Vec<TimingCsvRow> {
    result
        .ppo
        .iter()
        .map(|r| TimingCsvRow {
            agent: r.agent.to_string(),
            iteration: r.iteration,
            sps: r.log.sps,
            rollout_secs: r.log.rollout_secs,
            rollout_env_secs: r.log.rollout_env_secs,
            rollout_policy_secs: r.log.rollout_policy_secs,
            reward_secs: r.log.reward_secs,
            update_secs: r.log.update_secs,
            eval_secs: r.eval_secs,
            eval_steps: r.eval.lengths.iter().sum(),
        })
        .collect()
}

/// Runs the cell whose `config.toml` is in `dir` and writes its results, the marker last.
pub fn run_cell_dir(
    dir: &Path,
    device: &burn::tensor::Device,
    backend: &BackendInfo,
    progress: &mut dyn FnMut(&str),
) -> Result<()> {
    let spec = load_cell(&dir.join(CONFIG))?;
    anyhow::ensure!(!is_done(dir), "{} is already complete", dir.display());
    for f in [
        "ppo.csv",
        "sac.csv",
        "outer.csv",
        "timing.csv",
        "meta.json",
        CARRY,
    ] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let carry = read_carry(dir, &spec)?;
    let t = Instant::now();
    if let Some(sac) = &spec.sac {
        let result = run_sac_cell(&spec, sac, device, progress)
            .with_context(|| format!("cell {}", dir.display()))?;
        let timing: Vec<SacTimingCsvRow> = result
            .rows
            .iter()
            .map(|r| SacTimingCsvRow {
                agent: r.agent.to_string(),
                steps: r.steps,
                eval_secs: r.eval_secs,
            })
            .collect();
        let meta = meta(
            backend,
            t,
            &result.pbrl_times,
            &result.baseline_times,
            &result.outer,
        );
        let curves = ("sac.csv", csv_bytes(&sac_rows(&result))?);
        return write_cell(dir, curves, &result.outer, csv_bytes(&timing)?, &meta, None);
    }
    let result = run_cell(&spec, carry.as_ref(), device, progress)
        .with_context(|| format!("cell {}", dir.display()))?;
    let meta = meta(
        backend,
        t,
        &result.pbrl_times,
        &result.baseline_times,
        &result.outer,
    );
    let curves = ("ppo.csv", csv_bytes(&ppo_rows(&result))?);
    write_cell(
        dir,
        curves,
        &result.outer,
        csv_bytes(&timing_rows(&result))?,
        &meta,
        result.carry.as_ref(),
    )
}

/// What the cell before this one in its seed group left (§6.6), read from that cell's
/// directory, which must be complete; `None` for a cell that continues no other.
pub fn read_carry(dir: &Path, spec: &CellSpec) -> Result<Option<Carry>> {
    let Some(prev) = spec.previous_dir(dir) else {
        return Ok(None);
    };
    let e = spec.continues.expect("previous_dir implies continues");
    anyhow::ensure!(
        is_done(&prev),
        "{} continues the training environment of the ε = {e} cell of its seed (quirk §6.6, \
         shared_training_env), and {} is not complete; run the whole study with `pbrl sweep` \
         (it runs a seed's cells in order), or switch the quirk off",
        dir.display(),
        prev.display()
    );
    let path = prev.join(CARRY);
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (the state this cell continues)",
            path.display()
        )
    })?;
    let carry =
        serde_json::from_str(&text).with_context(|| format!("{}: malformed", path.display()))?;
    Ok(Some(carry))
}

/// Writes a finished cell's files, the marker last.
fn write_cell(
    dir: &Path,
    (curves_name, curves): (&str, Vec<u8>),
    outer: &[OuterRow],
    timing: Vec<u8>,
    meta: &Meta,
    carry: Option<&Carry>,
) -> Result<()> {
    write_atomic(&dir.join(curves_name), &curves)?;
    if let Some(c) = carry {
        write_atomic(&dir.join(CARRY), serde_json::to_string(c)?.as_bytes())?;
    }
    write_atomic(&dir.join("outer.csv"), &csv_bytes(&outer_rows(outer))?)?;
    write_atomic(&dir.join("timing.csv"), &timing)?;
    write_atomic(
        &dir.join("meta.json"),
        serde_json::to_string_pretty(meta)?.as_bytes(),
    )?;
    write_atomic(&dir.join(MARKER), b"complete\n")
}

fn meta(
    backend: &BackendInfo,
    t: Instant,
    pbrl: &PhaseTimes,
    baseline: &Option<PhaseTimes>,
    outer: &[OuterRow],
) -> Meta {
    Meta {
        pbrl_version: env!("CARGO_PKG_VERSION").to_string(),
        commit: env!("PBRL_COMMIT").to_string(),
        machine: machine(),
        backend: backend.backend.clone(),
        device: backend.device.clone(),
        threads: backend.threads,
        wall_secs: t.elapsed().as_secs_f64(),
        pbrl: pbrl.clone(),
        baseline: baseline.clone(),
        outer: outer
            .iter()
            .map(|o| OuterTimes {
                pair_collection: o.collect_secs,
                reward_training: o.train_secs,
                pair_steps: o.collect_steps,
            })
            .collect(),
    }
}

/// A completed cell read back from disk.
#[derive(Debug, Clone)]
pub struct CellRecord {
    pub dir: PathBuf,
    pub spec: CellSpec,
    /// Empty for appendix-E (SAC) cells.
    pub ppo: Vec<PpoCsvRow>,
    /// The learning curves of the cell's agents, from `ppo.csv` or `sac.csv`.
    pub evals: Vec<EvalPoint>,
    pub outer: Vec<OuterCsvRow>,
    pub meta: Meta,
}

fn read_csv<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    r.deserialize()
        .collect::<Result<Vec<T>, _>>()
        .with_context(|| format!("{}: malformed row", path.display()))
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
    let spec = load_cell(&dir.join(CONFIG))?;
    let (ppo, evals) = if spec.sac.is_some() {
        let rows: Vec<SacCsvRow> = read_csv(&dir.join("sac.csv"))?;
        let evals = rows
            .into_iter()
            .map(|r| EvalPoint {
                agent: r.agent,
                steps: r.steps,
                eval_mean: r.eval_mean,
            })
            .collect();
        (Vec::new(), evals)
    } else {
        let rows: Vec<PpoCsvRow> = read_csv(&dir.join("ppo.csv"))?;
        let evals = rows
            .iter()
            .map(|r| EvalPoint {
                agent: r.agent.clone(),
                steps: r.steps,
                eval_mean: r.eval_mean,
            })
            .collect();
        (rows, evals)
    };
    Ok(CellRecord {
        dir: dir.to_path_buf(),
        spec,
        ppo,
        evals,
        outer: read_csv(&dir.join("outer.csv"))?,
        meta,
    })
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
