//! `pbrl sweep --slurm`: a study as a SLURM job array, one array task per unit of work (a
//! cell, or a seed group under §6.6), run by the same worker as a local sweep (`pbrl cell
//! DIR…`), plus a dependent job that draws the figures and writes the table; and `pbrl status`,
//! which says of every unit whether it is done, running, failed or missing, for SLURM and
//! local sweeps alike.
//!
//! What a submission writes under `OUT/slurm/`:
//! - `units.tsv`: `index  cells  directories` — the array index of each unit of work, in the
//!   order a local sweep starts them (longest first), its cell count and its cell directories
//!   (relative to `OUT`, comma-separated). A local sweep writes the same file as
//!   `OUT/units.tsv`.
//! - `sweep.sbatch`: the array job (one CPU per task, `--requeue`, logs in
//!   `OUT/slurm/logs/%A_%a.out`), readable by a person;
//! - `jobs.tsv`: every submission's job ids and array indices.
//!
//! Submitting again submits only the units that are not complete (an explicit `--array`
//! list), so a cluster run resumes like a local one. A unit's cells are prepared (cleared,
//! `config.toml` written) at submission; a worker skips cells already complete, and a cell is
//! a result only once its `DONE` marker is renamed into place, so a task killed or requeued
//! midway leaves nothing a later run could mistake for one.

use crate::cell_dir::{self, is_done, prepare_cell_dir};
use crate::config::Study;
use crate::units::{Unit, check_same, read_units, unit_dirs, write_units};
use anyhow::{Context, Result, bail};
use pbrl_nn::BackendInfo;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The worker's lock file in a cell directory while it computes the cell: who holds it.
pub const RUNNING: &str = "RUNNING";

/// `pbrl sweep --slurm`'s options.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// `--time`, `HH:MM:SS` (or any form `sbatch` takes) per array task.
    pub time: Option<String>,
    /// At most this many array tasks at once (`%N`).
    pub max_parallel: Option<usize>,
    /// Passed to every `sbatch` as they are.
    pub sbatch_args: Vec<String>,
    /// Write the files, submit nothing.
    pub dry_run: bool,
    /// The `pbrl` executable the tasks run (absolute).
    pub exe: PathBuf,
    pub backend: Option<String>,
    pub backend_info: BackendInfo,
}

/// What a submission did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Submission {
    /// Array indices submitted (the units not complete).
    pub indices: Vec<usize>,
    /// The array jobs' ids (several where the array was split), empty for a dry run.
    pub array_jobs: Vec<String>,
    /// The dependent plot-and-report job's id.
    pub report_job: Option<String>,
    pub script: PathBuf,
    pub units: PathBuf,
}

/// `sbatch`'s `--array` list for `indices` (ascending): runs as `a-b`, e.g. `0-3,7,12-15`.
pub fn array_list(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end = indices[i];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(",")
}

/// `indices` split so that no array index reaches `max_array_size` (SLURM's `MaxArraySize`):
/// `(offset, indices − offset)` per array job.
pub fn split_arrays(indices: &[usize], max_array_size: usize) -> Vec<(usize, Vec<usize>)> {
    let mut out: Vec<(usize, Vec<usize>)> = Vec::new();
    for &i in indices {
        let offset = i / max_array_size * max_array_size;
        match out.last_mut() {
            Some((o, v)) if *o == offset => v.push(i - offset),
            _ => out.push((offset, vec![i - offset])),
        }
    }
    out
}

fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The array job's script: `#SBATCH` lines, then the unit of `PBRL_UNIT_OFFSET +
/// SLURM_ARRAY_TASK_ID` run by `pbrl cell`.
fn script(study: &Study, out: &Path, opts: &SlurmOptions) -> String {
    let q = |p: &Path| shell_quote(&p.to_string_lossy());
    let mut s = String::new();
    let _ = writeln!(s, "#!/bin/bash");
    let _ = writeln!(
        s,
        "# pbrl sweep --slurm: the study {:?}, one array task per unit of work (a cell, or a seed",
        study.name
    );
    let _ = writeln!(
        s,
        "# group under §6.6), listed in units.tsv beside this file. Written by pbrl; submitted with"
    );
    let _ = writeln!(
        s,
        "# the array of the units not yet complete (`--array` on sbatch's command line)."
    );
    let _ = writeln!(s, "#SBATCH --job-name=pbrl-{}", study.name);
    let _ = writeln!(s, "#SBATCH --ntasks=1");
    let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
    let _ = writeln!(
        s,
        "#SBATCH --output={}/slurm/logs/%A_%a.out",
        out.to_string_lossy()
    );
    let _ = writeln!(s, "#SBATCH --requeue");
    if let Some(p) = &opts.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(t) = &opts.time {
        let _ = writeln!(s, "#SBATCH --time={t}");
    }
    let _ = writeln!(s, "set -euo pipefail");
    let _ = writeln!(s, "cd {}", q(out));
    let _ = writeln!(
        s,
        "unit=$(( ${{PBRL_UNIT_OFFSET:-0}} + SLURM_ARRAY_TASK_ID ))"
    );
    let _ = writeln!(
        s,
        "dirs=$(awk -F'\\t' -v u=\"$unit\" 'NR > 1 && $1 == u {{ print $3 }}' slurm/units.tsv)"
    );
    let _ = writeln!(
        s,
        "[ -n \"$dirs\" ] || {{ echo \"unit $unit is not in slurm/units.tsv\" >&2; exit 2; }}"
    );
    let _ = writeln!(s, "IFS=, read -ra cells <<< \"$dirs\"");
    let _ = writeln!(s, "echo \"unit $unit on $(hostname): ${{cells[*]}}\"");
    let backend = opts
        .backend
        .as_ref()
        .map(|b| format!(" --backend {}", shell_quote(b)))
        .unwrap_or_default();
    let _ = writeln!(
        s,
        "exec {} cell \"${{cells[@]}}\" --progress-lines{backend}",
        q(&opts.exe)
    );
    s
}

