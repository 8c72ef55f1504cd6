//! `cargo xtask …`: the project's own commands, in Rust rather than shell (rust-analyzer's
//! convention). Each subcommand prints the cargo commands it runs.

mod deps;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

#[derive(Parser, Debug)]
#[command(name = "cargo xtask", about = "pbrl's developer and user commands")]
struct Cli {
    #[command(subcommand)]
    command: Task,
}

#[derive(Subcommand, Debug)]
enum Task {
    /// Formatting check, clippy with warnings denied on every target, and the whole test suite
    /// with the ndarray and wgpu backends compiled in beside flex (what CI runs). Fetches MuJoCo
    /// first when it is not there yet. The wgpu test needs a Vulkan driver: on a machine without
    /// a GPU, Debian's `mesa-vulkan-drivers` (which `.ci/run` installs).
    Test,
    /// Type-check and lint the CUDA backend (clippy on `pbrl-nn`, where its lines are, with the
    /// `cuda` feature; no GPU or CUDA toolkit needed). Not part of `test`: it checks the whole
    /// Burn and CubeCL stack again, ≈ 7.5 minutes on a 2-core machine, which CI cannot spare.
    CheckCuda,
    /// Fetch MuJoCo 3.17.0 and Gymnasium's model files into .deps/ (pinned by SHA-256), so that
    /// plain `cargo build`, `cargo test` and `cargo run` work in this checkout.
    Setup,
    /// Benchmarks: `envs` (environment steps per second), `ppo` (gradient step with stock and
    /// vectorised tanh, acting cost, and the learning benchmark; `--task ID`, `--seeds N`,
    /// `--no-learning`), `reward` (one reward-model training call at the paper's sizes; both take
    /// `--backends a,b` and print a table per backend, building with their features), `cell` (one
    /// full paper cell; `--task ID`, `--epsilon E`, `--no-baseline`), `sac` (the SAC learning
    /// benchmark; `--task ID`, `--seeds N`, `--steps N`), `floor` (each task's paper cell against
    /// the floor of its work at this machine's rates; `--tasks ID,ID`, `--runs N`, `--jobs J`,
    /// `--rate-passes P`, `--fresh`).
    Bench {
        /// Which benchmark.
        #[arg(value_parser = ["envs", "ppo", "reward", "cell", "sac", "floor"])]
        what: String,
        /// Passed to the benchmark.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Regenerate the Gymnasium parity fixtures under assets/gymnasium/fixtures from the pinned
    /// Python packages of assets/gymnasium/requirements.txt (needs python3 with venv and pip).
    Fixtures,
    /// The paper's study on the CPU: fetch MuJoCo, build `pbrl` in release, run every cell
    /// (resuming a finished or interrupted run), then write figures 1, 3–8 and the results table
    /// into one directory, printed at the end.
    Reproduce(ReproduceArgs),
    /// The paper's appendix E (SAC instead of PPO on InvertedPendulum and HalfCheetah), like
    /// `reproduce`: figure 9 and the results table.
    AppendixE(ReproduceArgs),
    /// The robust reward-learning study (configs/studies/robust.toml: methods side by side on
    /// InvertedPendulum and HalfCheetah, clean protocol), like `reproduce`; `--profile quick`
    /// runs every method on all four tasks briefly.
    Robust(ReproduceArgs),
    /// Issue 33's label-budget curve (configs/studies/label-budget/: clean labels at 100, 300,
    /// 1,000 and 3,000 labels under the learning protocol, HalfCheetah and
    /// LunarLanderContinuous), each point like `reproduce` into OUT/budget-N (default
    /// results/label-budget), then the curve and its table (`label-budget.md`, `.png`) in OUT.
    LabelBudget(ReproduceArgs),
    /// The action-type study (configs/studies/action-type.toml: LunarLander in both action
    /// types and four dense-reward tasks, ε grid, learning protocol), like `reproduce`.
    ActionType(ReproduceArgs),
    /// Issue 36's methods study under the learning protocol (configs/studies/robust-learning/:
    /// the flips grid with ε̂ told true, half and twice, then one study per B-Pref teacher),
    /// each like `reproduce` into OUT/NAME (default results/robust-learning), then `pbrl
    /// robustness` of them all into OUT/robustness.md.
    RobustLearning(ReproduceArgs),
}

#[derive(clap::Args, Debug)]
struct ReproduceArgs {
    /// `paper`: the full grid (10 seeds, the paper's budgets); `quick`: 2 seeds and reduced
    /// budgets, a first look in under 15 minutes on 2 cores.
    #[arg(long, default_value = "paper", value_parser = ["paper", "quick"])]
    profile: String,
    /// `paper`: the authors' quirks included; `clean`: every quirk of docs/protocol.md §6 off.
    #[arg(long, default_value = "paper", value_parser = ["paper", "clean"])]
    protocol: String,
    /// Worker processes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Results directory (default: results/STUDY, e.g. results/paper).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Burn backend: flex (default), ndarray, wgpu, cuda; builds with its feature.
    #[arg(long)]
    backend: Option<String>,
    /// Submit the study to SLURM as a job array instead of running it here (docs/cluster.md);
    /// the options below are `pbrl sweep --slurm`'s.
    #[arg(long)]
    slurm: bool,
    #[arg(long, requires = "slurm")]
    partition: Option<String>,
    #[arg(long, requires = "slurm")]
    time: Option<String>,
    #[arg(long, requires = "slurm")]
    max_parallel: Option<usize>,
    #[arg(long, requires = "slurm", allow_hyphen_values = true)]
    sbatch_arg: Vec<String>,
    #[arg(long, requires = "slurm")]
    dry_run: bool,
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace")
        .to_path_buf()
}

/// Runs a command in the workspace root, echoing it; fails with its exit status.
fn run(cmd: &mut Command) -> Result<()> {
    let shown = format!(
        "{} {}",
        cmd.get_program().to_string_lossy(),
        cmd.get_args()
            .map(|a| a.to_string_lossy())
            .collect::<Vec<_>>()
            .join(" ")
    );
    eprintln!("xtask: $ {shown}");
    let status = cmd
        .current_dir(root())
        .status()
        .with_context(|| format!("cannot start `{shown}`"))?;
    if !status.success() {
        bail!("`{shown}` failed ({status})");
    }
    Ok(())
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

/// The backends `cargo xtask test` compiles in besides the default `flex`: the backend-agreement
/// test (crates/pbrl-study/tests/backends.rs) runs the same cell on each.
const TEST_FEATURES: &str = "pbrl-study/ndarray,pbrl-study/wgpu";

fn test() -> Result<()> {
    deps::setup(&root())?;
    run(cargo().args(["fmt", "--all", "--", "--check"]))?;
    // The lints and the tests share one build: clippy-driver compiles the workspace's own crates
    // as their rustc (what `cargo clippy` runs, here with code generation; `CLIPPY_ARGS` is how
    // `cargo clippy` hands it `-D warnings`), so the dependencies compile once, for the tests,
    // instead of once checked for clippy and once built (that check was ≈ 13 minutes on a 2-core
    // machine). The CUDA backend's check, which needs a check of the Burn and CubeCL stack of its
    // own, is `cargo xtask check-cuda`.
    // Every target is built and linted, the benchmarks included; the second call runs the tests
    // on the same artifacts (the same target selection: cargo builds the workspace's crates
    // afresh for another; a bench binary started without `--bench` returns at once,
    // `pbrl_nn::bench_args::measuring`).
    let lint = clippy_driver()?;
    let linted = |c: &mut Command| {
        c.env("RUSTC_WORKSPACE_WRAPPER", &lint).env(
            "CLIPPY_ARGS",
            "-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__",
        );
    };
    lint_probe(&linted)?;
    let mut build = cargo();
    build.args([
        "test",
        "--workspace",
        "--all-targets",
        "--no-run",
        "--features",
        TEST_FEATURES,
    ]);
    linted(&mut build);
    run(&mut build)?;
    let tensorboard = tensorboard_python()?;
    let mut tests = cargo();
    tests
        .args([
            "test",
            "--workspace",
            "--all-targets",
            "--features",
            TEST_FEATURES,
        ])
        .env("PBRL_TENSORBOARD_PYTHON", &tensorboard)
        .env("PBRL_REQUIRE_TENSORBOARD", "1");
    linted(&mut tests);
    run(&mut tests)?;
    // `--all-targets` leaves out the doctests: they run on the same libraries.
    let mut doc = cargo();
    doc.args(["test", "--workspace", "--doc", "--features", TEST_FEATURES]);
    linted(&mut doc);
    run(&mut doc)?;
    Ok(())
}

/// `cargo xtask check-cuda`: the CUDA backend's lines (all in pbrl-nn) type-checked and linted;
/// it compiles without a GPU or a CUDA toolkit. `DOCS_RS=1` keeps a build script of the CubeCL
/// stack from downloading an LLVM bundle (without it the check fails on a machine without one).
fn check_cuda() -> Result<()> {
    run(cargo()
        .args([
            "clippy",
            "-p",
            "pbrl-nn",
            "--features",
            "cuda",
            "--",
            "-D",
            "warnings",
        ])
        .env("DOCS_RS", "1"))
}

/// That `linted` cargo calls do deny clippy's lints: a scratch crate (`target/lint-probe`, a
/// workspace of its own) with one `needless_return` must fail to build. Without this check a
/// change in how clippy-driver takes its arguments would let every lint pass unseen.
fn lint_probe(linted: &dyn Fn(&mut Command)) -> Result<()> {
    let dir = root().join("target/lint-probe");
    std::fs::create_dir_all(dir.join("src"))?;
    std::fs::write(
        dir.join("Cargo.toml"),
        "[package]\nname = \"lint-probe\"\nversion = \"0.0.0\"\nedition = \"2021\"\n\n[workspace]\n",
    )?;
    std::fs::write(
        dir.join("src/lib.rs"),
        "pub fn next(x: u32) -> u32 {\n    return x + 1;\n}\n",
    )?;
    let mut probe = cargo();
    probe
        .args(["build", "--quiet", "--manifest-path"])
        .arg(dir.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", dir.join("target"));
    linted(&mut probe);
    let o = probe
        .output()
        .context("cannot run cargo on the lint probe")?;
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.success() || !err.contains("needless_return") {
        bail!(
            "{}: a needless `return` was not refused by clippy's `needless_return` \
             (so the lints would not run):\n{err}",
            dir.display()
        );
    }
    Ok(())
}

/// Clippy's compiler driver, beside the toolchain's cargo (`rustup component add clippy`).
fn clippy_driver() -> Result<PathBuf> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let beside = Path::new(&cargo).with_file_name("clippy-driver");
    if beside.is_file() {
        return Ok(beside);
    }
    let o = Command::new("rustup")
        .args(["which", "clippy-driver"])
        .output()
        .context("clippy-driver is not beside cargo and rustup is not there to find it")?;
    let p = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
    if !o.status.success() || !p.is_file() {
        bail!("no clippy-driver (install clippy: `rustup component add clippy`)");
    }
    Ok(p)
}

/// A Python with TensorBoard's reader for the event-file test: `target/tensorboard-venv`.
fn tensorboard_python() -> Result<PathBuf> {
    venv("tensorboard-venv", "assets/tensorboard/requirements.txt")
        .context("the TensorBoard test's reader (TensorBoard from PyPI)")
}

/// The Python of the virtual environment `target/NAME` holding the pinned packages of
/// `requirements` (a file of the repository): made with `python3 -m venv` where missing, and
/// installed into where the packages it last installed (its `installed.txt`) differ.
fn venv(name: &str, requirements: &str) -> Result<PathBuf> {
    let venv = root().join("target").join(name);
    let python = venv.join("bin/python");
    let stamp = venv.join("installed.txt");
    let wanted = std::fs::read_to_string(root().join(requirements))
        .with_context(|| format!("cannot read {requirements}"))?;
    if python.exists() && std::fs::read_to_string(&stamp).ok().as_deref() == Some(wanted.as_str()) {
        return Ok(python);
    }
    if !python.exists() {
        run(Command::new("python3").args(["-m", "venv"]).arg(&venv)).context(
            "a virtual environment needs python3 with the venv module (e.g. `apt-get install \
             python3-venv`)",
        )?;
    }
    run(Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "-r"])
        .arg(root().join(requirements)))
    .with_context(|| format!("installing {requirements} from PyPI"))?;
    std::fs::write(&stamp, wanted).context("cannot write the venv's stamp")?;
    Ok(python)
}

