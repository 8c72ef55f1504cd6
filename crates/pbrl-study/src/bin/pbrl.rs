//! The `pbrl` command: parses arguments, calls the library, reports errors on one line.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use pbrl_report::{figures, report};
use pbrl_study::config::{self, CellSpec, Protocol};
use pbrl_study::env_cmd::{self, Start};
use pbrl_study::{cell_dir, slurm, sweep};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// mimalloc: glibc's malloc trimmed and re-faulted the small tensors of every gradient step
/// (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser, Debug)]
#[command(
    name = "pbrl",
    version,
    about = "Preference-based RL under corrupted preferences"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inspect and run the registered environments.
    #[command(subcommand)]
    Env(EnvCommand),
    /// Run one cell (task, seed, ε) into a results directory.
    Run(RunArgs),
    /// Run every cell of a study file, resuming whatever is complete.
    Sweep(SweepArgs),
    /// Draw the figures of a results directory (PNG and SVG).
    Plot(OutArgs),
    /// Write the results table of a results directory (Markdown and CSV).
    Report(OutArgs),
    /// Say of every unit of work of a sweep (local or SLURM) whether it is done, running,
    /// failed (with the last lines of its log) or missing.
    Status(OutArgs),
    /// Gzip the per-iteration CSVs (ppo.csv, sac.csv, timing.csv) of every complete cell of a
    /// results directory, for publishing; plot and report read them as they are.
    Compress(OutArgs),
    /// Write TensorBoard event files for every complete cell of a results directory, from its
    /// CSVs (gzipped ones included): `CELL/tb/<agent>/events.out.tfevents.*`, CleanRL's tags,
    /// so that `tensorboard --logdir DIR` shows the study's learning curves.
    Tensorboard(OutArgs),
    /// Draw the final returns of several results directories side by side (e.g. the paper's
    /// and the clean protocol's), a panel per task and a bar per directory.
    Compare(CompareArgs),
    /// A label-budget curve from several results directories, each a study at one total of
    /// labels (`configs/studies/label-budget/`): the ε = 0 agents' final return against the
    /// budget beside the controls and the baseline (`label-budget.md`, `.png`, `.svg`).
    LabelBudget(LabelBudgetArgs),
    /// Which reward-learning methods keep their clean-label return under each kind of label
    /// error: `LABEL=DIR` results roots with a methods axis, the flips grid first (its ε = 0
    /// cells are the reference), then one per B-Pref teacher (`robustness.md` in --out).
    Robustness(RobustnessArgs),
    /// Label pairs of segments in a browser (a human teacher): serves a local page that draws
    /// each pair's two segments side by side, looping, and appends each choice to the labels
    /// file, fsynced, so that a kill loses at most the label being given; a restart asks only
    /// what the annotator has not answered.
    Label(LabelArgs),
    /// Write a pairs file for a labelling campaign: pairs of uniformly random segments of a
    /// task, with the states their drawings need, their true returns and the true-reward
    /// teacher's label.
    Pairs(PairsArgs),
    /// Each annotator of a labels file held against the true-reward teacher: the measured flip
    /// rate (the human's ε) and "equally good" rate with exact intervals, and the agreement
    /// between annotators (a Markdown table on stdout).
    LabelSummary(LabelSummaryArgs),
    /// Measure what a study's reward model pays per step before the agent learns: at
    /// initialisation and after the first preference round, on that round's transitions, per
    /// seed of a task's cells at one ε (a Markdown table on stdout; nothing is written).
    ProbeReward(ProbeArgs),
    /// Whether a task's segment pairs can test preferences, before any study: for pairs of a
    /// random policy and of PPO trained at published settings, the share of tied pairs,
    /// quantiles of |ΔR|, the share decided only by an episode ending inside a segment, and
    /// whether the reward is a constant per step (a Markdown table on stdout).
    ProbeTask(ProbeTaskArgs),
    /// Draw a learning benchmark's curves from its files: PPO's training episodes
    /// (`cargo xtask bench ppo` writes them to target/bench/ppo) or SAC's evaluations
    /// (`cargo xtask bench sac`, target/bench/sac).
    PlotLearning(OutArgs),
    /// Print the paper's configuration of a task as TOML (what configs/tasks/ holds).
    PaperConfig {
        /// Gymnasium id, e.g. CartPole-v1.
        env: String,
    },
    /// Run the cells whose config.toml are in DIR…, in order (the worker of `pbrl sweep`).
    #[command(hide = true)]
    Cell(CellArgs),
}