/// `sbatch --parsable ARGS…`; returns the job id.
fn sbatch(args: &[String]) -> Result<String> {
    let o = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .context("cannot run sbatch (is SLURM installed and on PATH?)")?;
    if !o.status.success() {
        bail!(
            "sbatch {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    // `--parsable` prints `jobid` or `jobid;cluster`.
    let out = String::from_utf8_lossy(&o.stdout);
    let id = out.trim().split(';').next().unwrap_or_default().to_string();
    anyhow::ensure!(!id.is_empty(), "sbatch printed no job id");
    Ok(id)
}

/// SLURM's `MaxArraySize` (`scontrol show config`), 1001 where it cannot be read.
fn max_array_size() -> usize {
    Command::new("scontrol")
        .args(["show", "config"])
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .find(|l| l.trim_start().starts_with("MaxArraySize"))
                .and_then(|l| l.split('=').nth(1))
                .and_then(|v| v.trim().parse().ok())
        })
        .unwrap_or(1001)
}

/// Prepares the units not complete and submits them as an array job (or only writes the files
/// with `dry_run`), then the dependent plot-and-report job.
pub fn submit(study: &Study, out: &Path, opts: &SlurmOptions) -> Result<Submission> {
    let out = std::path::absolute(out).context("cannot resolve --out")?;
    let slurm = out.join("slurm");
    std::fs::create_dir_all(slurm.join("logs"))
        .with_context(|| format!("cannot create {}", slurm.display()))?;
    cell_dir::write_atomic(
        &out.join("study.toml"),
        crate::config::to_toml(&study.file)?.as_bytes(),
    )?;
    let units = unit_dirs(study, &out);
    let units_path = slurm.join("units.tsv");
    write_units(&units_path, &units, &out)?;
    let mut indices = Vec::new();
    for (i, u) in units.iter().enumerate() {
        let mut pending = false;
        for (dir, spec) in u {
            if is_done(dir) {
                check_same(dir, spec, &opts.backend_info)?;
            } else {
                pending = true;
            }
        }
        if pending {
            indices.push(i);
        }
    }
    let script_path = slurm.join("sweep.sbatch");
    cell_dir::write_atomic(&script_path, script(study, &out, opts).as_bytes())?;
    let mut sub = Submission {
        indices: indices.clone(),
        array_jobs: Vec::new(),
        report_job: None,
        script: script_path.clone(),
        units: units_path,
    };
    if opts.dry_run || indices.is_empty() {
        return Ok(sub);
    }
    refuse_busy(&slurm, &units, &indices)?;
    // The cells to compute are cleared and given their config.toml now, before any task runs.
    for &i in &indices {
        for (dir, spec) in &units[i] {
            if !is_done(dir) {
                prepare_cell_dir(dir, spec)?;
            }
        }
    }
    let throttle = opts
        .max_parallel
        .map(|n| format!("%{n}"))
        .unwrap_or_default();
    for (offset, part) in split_arrays(&indices, max_array_size()) {
        let mut args = vec![
            format!("--array={}{throttle}", array_list(&part)),
            format!("--export=ALL,PBRL_UNIT_OFFSET={offset}"),
        ];
        args.extend(opts.sbatch_args.iter().cloned());
        args.push(script_path.to_string_lossy().to_string());
        sub.array_jobs.push(sbatch(&args)?);
    }
    sub.report_job = Some(submit_report(study, &out, opts, &sub.array_jobs)?);
    let mut log = std::fs::read_to_string(slurm.join("jobs.tsv"))
        .unwrap_or_else(|_| "array_jobs\treport_job\tindices\n".into());
    writeln!(
        log,
        "{}\t{}\t{}",
        sub.array_jobs.join(","),
        sub.report_job.as_deref().unwrap_or(""),
        array_list(&indices)
    )?;
    cell_dir::write_atomic(&slurm.join("jobs.tsv"), log.as_bytes())?;
    Ok(sub)
}