/// `--backends a,b` (or `--backend a`) among a benchmark's arguments: the cargo features that
/// compile those backends in, and the arguments with `--backend` spelled `--backends`.
fn bench_features(args: &[String]) -> Result<(Vec<String>, Vec<String>)> {
    let mut features = Vec::new();
    let mut out = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if a == "--backend" || a == "--backends" {
            let list = it
                .next()
                .with_context(|| format!("{a} needs a value, e.g. {a} flex,wgpu"))?;
            for name in list.split(',') {
                match name {
                    "flex" => {}
                    "ndarray" | "wgpu" | "cuda" => features.push(format!("pbrl-nn/{name}")),
                    other => bail!("unknown backend {other:?}; known: flex, ndarray, wgpu, cuda"),
                }
            }
            out.push("--backends".to_string());
            out.push(list.clone());
        } else {
            out.push(a.clone());
        }
    }
    Ok((features, out))
}

fn bench(what: &str, args: &[String]) -> Result<()> {
    deps::setup(&root())?;
    match what {
        "envs" => run(cargo()
            .args(["bench", "-p", "pbrl-envs", "--bench", "envs", "--"])
            .args(args)),
        "ppo" | "reward" | "cell" | "sac" | "floor" => {
            let package = if what == "cell" || what == "floor" {
                "pbrl-study".to_string()
            } else {
                format!("pbrl-{what}")
            };
            let (features, args) = bench_features(args)?;
            let mut cmd = cargo();
            cmd.args(["bench", "-p", &package, "--bench", what]);
            if !features.is_empty() {
                cmd.args(["--features", &features.join(",")]);
            }
            run(cmd.arg("--").args(&args))?;
            if what == "ppo" && !args.iter().any(|a| a == "--no-learning") {
                // The learning curves of the run just made, as a figure beside its CSVs.
                run(cargo().args([
                    "run",
                    "--release",
                    "-p",
                    "pbrl-study",
                    "--bin",
                    "pbrl",
                    "--",
                    "plot-learning",
                    "target/bench/ppo",
                ]))?;
            }
            Ok(())
        }
        other => bail!("unknown benchmark {other:?}"),
    }
}