#[derive(Args, Debug)]
struct RunArgs {
    /// A task file, e.g. configs/tasks/cartpole.toml.
    #[arg(long)]
    task: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Label-flip probability ε.
    #[arg(long, default_value_t = 0.0)]
    epsilon: f64,
    #[arg(long, value_enum, default_value = "paper")]
    protocol: ProtocolArg,
    /// Also train the task-reward baseline (the study does in every ε = 0 cell).
    #[arg(long)]
    baseline: bool,
    /// Results root; the cell goes to OUT/cells/ENV_ID/eps-ε/seed-N.
    #[arg(long, default_value = "results/run")]
    out: PathBuf,
    /// Burn backend (default: the first compiled in).
    #[arg(long)]
    backend: Option<String>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum ProtocolArg {
    Paper,
    Clean,
    /// The learning protocol with its default `[learning]` table (docs/protocol.md §8).
    Learning,
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// A study file, e.g. configs/studies/paper.toml.
    study: PathBuf,
    /// Results root (default: results/STUDY-NAME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker processes, each single-threaded (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    #[arg(long)]
    backend: Option<String>,
    /// Also draw the figures and write the table when the sweep completes.
    #[arg(long)]
    plot: bool,
    /// Submit the study to SLURM as a job array (one task per unit of work) and a dependent
    /// job that draws the figures and writes the table, instead of running it here.
    #[arg(long)]
    slurm: bool,
    /// SLURM partition (with --slurm).
    #[arg(long, requires = "slurm")]
    partition: Option<String>,
    /// Time limit per array task, e.g. 02:00:00 (with --slurm).
    #[arg(long, requires = "slurm")]
    time: Option<String>,
    /// At most N array tasks at once (with --slurm).
    #[arg(long, requires = "slurm")]
    max_parallel: Option<usize>,
    /// An argument for every sbatch call, e.g. --sbatch-arg=--account=lab (repeatable; with
    /// --slurm).
    #[arg(long, requires = "slurm", allow_hyphen_values = true)]
    sbatch_arg: Vec<String>,
    /// Write OUT/slurm/units.tsv and sweep.sbatch, submit nothing (with --slurm).
    #[arg(long, requires = "slurm")]
    dry_run: bool,
}

#[derive(Args, Debug)]
struct OutArgs {
    /// A results root written by `pbrl sweep`.
    dir: PathBuf,
}

#[derive(Args, Debug)]
struct CompareArgs {
    /// `LABEL=DIR`: a results root written by `pbrl sweep`, and its name in the legend.
    #[arg(required = true, value_parser = label_dir)]
    studies: Vec<(String, PathBuf)>,
    /// Where the figure goes.
    #[arg(long)]
    out: PathBuf,
    /// The figure's file name, without extension.
    #[arg(long, default_value = "compare")]
    name: String,
}

#[derive(Args, Debug)]
struct LabelArgs {
    /// A study cell's directory whose teacher is human: its rounds' pairs, as they appear,
    /// and its labels file (instead of --pairs and --labels).
    dir: Option<PathBuf>,
    /// The pairs file (`pbrl pairs` writes one).
    #[arg(long, conflicts_with = "dir", requires = "labels")]
    pairs: Option<PathBuf>,
    /// The labels file (JSON lines), created or continued.
    #[arg(long, conflicts_with = "dir")]
    labels: Option<PathBuf>,
    /// Who is labelling (recorded with every label).
    #[arg(long)]
    annotator: String,
    /// The address to listen on (default: this machine only).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// The port (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8000)]
    port: u16,
}

#[derive(Args, Debug)]
struct LabelSummaryArgs {
    /// A labels file written by `pbrl label`.
    labels: PathBuf,
}

#[derive(Args, Debug)]
struct PairsArgs {
    /// A registered task that pbrl can draw, e.g. CartPole-v1.
    #[arg(long)]
    task: String,
    /// How many pairs.
    #[arg(long, default_value_t = 20)]
    count: usize,
    /// Steps per segment at most.
    #[arg(long, default_value_t = 50)]
    len: usize,
    /// Seeds the pairs' reset seeds and actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The pairs file to write.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct RobustnessArgs {
    /// `LABEL=DIR`: a results root written by `pbrl sweep`, and its name in the tables.
    #[arg(required = true, value_parser = label_dir)]
    studies: Vec<(String, PathBuf)>,
    /// Where the table goes.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args, Debug)]
struct LabelBudgetArgs {
    /// Results roots written by `pbrl sweep`, one per label budget.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Where the table and the figure go.
    #[arg(long)]
    out: PathBuf,
}

fn label_dir(s: &str) -> std::result::Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((label, dir)) if !label.is_empty() && !dir.is_empty() => {
            Ok((label.to_string(), PathBuf::from(dir)))
        }
        _ => Err(format!(
            "{s:?}: expected LABEL=DIR, e.g. paper=docs/results/paper"
        )),
    }
}