/// Refuses to submit while an earlier submission's array tasks are queued or running (they
/// would compute the same units), or while a live worker holds a cell of a unit to submit (a
/// local sweep, say: its cell is not cleared under it).
fn refuse_busy(slurm: &Path, units: &[Unit], indices: &[usize]) -> Result<()> {
    // An earlier submission whose tasks are still queued or running would compute the same
    // units: wait for it (or cancel it) first.
    if let Ok(jobs) = std::fs::read_to_string(slurm.join("jobs.tsv")) {
        for job in jobs
            .lines()
            .skip(1)
            .filter_map(|l| l.split('\t').next())
            .flat_map(|j| j.split(','))
            .filter(|j| !j.is_empty())
        {
            let queued = Command::new("squeue")
                .args(["-h", "-r", "-j", job, "-o", "%i"])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).lines().count())
                .unwrap_or(0);
            if queued > 0 {
                bail!(
                    "the earlier submission's array job {job} still has {queued} task(s) queued \
                     or running; wait for it to end (`squeue -j {job}`), or `scancel {job}`, \
                     before submitting again"
                );
            }
        }
    }
    // A unit a live worker still computes (a local sweep, say) is not cleared under it.
    for &i in indices {
        for (dir, _) in &units[i] {
            if let Some(h) = std::fs::read_to_string(dir.join(RUNNING))
                .ok()
                .and_then(|s| Holder::parse(&s))
                && h.alive()
            {
                bail!(
                    "{} is being computed by {} (pid {}{}); wait for the earlier submission to \
                     end, or cancel it, before submitting again",
                    dir.display(),
                    h.host,
                    h.pid,
                    h.job
                        .as_deref()
                        .map(|j| format!(", SLURM task {j}"))
                        .unwrap_or_default()
                );
            }
        }
    }
    Ok(())
}

/// Submits the plot-and-report job, run after every array job in `array_jobs` ends; its id.
fn submit_report(
    study: &Study,
    out: &Path,
    opts: &SlurmOptions,
    array_jobs: &[String],
) -> Result<String> {
    let q = |p: &Path| shell_quote(&p.to_string_lossy());
    let mut args = vec![
        format!("--dependency=afterany:{}", array_jobs.join(":")),
        format!("--job-name=pbrl-{}-report", study.name),
        "--ntasks=1".into(),
        "--cpus-per-task=1".into(),
        format!(
            "--output={}/slurm/logs/report_%j.out",
            out.to_string_lossy()
        ),
    ];
    if let Some(p) = &opts.partition {
        args.push(format!("--partition={p}"));
    }
    args.extend(opts.sbatch_args.iter().cloned());
    args.push(format!(
        "--wrap={exe} plot {dir} && {exe} report {dir}",
        exe = q(&opts.exe),
        dir = q(out)
    ));
    sbatch(&args)
}

/// A unit's state in `pbrl status`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UnitState {
    Done,
    /// A live worker holds one of its cells.
    Running {
        cell: PathBuf,
    },
    /// Started, not complete, no live worker: the last lines of its log where one is found.
    Failed {
        cell: PathBuf,
        log_tail: Vec<String>,
    },
    /// Not started.
    Missing,
}

/// Who holds a cell: `host pid [slurm job id]` in its [`RUNNING`] file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    pub host: String,
    pub pid: u32,
    pub job: Option<String>,
}