/// Fetches what the study needs and builds `pbrl` in release with `a`'s backend.
fn build_pbrl(a: &ReproduceArgs) -> Result<()> {
    deps::setup(&root())?;
    let mut build = cargo();
    build.args(["build", "--release", "-p", "pbrl-study", "--bin", "pbrl"]);
    // The backend features are pbrl-nn's, the one place a backend is chosen.
    if let Some(b) = a.backend.as_deref().filter(|b| *b != "flex") {
        build.args(["--features", &format!("pbrl-nn/{b}")]);
    }
    run(&mut build)
}

/// The label-budget curve: each point's study swept into OUT/budget-N, then the curve drawn
/// from them into OUT.
fn label_budget(a: &ReproduceArgs) -> Result<()> {
    let t = std::time::Instant::now();
    build_pbrl(a)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/label-budget"));
    let dir = root().join("configs/studies/label-budget");
    let mut studies: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    studies.retain(|p| p.extension().is_some_and(|x| x == "toml"));
    studies.sort();
    let mut dirs = Vec::new();
    for study in &studies {
        let name = study.file_stem().expect("a file name").to_string_lossy();
        let point = out.join(name.as_ref());
        sweep(a, &study.to_string_lossy(), &point, false)?;
        dirs.push(point);
    }
    if a.slurm {
        return Ok(());
    }
    let mut curve = Command::new(root().join("target/release/pbrl"));
    curve.arg("label-budget").args(&dirs).arg("--out").arg(&out);
    run(&mut curve)?;
    eprintln!(
        "xtask: label-budget finished in {:.1} min; label-budget.md and the figure are in {}",
        t.elapsed().as_secs_f64() / 60.0,
        out.display()
    );
    Ok(())
}

