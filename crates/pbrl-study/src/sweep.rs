//! `pbrl sweep`: every cell of a study in single-threaded worker processes (`pbrl cell DIR…`),
//! `--jobs` at a time, with an overall progress bar and a line per running worker. A worker
//! runs one unit of work ([`Study::units`], longest first): one cell, or under quirk §6.6 a
//! seed group, the cells of a (task, seed) in the study's ε order, each continuing the
//! training environment the previous one left (saved in its `carry.json`).
//!
//! Resuming is by the results directories alone: a cell with its `DONE` marker is never
//! recomputed, one without it is cleared and recomputed (a seed group resumes at its first
//! unfinished cell). A completed cell computed on another backend, device or thread count
//! than this sweep's is an error: a results directory holds one backend's numbers. Ctrl-C
//! (SIGINT) stops the workers and returns; the cells they were computing are lost, nothing
//! else. A worker exits by itself when its parent dies (its stdin closes), so no orphan keeps
//! writing into a directory that a re-run is about to clear.

use crate::cell_dir::{self, is_done, prepare_cell_dir};
use crate::config::{CellSpec, Study, to_toml};
use crate::units::{Unit, check_same, unit_dirs, write_units};
use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use pbrl_nn::BackendInfo;
use std::io::{BufRead, BufReader, IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// Set by the SIGINT handler.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler (once per process).
pub fn install_interrupt_handler() -> Result<()> {
    ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst))
        .context("cannot install the Ctrl-C handler")
}

pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub jobs: usize,
    /// The `pbrl` executable that runs one cell.
    pub exe: PathBuf,
    /// `--backend` passed to every worker.
    pub backend: Option<String>,
    /// What the workers run on: completed cells must have been computed on the same.
    pub backend_info: BackendInfo,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepSummary {
    pub total: usize,
    /// Complete before this sweep started.
    pub skipped: usize,
    /// Computed by this sweep.
    pub computed: usize,
    pub interrupted: bool,
    /// The units of work that failed, a line each (the cell, its exit status and the last
    /// lines of its log); the sweep went on with the others.
    pub failures: Vec<String>,
}

impl SweepSummary {
    /// An error listing the failed units, if any.
    pub fn check_failures(&self) -> Result<()> {
        if !self.failures.is_empty() {
            bail!(
                "{} unit(s) of work failed (re-run to retry them):\n  {}",
                self.failures.len(),
                self.failures.join("\n  ")
            );
        }
        Ok(())
    }
}

/// A cell as the progress lines name it: `ENV[ METHOD] ε=E seed N`, or `ENV CONTROL seed N`.
fn label(spec: &CellSpec) -> String {
    let method = spec
        .method
        .name
        .as_deref()
        .map_or(String::new(), |m| format!(" {m}"));
    if spec.reward.is_learned() {
        format!(
            "{}{method} ε={} seed {}",
            spec.task.env_id, spec.epsilon, spec.seed
        )
    } else {
        format!(
            "{} {} seed {}",
            spec.task.env_id,
            spec.reward.name(),
            spec.seed
        )
    }
}

/// A worker and the cells of its unit, in order.
struct Running {
    child: Child,
    cells: Vec<(PathBuf, String)>,
    /// The first of `cells` not yet seen complete.
    next: usize,
    bar: ProgressBar,
    stderr: std::thread::JoinHandle<String>,
}

impl Running {
    /// Why the worker, exited with `status`, left cells incomplete (the first one, the later
    /// ones of its seed group, its last lines of stderr), if it did and the sweep was not
    /// interrupted. Clears its bar.
    fn failure(self, status: std::process::ExitStatus) -> Option<String> {
        let err = self.stderr.join().unwrap_or_default();
        self.bar.finish_and_clear();
        if self.next >= self.cells.len() || interrupted() {
            return None;
        }
        let tail: Vec<&str> = err.lines().rev().take(5).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        let rest = self.cells.len() - self.next;
        let label = &self.cells[self.next].1;
        let also = if rest > 1 {
            format!(" (and the {} later cell(s) of its seed group)", rest - 1)
        } else {
            String::new()
        };
        Some(format!("{label}{also} ({status}): {}", tail.join(" | ")))
    }

    /// Counts the cells completed since the last call on the overall bar (and as lines when
    /// stderr is not a terminal); returns how many.
    fn count_done(&mut self, overall: &ProgressBar, tty: bool, total: usize) -> usize {
        let first = self.next;
        let n = self.newly_done();
        for (_, label) in &self.cells[first..first + n] {
            overall.inc(1);
            if !tty {
                eprintln!("  done: {label} ({}/{total})", overall.position());
            }
        }
        n
    }

    /// Advances past the cells completed since the last call; returns how many.
    fn newly_done(&mut self) -> usize {
        let before = self.next;
        while self.next < self.cells.len() && is_done(&self.cells[self.next].0) {
            self.next += 1;
        }
        if let Some((_, label)) = self.cells.get(self.next) {
            self.bar.set_prefix(label.clone());
        }
        self.next - before
    }
}

/// The file in a results directory that lists its sweeps: `commit  wall_secs  cells computed
/// interrupted`, a line each.
pub use pbrl_results::SWEEPS;

/// Appends this sweep's line to `out/sweeps.tsv`.
pub fn record_sweep(out: &Path, wall_secs: f64, summary: &SweepSummary) -> Result<()> {
    let path = out.join(SWEEPS);
    let mut text = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| "commit\twall_secs\tcomputed\tinterrupted\n".into());
    text.push_str(&format!(
        "{}\t{wall_secs:.1}\t{}\t{}\n",
        env!("PBRL_COMMIT"),
        summary.computed,
        summary.interrupted
    ));
    cell_dir::write_atomic(&path, text.as_bytes())
}