#[derive(Args, Debug)]
struct ProbeArgs {
    /// A study file, e.g. configs/studies/paper.toml.
    study: PathBuf,
    /// Gymnasium id of one of its tasks.
    #[arg(long)]
    task: String,
    /// The cells' label-flip probability ε (one of the study's).
    #[arg(long, default_value_t = 0.0)]
    epsilon: f64,
    /// Only these seeds (default: every seed of the study).
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
    #[arg(long)]
    backend: Option<String>,
}

#[derive(Args, Debug)]
struct ProbeTaskArgs {
    /// A Gymnasium id (e.g. LunarLander-v3), a task file (its env_id and segment_len), or
    /// `all` for every registered id.
    task: String,
    /// Pairs per policy.
    #[arg(long, default_value_t = 500)]
    pairs: usize,
    /// Segment length (default: the task file's, else the paper's 50).
    #[arg(long)]
    segment_len: Option<usize>,
    /// Seeds the resets, the random policy and the training.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only the random policy's pairs (no training).
    #[arg(long)]
    no_train: bool,
    /// Train for this many steps instead of the published budget.
    #[arg(long)]
    train_steps: Option<usize>,
    #[arg(long)]
    backend: Option<String>,
}

#[derive(Args, Debug)]
struct CellArgs {
    /// One cell, or the unfinished cells of a seed group in order (quirk §6.6).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Report progress as plain lines on stdout (for `pbrl sweep`) instead of a spinner.
    #[arg(long)]
    progress_lines: bool,
    /// Exit when stdin closes (`pbrl sweep` keeps it open; it closes when the sweep dies).
    #[arg(long)]
    exit_with_parent: bool,
    #[arg(long)]
    backend: Option<String>,
}

#[derive(Subcommand, Debug)]
enum EnvCommand {
    /// List the registered Gymnasium ids with their spaces and time limits.
    List,
    /// Replay an action file and print one JSON object per line.
    Rollout(RolloutArgs),
}

#[derive(Args, Debug)]
struct RolloutArgs {
    /// Gymnasium id, e.g. CartPole-v1.
    #[arg(long)]
    env: String,
    /// Start from `reset(seed)`.
    #[arg(long, conflicts_with = "state", required_unless_present = "state")]
    seed: Option<u64>,
    /// Start from this full internal state (comma-separated; `pbrl env list` shows the layout).
    #[arg(long, allow_hyphen_values = true)]
    state: Option<String>,
    /// One action per line: an integer (discrete) or comma-separated floats (continuous).
    #[arg(long)]
    actions: PathBuf,
    /// Do not apply the registered time limit.
    #[arg(long)]
    no_time_limit: bool,
}

