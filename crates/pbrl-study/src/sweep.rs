//! `pbrl sweep`: every cell of a study, each in its own single-threaded worker process
//! (`pbrl cell DIR`), `--jobs` at a time, with an overall progress bar and a line per running
//! cell.
//!
//! Resuming is by the results directories alone: a cell with its `DONE` marker is never
//! recomputed, one without it is cleared and recomputed. Ctrl-C (SIGINT) stops the workers and
//! returns; the cells they were computing are lost, nothing else. A worker exits by itself when
//! its parent dies (its stdin closes), so no orphan keeps writing into a directory that a
//! re-run is about to clear.

use crate::config::{CellSpec, Study, load_cell, to_toml};
use crate::results::{self, CONFIG, is_done, prepare_cell_dir};
use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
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
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SweepSummary {
    pub total: usize,
    /// Complete before this sweep started.
    pub skipped: usize,
    /// Computed by this sweep.
    pub computed: usize,
    pub interrupted: bool,
}

fn label(spec: &CellSpec) -> String {
    format!("{} ε={} seed {}", spec.task.env_id, spec.epsilon, spec.seed)
}

/// Checks that a completed cell was computed from the same configuration.
fn check_same(dir: &Path, spec: &CellSpec) -> Result<()> {
    let on_disk = load_cell(&dir.join(CONFIG))?;
    if &on_disk != spec {
        bail!(
            "{} was computed with a different configuration than this study asks for; \
             use another --out directory (or delete that cell to recompute it)",
            dir.display()
        );
    }
    Ok(())
}

struct Running {
    child: Child,
    dir: PathBuf,
    label: String,
    bar: ProgressBar,
    stderr: std::thread::JoinHandle<String>,
}

/// Runs (or resumes) `study` into `out`.
pub fn sweep(study: &Study, out: &Path, opts: &SweepOptions) -> Result<SweepSummary> {
    anyhow::ensure!(opts.jobs >= 1, "--jobs must be at least 1");
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    results::write_atomic(&out.join("study.toml"), to_toml(&study.file)?.as_bytes())?;
    let cells_root = out.join("cells");
    let mut pending = Vec::new();
    let mut skipped = 0;
    for spec in &study.cells {
        let dir = cells_root.join(spec.rel_dir());
        if is_done(&dir) {
            check_same(&dir, spec)?;
            skipped += 1;
        } else {
            pending.push((dir, spec.clone()));
        }
    }
    let total = study.cells.len();
    let tty = std::io::stderr().is_terminal();
    let mp = MultiProgress::with_draw_target(if tty {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    });
    let overall = mp.add(ProgressBar::new(total as u64));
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
    if !tty {
        eprintln!(
            "pbrl sweep {}: {total} cells, {skipped} already complete, {} to run with {} jobs",
            study.name,
            pending.len(),
            opts.jobs
        );
    }
    pending.reverse(); // pop() takes them in grid order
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
            let Some((dir, spec)) = pending.pop() else {
                break;
            };
            prepare_cell_dir(&dir, &spec)?;
            let mut cmd = Command::new(&opts.exe);
            cmd.arg("cell")
                .arg(&dir)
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
            let tx = tx.clone();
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
            let bar = mp.insert_before(&overall, ProgressBar::new_spinner());
            bar.set_style(
                ProgressStyle::with_template("  {spinner} {prefix}: {msg}").expect("valid"),
            );
            bar.set_prefix(label(&spec));
            bar.enable_steady_tick(Duration::from_millis(250));
            *entry = Some(Running {
                child,
                dir,
                label: label(&spec),
                bar,
                stderr,
            });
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
            let Some(status) = r.child.try_wait()? else {
                continue;
            };
            let r = entry.take().expect("checked");
            let err = r.stderr.join().unwrap_or_default();
            r.bar.finish_and_clear();
            if status.success() && is_done(&r.dir) {
                computed += 1;
                overall.inc(1);
                if !tty {
                    eprintln!("  done: {} ({}/{total})", r.label, overall.position());
                }
            } else if !interrupted() {
                let tail: Vec<&str> = err.lines().rev().take(5).collect();
                let tail: Vec<&str> = tail.into_iter().rev().collect();
                let msg = format!("{} ({}): {}", r.label, status, tail.join(" | "));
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
    if !failures.is_empty() {
        bail!(
            "{} of {total} cells failed (re-run to retry them):\n  {}",
            failures.len(),
            failures.join("\n  ")
        );
    }
    Ok(SweepSummary {
        total,
        skipped,
        computed,
        interrupted: interrupted(),
    })
}