/// Runs (or resumes) `study` into `out`.
pub fn sweep(study: &Study, out: &Path, opts: &SweepOptions) -> Result<SweepSummary> {
    anyhow::ensure!(opts.jobs >= 1, "--jobs must be at least 1");
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    cell_dir::write_atomic(&out.join("study.toml"), to_toml(&study.file)?.as_bytes())?;
    // The units, as `pbrl status` reads them (the same table a SLURM submission writes).
    write_units(&out.join("units.tsv"), &unit_dirs(study, out), out)?;
    let (mut pending, skipped) = pending_units(study, out, &opts.backend_info)?;
    let total = study.cells.len();
    let tty = std::io::stderr().is_terminal();
    let mp = MultiProgress::with_draw_target(if tty {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let overall = mp.add(overall_bar(study, total, skipped));
    if !tty {
        eprintln!(
            "pbrl sweep {}: {total} cells, {skipped} already complete, {} to run in {} units of \
             work with {} jobs",
            study.name,
            total - skipped,
            pending.len(),
            opts.jobs
        );
    }
    pending.reverse(); // pop() takes them longest first
    let (tx, rx) = mpsc::channel::<(usize, String)>();
    let mut running: Vec<Option<Running>> = (0..opts.jobs).map(|_| None).collect();
    let mut computed = 0;
    let mut failures: Vec<String> = Vec::new();
    loop {
        if interrupted() {
            for r in running.iter_mut().flatten() {
                let _ = r.child.kill();
                let _ = r.child.wait();
                r.bar.finish_and_clear();
            }
            overall.abandon();
            break;
        }
        for (slot, entry) in running.iter_mut().enumerate() {
            if entry.is_some() {
                continue;
            }
            let Some(unit) = pending.pop() else {
                break;
            };
            let bar = mp.insert_before(&overall, ProgressBar::new_spinner());
            *entry = Some(start_unit(opts, slot, unit, tx.clone(), bar)?);
        }
        if running.iter().all(Option::is_none) {
            break;
        }
        while let Ok((slot, line)) = rx.recv_timeout(Duration::from_millis(100)) {
            if let Some(r) = &running[slot] {
                r.bar.set_message(line);
            }
            if interrupted() {
                break;
            }
        }
        for entry in running.iter_mut() {
            let Some(r) = entry else { continue };
            computed += r.count_done(&overall, tty, total);
            let Some(status) = r.child.try_wait()? else {
                continue;
            };
            let mut r = entry.take().expect("checked");
            computed += r.count_done(&overall, tty, total);
            if let Some(msg) = r.failure(status) {
                mp.println(format!("  failed: {msg}")).ok();
                if !tty {
                    eprintln!("  failed: {msg}");
                }
                failures.push(msg);
            }
        }
    }
    if !interrupted() {
        overall.finish();
    }
    Ok(SweepSummary {
        total,
        skipped,
        computed,
        interrupted: interrupted(),
        failures,
    })
}

/// The units with cells still to compute (each unit's cells not yet complete, in order), and
/// how many cells are complete already (each checked to be the one the study asks for).
fn pending_units<'a>(
    study: &'a Study,
    out: &Path,
    backend: &BackendInfo,
) -> Result<(Vec<Unit<'a>>, usize)> {
    let cells_root = out.join("cells");
    let mut pending = Vec::new();
    let mut skipped = 0;
    for unit in study.units() {
        let mut todo = Vec::new();
        for i in unit {
            let spec = &study.cells[i];
            let dir = cells_root.join(spec.rel_dir());
            if is_done(&dir) {
                check_same(&dir, spec, backend)?;
                skipped += 1;
            } else {
                todo.push((dir, spec));
            }
        }
        if !todo.is_empty() {
            pending.push(todo);
        }
    }
    Ok((pending, skipped))
}

/// The sweep's overall bar: cells done of `total`, `skipped` of them before it started.
fn overall_bar(study: &Study, total: usize, skipped: usize) -> ProgressBar {
    let overall = ProgressBar::new(total as u64);
    overall.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} cells, {elapsed} elapsed, ETA {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    overall.set_prefix(study.name.clone());
    overall.set_position(skipped as u64);
    overall.reset_eta();
    overall
}

/// Starts the worker of `unit` in `slot` (its cell directories prepared): its progress lines
/// go to `tx`, its state to `bar`.
fn start_unit(
    opts: &SweepOptions,
    slot: usize,
    unit: Unit,
    tx: mpsc::Sender<(usize, String)>,
    bar: ProgressBar,
) -> Result<Running> {
    for (dir, spec) in &unit {
        prepare_cell_dir(dir, spec)?;
    }
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("cell")
        .args(unit.iter().map(|(dir, _)| dir))
        .args(["--progress-lines", "--exit-with-parent"]);
    if let Some(b) = &opts.backend {
        cmd.args(["--backend", b]);
    }
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start {}", opts.exe.display()))?;
    let stdout = child.stdout.take().expect("piped");
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send((slot, line)).is_err() {
                break;
            }
        }
    });
    let mut stderr = child.stderr.take().expect("piped");
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    bar.set_style(ProgressStyle::with_template("  {spinner} {prefix}: {msg}").expect("valid"));
    bar.set_prefix(label(unit[0].1));
    bar.enable_steady_tick(Duration::from_millis(250));
    Ok(Running {
        child,
        cells: unit.into_iter().map(|(d, s)| (d, label(s))).collect(),
        next: 0,
        bar,
        stderr,
    })
}