fn run(cli: Cli) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match cli.command {
        Command::Env(EnvCommand::List) => env_cmd::list(&mut out)?,
        Command::Env(EnvCommand::Rollout(a)) => {
            let start = match (a.seed, a.state) {
                (Some(seed), _) => Start::Seed(seed),
                (None, Some(s)) => Start::State(env_cmd::parse_state(&s)?),
                (None, None) => unreachable!("clap requires --seed or --state"),
            };
            env_cmd::rollout(&a.env, &start, &a.actions, !a.no_time_limit, &mut out)?;
        }
        Command::Run(a) => run_one(a)?,
        Command::PaperConfig { env } => {
            let task = pbrl_study::task::TaskConfig::paper(&env).ok_or_else(|| {
                anyhow::anyhow!(
                    "no paper configuration for {env:?}; the paper's tasks are {}",
                    pbrl_report::report::TASK_ORDER.join(", ")
                )
            })?;
            write!(out, "{}", config::to_toml(&task)?)?;
        }
        Command::Cell(a) => cell(a)?,
        Command::Sweep(a) => run_sweep(a)?,
        Command::Plot(a) => {
            for f in figures::plot_all(&a.dir)? {
                writeln!(out, "{}", f.display())?;
            }
        }
        Command::ProbeReward(a) => {
            let study = config::load_study(&a.study)?;
            let (device, _) = device(a.backend.as_deref())?;
            let table = pbrl_study::probe::probe_table(
                &study,
                &a.task,
                a.epsilon,
                &a.seeds,
                &device,
                &mut |m| eprintln!("pbrl probe-reward: {m}"),
            )?;
            write!(out, "{table}")?;
        }
        Command::ProbeTask(a) => {
            let (device, _) = device(a.backend.as_deref())?;
            let tasks: Vec<(String, usize)> = if a.task == "all" {
                pbrl_envs::registry::specs()
                    .iter()
                    .map(|s| (s.id.to_string(), a.segment_len.unwrap_or(50)))
                    .collect()
            } else if a.task.ends_with(".toml") {
                let t = config::load_task(Path::new(&a.task))?;
                let len = a.segment_len.unwrap_or(t.segment_len);
                vec![(t.env_id, len)]
            } else {
                pbrl_envs::registry::spec(&a.task)?;
                vec![(a.task.clone(), a.segment_len.unwrap_or(50))]
            };
            let train = (!a.no_train).then_some(a.train_steps);
            let mut probes = Vec::new();
            for (id, len) in &tasks {
                probes.push(pbrl_study::probe_task::probe_task(
                    id,
                    *len,
                    a.pairs,
                    a.seed,
                    train,
                    &device,
                    &mut |m| eprintln!("pbrl probe-task: {m}"),
                )?);
            }
            write!(out, "{}", pbrl_study::probe_task::probe_table(&probes))?;
        }
        Command::PlotLearning(a) => {
            for f in figures::plot_learning_curves(&a.dir)? {
                writeln!(out, "{}", f.display())?;
            }
        }
        Command::Compare(a) => {
            for f in figures::plot_comparison(&a.studies, &a.out, &a.name)? {
                writeln!(out, "{}", f.display())?;
            }
            let table = report::write_comparison(&a.studies, &a.out, &a.name)?;
            writeln!(out, "{}", table.display())?;
        }
        Command::Label(a) => {
            anyhow::ensure!(!a.annotator.trim().is_empty(), "--annotator: give a name");
            let campaign = match (&a.dir, &a.pairs, &a.labels) {
                (Some(dir), _, _) => {
                    anyhow::ensure!(
                        dir.join("config.toml").is_file(),
                        "{} is not a cell's directory (no config.toml)",
                        dir.display()
                    );
                    pbrl_label::server::Campaign {
                        pairs: pbrl_label::server::cell_pairs(dir)?,
                        store: pbrl_label::store::LabelStore::open(
                            &dir.join(pbrl_study::human::LABELS),
                        )?,
                        annotator: a.annotator.clone(),
                        dir: Some(dir.clone()),
                    }
                }
                (None, Some(pairs), Some(labels)) => pbrl_label::server::Campaign {
                    pairs: pbrl_label::pairs::read_pairs(pairs)?,
                    store: pbrl_label::store::LabelStore::open(labels)?,
                    annotator: a.annotator.clone(),
                    dir: None,
                },
                _ => anyhow::bail!(
                    "pbrl label: give a cell's directory, or --pairs FILE and --labels FILE"
                ),
            };
            pbrl_label::server::serve_blocking(&a.host, a.port, campaign)?;
        }
        Command::LabelSummary(a) => {
            anyhow::ensure!(
                a.labels.is_file(),
                "{} is not a labels file",
                a.labels.display()
            );
            let store = pbrl_label::store::LabelStore::open(&a.labels)?;
            write!(
                out,
                "{}",
                pbrl_report::labels::summary_markdown(store.labels())
            )?;
        }
        Command::Pairs(a) => {
            anyhow::ensure!(
                a.count >= 1 && a.len >= 1,
                "--count and --len must be at least 1"
            );
            let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(a.seed);
            let pairs = pbrl_label::pairs::random_pairs(&a.task, a.count, a.len, &mut rng, "p")?;
            pbrl_label::pairs::write_pairs(&a.out, &pairs)?;
            writeln!(
                out,
                "{}: {} pairs of {}",
                a.out.display(),
                pairs.len(),
                a.task
            )?;
        }
        Command::Robustness(a) => {
            let table = pbrl_report::robustness::write_robustness(&a.studies, &a.out)?;
            writeln!(out, "{}", table.display())?;
        }
        Command::LabelBudget(a) => {
            let points = report::read_budget_points(&a.dirs)?;
            for f in figures::plot_label_budget(&points, &a.out)? {
                writeln!(out, "{}", f.display())?;
            }
            let table = report::write_label_budget(&points, &a.out)?;
            writeln!(out, "{}", table.display())?;
        }
        Command::Status(a) => status(&a.dir, &mut out)?,
        Command::Compress(a) => {
            let (mut cells, mut files) = (0, 0);
            for r in cell_dir::read_study(&a.dir)? {
                files += pbrl_results::compress_cell(&r.dir)?;
                cells += 1;
            }
            writeln!(out, "{files} files gzipped in {cells} complete cells")?;
        }
        Command::Tensorboard(a) => {
            let (mut cells, mut files) = (0, 0);
            for r in cell_dir::read_study(&a.dir)? {
                // Stamped with the cell's completion time: the same files on every run.
                let done = std::fs::metadata(r.dir.join(pbrl_results::MARKER))
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                    .map_or(0.0, |d| d.as_secs_f64());
                files += pbrl_results::tensorboard::write_cell_events(&r.dir, done)?.len();
                cells += 1;
            }
            writeln!(
                out,
                "{files} event files in {cells} complete cells; view with `tensorboard --logdir {}`",
                a.dir.display()
            )?;
        }
        Command::Report(a) => {
            for f in report::write_report(&a.dir)? {
                writeln!(out, "{}", f.display())?;
            }
        }
    }
    out.flush()?;
    Ok(())
}