/// The studies of `configs/studies/robust-learning/`, the flips grid first (its ε = 0 cells are
/// every method's reference in `pbrl robustness`), then the teachers.
const ROBUST_LEARNING: [&str; 5] = ["flips", "noisy", "myopic", "equal", "skip"];

fn robust_learning(a: &ReproduceArgs) -> Result<()> {
    let t = std::time::Instant::now();
    build_pbrl(a)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results/robust-learning"));
    let mut studies = Vec::new();
    for name in ROBUST_LEARNING {
        let study = format!("configs/studies/robust-learning/{name}.toml");
        let dir = out.join(name);
        sweep(a, &study, &dir, true)?;
        studies.push(format!("{name}={}", dir.display()));
    }
    if a.slurm {
        return Ok(());
    }
    let mut table = Command::new(root().join("target/release/pbrl"));
    table
        .arg("robustness")
        .args(&studies)
        .arg("--out")
        .arg(&out);
    run(&mut table)?;
    eprintln!(
        "xtask: robust-learning finished in {:.1} min; robustness.md is in {}",
        t.elapsed().as_secs_f64() / 60.0,
        out.display()
    );
    Ok(())
}

fn reproduce(a: &ReproduceArgs, appendix_e: bool, robust: bool) -> Result<()> {
    let t = std::time::Instant::now();
    build_pbrl(a)?;
    let study = match (appendix_e, a.profile.as_str(), a.protocol.as_str()) {
        (false, "paper", p) => format!("configs/studies/{p}.toml"),
        (false, _, p) => format!("configs/studies/quick-{p}.toml"),
        (true, "paper", "paper") => "configs/studies/appendix-e.toml".to_string(),
        (true, "paper", p) => format!("configs/studies/appendix-e-{p}.toml"),
        (true, _, p) => format!("configs/studies/appendix-e-quick-{p}.toml"),
    };
    let study = match (robust, a.profile.as_str()) {
        (true, "paper") => "configs/studies/robust.toml".to_string(),
        (true, _) => "configs/studies/quick-robust.toml".to_string(),
        (false, _) => study,
    };
    let name = Path::new(&study)
        .file_stem()
        .expect("a file name")
        .to_string_lossy()
        .to_string();
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&name));
    if !sweep(a, &study, &out, true)? {
        return Ok(());
    }
    let out = if out.is_absolute() {
        out
    } else {
        root().join(out)
    };
    eprintln!(
        "xtask: reproduce ({name}) finished in {:.1} min; figures, results.md and results.csv are in {}",
        t.elapsed().as_secs_f64() / 60.0,
        out.display()
    );
    Ok(())
}

