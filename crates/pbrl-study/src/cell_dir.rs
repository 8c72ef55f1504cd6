//! Running one cell in its results directory: the directory's layout and files are
//! `pbrl-results`' format (re-exported here); this module writes them, the marker last.

use crate::cell::{CellResult, csv_bytes, outer_rows};
use crate::cell_learner::Carry;
use crate::cell_learner::{Progress, Table};
use crate::config::{CellSpec, load_cell, to_toml};
use anyhow::{Context, Result};
use pbrl_nn::BackendInfo;
use std::path::Path;
use std::time::Instant;

pub use pbrl_results::{
    CARRY, CONFIG, CellRecord, MARKER, Meta, OuterCsvRow, OuterTimes, is_done, read_cell,
    read_meta, read_study, write_atomic,
};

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

/// The CPU time this process has used so far, user and system, over all its threads (exited
/// ones included), from Linux's `/proc/self/stat` (its 14th and 15th fields, in the kernel's
/// fixed `USER_HZ` of 100 ticks a second); `None` elsewhere. A cell's difference of two readings
/// is its cost in core-seconds whatever else shares the machine, where its wall time is not
/// (a sweep at `nice 19` beside a build). Read by hand: `getrusage` needs `unsafe` (denied in
/// this workspace) or a crate for one call; the file is the kernel's stable interface.
pub fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3 (the state): utime is field 14, stime 15.
    let ticks = |i: usize| fields.get(i - 3)?.parse::<u64>().ok();
    Some((ticks(14)? + ticks(15)?) as f64 / 100.0)
}

/// Makes `dir` hold exactly `spec`'s config, clearing what an unfinished earlier run left.
/// Refuses a completed cell.
pub fn prepare_cell_dir(dir: &Path, spec: &CellSpec) -> Result<()> {
    anyhow::ensure!(!is_done(dir), "{} is already complete", dir.display());
    // A human teacher's labels (and the pairs they answer) outlive an interrupted run: the
    // person's work is not redone.
    let kept: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let keep = name == crate::human::LABELS
                || (name.starts_with("pairs-") && name.ends_with(".jsonl"));
            keep.then(|| std::fs::read(e.path()).ok().map(|b| (name, b)))
                .flatten()
        })
        .collect();
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("cannot clear {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for (name, bytes) in kept {
        write_atomic(&dir.join(name), &bytes)?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_atomic(&dir.join(CONFIG), to_toml(spec)?.as_bytes())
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
        "episodes.csv",
        "reward.csv",
        "meta.json",
        CARRY,
    ] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    let carry = read_carry(dir, &spec)?;
    let t = Instant::now();
    let cpu = process_cpu_secs();
    let mut live = Live {
        bar: progress,
        events: pbrl_results::tensorboard::LiveEvents::create(dir, None)?,
        error: None,
    };
    let result = crate::cell::run_cell_in(&spec, carry.as_ref(), device, &mut live, Some(dir))
        .with_context(|| format!("cell {}", dir.display()))?;
    if let Some(e) = live.error {
        return Err(e.context(format!(
            "cell {}: its TensorBoard event files",
            dir.display()
        )));
    }
    live.events.finish()?;
    write_cell(dir, &result, &meta(backend, t, cpu, &result))
}

/// A running cell's listener: the progress bar hears the phases, TensorBoard's event files
/// (`tb/<agent>/`) get the CSV rows as they are made. The first error writing them is kept and
/// reported when the cell ends (the CSVs, the record, do not depend on it).
struct Live<'a> {
    bar: &'a mut dyn FnMut(&str),
    events: pbrl_results::tensorboard::LiveEvents,
    error: Option<anyhow::Error>,
}

impl Progress for Live<'_> {
    fn phase(&mut self, text: &str) {
        (self.bar)(text)
    }

    fn rows(&mut self, table: &Table) {
        if self.error.is_none()
            && let Err(e) = self.events.rows(table.file, &table.csv)
        {
            self.error = Some(e);
        }
    }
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
fn write_cell(dir: &Path, result: &CellResult, meta: &Meta) -> Result<()> {
    let l = &result.learner;
    write_atomic(&dir.join(l.curves.file), &l.curves.csv)?;
    if let Some(c) = &l.carry {
        write_atomic(&dir.join(CARRY), serde_json::to_string(c)?.as_bytes())?;
    }
    write_atomic(
        &dir.join("outer.csv"),
        &csv_bytes(&outer_rows(&result.outer))?,
    )?;
    write_atomic(&dir.join(l.timing.file), &l.timing.csv)?;
    write_atomic(&dir.join(l.episodes.file), &l.episodes.csv)?;
    if let Some(r) = &l.reward {
        write_atomic(&dir.join(r.file), &r.csv)?;
    }
    write_atomic(
        &dir.join("meta.json"),
        serde_json::to_string_pretty(meta)?.as_bytes(),
    )?;
    write_atomic(&dir.join(MARKER), b"complete\n")
}

fn meta(backend: &BackendInfo, t: Instant, cpu: Option<f64>, result: &CellResult) -> Meta {
    Meta {
        pbrl_version: env!("CARGO_PKG_VERSION").to_string(),
        commit: env!("PBRL_COMMIT").to_string(),
        machine: machine(),
        kernels: pbrl_nn::backend::kernel_level(),
        backend: backend.backend.clone(),
        device: backend.device.clone(),
        threads: backend.threads,
        wall_secs: t.elapsed().as_secs_f64(),
        cpu_secs: cpu.zip(process_cpu_secs()).map(|(a, b)| b - a),
        pbrl: result.learner.pbrl_times.clone(),
        baseline: result.learner.baseline_times.clone(),
        outer: result
            .outer
            .iter()
            .map(|o| OuterTimes {
                pair_collection: o.collect_secs,
                reward_training: o.train_secs,
                pair_steps: o.collect_steps,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cell::OuterRow;
    use pbrl_reward::TrainReport;

    fn row(outer: usize, report: TrainReport) -> OuterRow {
        OuterRow {
            outer,
            collected: 250,
            pairs: report.train_pairs + report.val_pairs,
            ties: 0,
            report,
            collect_steps: 0,
            collect_secs: 0.0,
            train_secs: 0.0,
            reward_moments: None,
            label_error: None,
        }
    }

    #[test]
    fn a_filtered_cell_with_an_untrained_round_writes_one_set_of_columns() {
        // Round 0 trained under a filter; round 1's pairs were all ties: the trainer's report
        // of it keeps the filter's columns (RewardTrainer::untrained_report).
        let mut trained = TrainReport::untrained();
        (trained.train_pairs, trained.val_pairs) = (8, 2);
        (trained.flagged, trained.flag_precision, trained.flag_recall) =
            (Some(2), Some(0.5), Some(1.0));
        let mut idle = TrainReport::untrained();
        (idle.flagged, idle.flag_precision, idle.flag_recall) =
            (Some(0), Some(f64::NAN), Some(f64::NAN));
        let bytes = csv_bytes(&outer_rows(&[row(0, trained.clone()), row(1, idle)])).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let widths: Vec<usize> = text.lines().map(|l| l.split(',').count()).collect();
        assert_eq!(widths, [18, 18, 18], "{text}");
        // Rows that disagree on the columns cannot be written into one file: what the
        // trainer's report of an untrained round prevents.
        let mixed = csv_bytes(&outer_rows(&[
            row(0, trained),
            row(1, TrainReport::untrained()),
        ]));
        assert!(mixed.is_err());
    }
}