fn device(backend: Option<&str>) -> Result<(burn::tensor::Device, pbrl_nn::BackendInfo)> {
    let (device, info) = pbrl_nn::select_device(backend)?;
    eprintln!(
        "pbrl: backend {} on {} ({} thread{})",
        info.backend,
        info.device,
        info.threads,
        if info.threads == 1 { "" } else { "s" }
    );
    Ok((device, info))
}

fn spinner(prefix: String) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {prefix} [{elapsed}] {msg}")
            .expect("valid template"),
    );
    bar.set_prefix(prefix);
    bar.enable_steady_tick(std::time::Duration::from_millis(250));
    bar
}

fn run_one(a: RunArgs) -> Result<()> {
    let mut task = config::load_task(&a.task)?;
    let protocol = match a.protocol {
        ProtocolArg::Paper => Protocol::Paper,
        ProtocolArg::Clean => Protocol::Clean,
        ProtocolArg::Learning => {
            config::LearningTable::default()
                .apply(&mut task)
                .map_err(|e| e.context(a.task.display().to_string()))?;
            Protocol::Learning
        }
    };
    let spec = CellSpec {
        baseline: a.baseline,
        ..CellSpec::new(task, a.seed, a.epsilon, protocol)
    };
    spec.validate(&a.task)?;
    anyhow::ensure!(
        !(spec.quirks.shared_training_env && spec.epsilon != 0.0),
        "under --protocol paper, quirk §6.6 (shared_training_env) makes the ε = {} cell of a \
         seed continue the training environment (and its observation statistics) of the \
         seed's earlier ε cells, so it cannot run alone; run a study file with `pbrl sweep` \
         (it runs a seed's cells in order), or use --protocol clean",
        spec.epsilon
    );
    let dir = a.out.join("cells").join(spec.rel_dir());
    if cell_dir::is_done(&dir) {
        eprintln!("pbrl: {} is already complete; nothing to do", dir.display());
        return Ok(());
    }
    let (device, info) = device(a.backend.as_deref())?;
    cell_dir::prepare_cell_dir(&dir, &spec)?;
    let bar = spinner(format!(
        "{} ε={} seed {}",
        spec.task.env_id, spec.epsilon, spec.seed
    ));
    cell_dir::run_cell_dir(&dir, &device, &info, &mut |m| {
        bar.set_message(m.to_string())
    })?;
    bar.finish_and_clear();
    let meta = cell_dir::read_cell(&dir)?.meta;
    eprintln!(
        "pbrl: cell complete in {:.1} s: {}",
        meta.wall_secs,
        dir.display()
    );
    Ok(())
}