/// `pbrl sweep STUDY --out OUT` (with `--plot` when `plot`), or its submission to SLURM with
/// `a`'s options; `false` when it was submitted.
fn sweep(a: &ReproduceArgs, study: &str, out: &Path, plot: bool) -> Result<bool> {
    let name = Path::new(study)
        .file_stem()
        .expect("a file name")
        .to_string_lossy()
        .to_string();
    let mut sweep = Command::new(root().join("target/release/pbrl"));
    sweep.args(["sweep", study, "--out"]).arg(out);
    if plot {
        sweep.arg("--plot");
    }
    if let Some(j) = a.jobs {
        sweep.args(["--jobs", &j.to_string()]);
    }
    if let Some(b) = &a.backend {
        sweep.args(["--backend", b]);
    }
    if a.slurm {
        sweep.arg("--slurm");
        if let Some(p) = &a.partition {
            sweep.args(["--partition", p]);
        }
        if let Some(t) = &a.time {
            sweep.args(["--time", t]);
        }
        if let Some(n) = a.max_parallel {
            sweep.args(["--max-parallel", &n.to_string()]);
        }
        for s in &a.sbatch_arg {
            sweep.arg(format!("--sbatch-arg={s}"));
        }
        if a.dry_run {
            sweep.arg("--dry-run");
        }
        run(&mut sweep)?;
        eprintln!(
            "xtask: {name} submitted to SLURM; `target/release/pbrl status {}` follows it",
            out.display()
        );
        return Ok(false);
    }
    run(&mut sweep)?;
    Ok(true)
}

fn fixtures() -> Result<()> {
    let python = venv("fixtures-venv", "assets/gymnasium/requirements.txt")?;
    // NumPy's AVX-512 targets compute float64 sin/cos with SVML, which differs from the C
    // library (and Rust) in the last bit: the fixtures are made without them (the script checks).
    run(Command::new(&python)
        .arg(root().join("assets/gymnasium/generate_fixtures.py"))
        .env("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR"))
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Task::Test => test(),
        Task::CheckCuda => check_cuda(),
        Task::Setup => deps::setup(&root()),
        Task::Bench { what, args } => bench(&what, &args),
        Task::Fixtures => fixtures(),
        Task::Reproduce(a) => reproduce(&a, false, false),
        Task::AppendixE(a) => reproduce(&a, true, false),
        // The methods study's protocol is its file's (clean); --protocol has no say.
        Task::Robust(a) if a.protocol != "paper" => Err(anyhow::anyhow!(
            "xtask robust: the methods study is defined under the clean protocol (its file \
             says so); drop --protocol"
        )),
        Task::Robust(a) => reproduce(&a, false, true),
        Task::LabelBudget(a) | Task::ActionType(a) | Task::RobustLearning(a)
            if a.protocol != "paper" || a.profile != "paper" =>
        {
            Err(anyhow::anyhow!(
                "xtask label-budget / action-type / robust-learning: the studies' protocol \
                 (learning) and budgets are their files'; drop --protocol and --profile"
            ))
        }
        Task::RobustLearning(a) => robust_learning(&a),
        Task::LabelBudget(a) => label_budget(&a),
        Task::ActionType(a) => {
            let study = "configs/studies/action-type.toml";
            build_pbrl(&a).and_then(|()| {
                let out = a
                    .out
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("results/action-type"));
                sweep(&a, study, &out, true).map(|_| ())
            })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