impl Holder {
    /// This process, on this host (and its SLURM array task, when it is one).
    pub fn this() -> Self {
        let job = match (
            std::env::var("SLURM_ARRAY_JOB_ID"),
            std::env::var("SLURM_ARRAY_TASK_ID"),
        ) {
            (Ok(j), Ok(t)) => Some(format!("{j}_{t}")),
            _ => std::env::var("SLURM_JOB_ID").ok(),
        };
        Holder {
            host: hostname(),
            pid: std::process::id(),
            job,
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        let mut it = s.split_whitespace();
        Some(Holder {
            host: it.next()?.to_string(),
            pid: it.next()?.parse().ok()?,
            job: it.next().map(str::to_string),
        })
    }

    pub fn line(&self) -> String {
        match &self.job {
            Some(j) => format!("{} {} {j}\n", self.host, self.pid),
            None => format!("{} {}\n", self.host, self.pid),
        }
    }

    /// Whether the holder still runs: its process on this host, or its SLURM job in the queue.
    pub fn alive(&self) -> bool {
        if let Some(job) = &self.job
            && let Ok(o) = Command::new("squeue").args(["-h", "-j", job]).output()
            && o.status.success()
        {
            return !String::from_utf8_lossy(&o.stdout).trim().is_empty();
        }
        self.host == hostname() && Path::new(&format!("/proc/{}", self.pid)).exists()
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "localhost".into())
}

/// The state of every unit of the sweep in `out` (from `OUT/slurm/units.tsv`, else
/// `OUT/units.tsv`), with its cell directories.
pub fn status(out: &Path) -> Result<Vec<(Vec<PathBuf>, UnitState)>> {
    let out = std::path::absolute(out).context("cannot resolve the directory")?;
    let table = [out.join("slurm/units.tsv"), out.join("units.tsv")]
        .into_iter()
        .find(|p| p.is_file());
    let units = match table {
        Some(t) => read_units(&t, &out)?,
        // A directory written before sweeps wrote their units: the cells on disk, each a unit
        // (none can be missing, as nothing lists them).
        None => {
            anyhow::ensure!(
                out.join("cells").is_dir(),
                "{} holds neither units.tsv nor cells/: not a results directory of `pbrl sweep`",
                out.display()
            );
            cells_on_disk(&out.join("cells"))?
                .into_iter()
                .map(|c| vec![c])
                .collect()
        }
    };
    let logs = out.join("slurm/logs");
    Ok(units
        .into_iter()
        .enumerate()
        .map(|(i, cells)| {
            let state = unit_state(&cells, &logs, i);
            (cells, state)
        })
        .collect())
}

/// The cell directories (those with a `config.toml`) under `cells`, sorted.
fn cells_on_disk(cells: &Path) -> Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let mut stack = vec![cells.to_path_buf()];
    while let Some(d) = stack.pop() {
        if d.join(cell_dir::CONFIG).is_file() {
            found.push(d);
            continue;
        }
        for e in std::fs::read_dir(&d).with_context(|| format!("cannot list {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    found.sort();
    Ok(found)
}

fn unit_state(cells: &[PathBuf], logs: &Path, index: usize) -> UnitState {
    if cells.iter().all(|c| is_done(c)) {
        // Complete, and its records readable: a cell with its marker but empty or short
        // records is reported, never counted as done.
        for c in cells {
            if let Err(e) = cell_dir::read_cell(c) {
                return UnitState::Failed {
                    cell: c.clone(),
                    log_tail: vec![format!("complete, but its records are unreadable: {e:#}")],
                };
            }
        }
        return UnitState::Done;
    }
    let first = cells
        .iter()
        .find(|c| !is_done(c))
        .expect("a cell not done")
        .clone();
    for c in cells {
        if let Some(h) = std::fs::read_to_string(c.join(RUNNING))
            .ok()
            .and_then(|s| Holder::parse(&s))
            && h.alive()
        {
            return UnitState::Running { cell: c.clone() };
        }
    }
    let started = cells
        .iter()
        .any(|c| c.join(RUNNING).exists() || c.join("ppo.csv").exists() || is_done(c));
    if !started {
        return UnitState::Missing;
    }
    UnitState::Failed {
        cell: first,
        log_tail: last_log(logs, index),
    }
}

/// The last lines of the newest SLURM log of array index `index` (`JOB_INDEX.out`).
fn last_log(logs: &Path, index: usize) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(logs) else {
        return Vec::new();
    };
    let suffix = format!("_{index}.out");
    let newest = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(&suffix))
        .max_by_key(|e| e.metadata().and_then(|m| m.modified()).ok());
    let Some(e) = newest else {
        return Vec::new();
    };
    let text = std::fs::read_to_string(e.path()).unwrap_or_default();
    let lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[lines.len().saturating_sub(5)..].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_lists_are_runs() {
        assert_eq!(array_list(&[0, 1, 2, 3, 7, 12, 13, 14, 15]), "0-3,7,12-15");
        assert_eq!(array_list(&[5]), "5");
        assert_eq!(array_list(&[]), "");
    }

    #[test]
    fn arrays_split_below_the_maximum_index() {
        assert_eq!(
            split_arrays(&[0, 5, 9, 10, 11, 25], 10),
            vec![(0, vec![0, 5, 9]), (10, vec![0, 1]), (20, vec![5])]
        );
        assert_eq!(split_arrays(&[3, 4], 1001), vec![(0, vec![3, 4])]);
    }

    #[test]
    fn holders_round_trip() {
        let h = Holder {
            host: "node7".into(),
            pid: 42,
            job: Some("123_4".into()),
        };
        assert_eq!(Holder::parse(&h.line()), Some(h));
        assert_eq!(
            Holder::parse("vm 9\n"),
            Some(Holder {
                host: "vm".into(),
                pid: 9,
                job: None
            })
        );
        assert_eq!(Holder::parse("garbage"), None);
    }
}