fn cell(a: CellArgs) -> Result<()> {
    // The parent keeps our stdin open; when it dies, stop rather than write on as an orphan.
    if a.exit_with_parent {
        std::thread::spawn(|| {
            let mut sink = [0u8; 64];
            while let Ok(n) = std::io::Read::read(&mut std::io::stdin(), &mut sink) {
                if n == 0 {
                    break;
                }
            }
            std::process::exit(3);
        });
    }
    let (device, info) = device(a.backend.as_deref())?;
    for dir in &a.dirs {
        // A unit run again (a requeued or resubmitted SLURM task) skips what is complete.
        if cell_dir::is_done(dir) {
            eprintln!("pbrl: {} is already complete", dir.display());
            continue;
        }
        // Who computes the cell, for `pbrl status`; not a result (only DONE is one).
        let lock = dir.join(slurm::RUNNING);
        cell_dir::write_atomic(&lock, slurm::Holder::this().line().as_bytes())?;
        if a.progress_lines {
            let mut last = std::time::Instant::now() - std::time::Duration::from_secs(1);
            cell_dir::run_cell_dir(dir, &device, &info, &mut |m| {
                // At most a few lines a second: the parent only shows the latest.
                if last.elapsed().as_millis() >= 200 {
                    last = std::time::Instant::now();
                    println!("{m}");
                }
            })?;
        } else {
            let bar = spinner(dir.display().to_string());
            let r = cell_dir::run_cell_dir(dir, &device, &info, &mut |m| {
                bar.set_message(m.to_string())
            });
            bar.finish_and_clear();
            r?;
        }
        let _ = std::fs::remove_file(&lock);
    }
    Ok(())
}

fn run_sweep(a: SweepArgs) -> Result<()> {
    let study = config::load_study(&a.study)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&study.name));
    let jobs = match a.jobs {
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    // Fail here, not in every worker, when the backend is not compiled in or its adapter is
    // missing; say which one the workers will use.
    let (_, backend_info) = device(a.backend.as_deref())?;
    if a.slurm {
        return submit_slurm(&study, &out, a, backend_info);
    }
    sweep::install_interrupt_handler()?;
    let opts = sweep::SweepOptions {
        jobs,
        exe: std::env::current_exe()?,
        backend: a.backend,
        backend_info,
    };
    let t = std::time::Instant::now();
    let summary = sweep::sweep(&study, &out, &opts)?;
    // Each sweep's wall time, for the report's provenance line: a sweep some of whose units
    // failed computed the others, and is recorded too.
    sweep::record_sweep(&out, t.elapsed().as_secs_f64(), &summary)?;
    summary.check_failures()?;
    if summary.interrupted {
        anyhow::bail!(
            "interrupted after {:.0} s: {} of {} cells complete in {}; run the same command again to resume",
            t.elapsed().as_secs_f64(),
            summary.skipped + summary.computed,
            summary.total,
            out.display()
        );
    }
    eprintln!(
        "pbrl: {} cells complete ({} computed now, {} already done) in {:.0} s: {}",
        summary.total,
        summary.computed,
        summary.skipped,
        t.elapsed().as_secs_f64(),
        out.display()
    );
    if a.plot {
        for f in figures::plot_all(&out)?
            .into_iter()
            .chain(report::write_report(&out)?)
        {
            println!("{}", f.display());
        }
    }
    Ok(())
}

fn submit_slurm(
    study: &config::Study,
    out: &std::path::Path,
    a: SweepArgs,
    backend_info: pbrl_nn::BackendInfo,
) -> Result<()> {
    let opts = slurm::SlurmOptions {
        partition: a.partition,
        time: a.time,
        max_parallel: a.max_parallel,
        sbatch_args: a.sbatch_arg,
        dry_run: a.dry_run,
        exe: std::env::current_exe()?,
        backend: a.backend,
        backend_info,
    };
    let sub = slurm::submit(study, out, &opts)?;
    let n = study.units().len();
    eprintln!(
        "pbrl sweep {} --slurm: {} of {n} units of work to run; units: {}; script: {}",
        study.name,
        sub.indices.len(),
        sub.units.display(),
        sub.script.display()
    );
    if sub.indices.is_empty() {
        eprintln!("pbrl: every unit is complete; nothing submitted");
    } else if opts.dry_run {
        eprintln!(
            "pbrl: dry run, nothing submitted; the array would be --array={}",
            slurm::array_list(&sub.indices)
        );
    } else {
        eprintln!(
            "pbrl: submitted array job(s) {} and the plot-and-report job {}; follow them with \
             `squeue -j {}` and `pbrl status {}`",
            sub.array_jobs.join(", "),
            sub.report_job.as_deref().unwrap_or("?"),
            sub.array_jobs.join(","),
            out.display()
        );
        for j in &sub.array_jobs {
            println!("{j}");
        }
        if let Some(j) = &sub.report_job {
            println!("{j}");
        }
    }
    Ok(())
}

fn status(dir: &std::path::Path, out: &mut impl Write) -> Result<()> {
    let units = slurm::status(dir)?;
    let count = |f: fn(&slurm::UnitState) -> bool| units.iter().filter(|(_, s)| f(s)).count();
    writeln!(
        out,
        "{}: {} units of work: {} done, {} running, {} failed, {} missing",
        dir.display(),
        units.len(),
        count(|s| matches!(s, slurm::UnitState::Done)),
        count(|s| matches!(s, slurm::UnitState::Running { .. })),
        count(|s| matches!(s, slurm::UnitState::Failed { .. })),
        count(|s| matches!(s, slurm::UnitState::Missing)),
    )?;
    let abs = std::path::absolute(dir)?;
    let rel = |c: &std::path::Path| c.strip_prefix(&abs).unwrap_or(c).display().to_string();
    for (i, (cells, state)) in units.iter().enumerate() {
        let first = cells.first().map(|c| rel(c)).unwrap_or_default();
        match state {
            slurm::UnitState::Done => {}
            slurm::UnitState::Running { cell } => writeln!(out, "  {i}: running {}", rel(cell))?,
            slurm::UnitState::Missing => writeln!(out, "  {i}: missing ({first}…)")?,
            slurm::UnitState::Failed { cell, log_tail } => {
                writeln!(out, "  {i}: failed at {}", rel(cell))?;
                for l in log_tail {
                    writeln!(out, "      | {l}")?;
                }
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pbrl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
