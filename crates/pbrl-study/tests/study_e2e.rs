//! End to end through the `pbrl` binary on a tiny study (CartPole-v1 and InvertedPendulum-v4):
//! every result file and figure is written; a sweep stopped mid-way by Ctrl-C resumes without
//! recomputing its completed cells and ends with results byte-identical to an uninterrupted
//! sweep; `pbrl run` of one cell twice gives byte-identical CSVs.

use pbrl_study::config::to_toml;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::tiny_task;

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

fn setup(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbrl-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    for (id, f) in [
        ("CartPole-v1", "cartpole.toml"),
        ("InvertedPendulum-v4", "pendulum.toml"),
    ] {
        std::fs::write(d.join(f), to_toml(&tiny_task(id)).unwrap()).unwrap();
    }
    std::fs::write(
        d.join("study.toml"),
        "name = \"tiny\"\nprotocol = \"paper\"\ntasks = [\"cartpole.toml\", \"pendulum.toml\"]\n\
         epsilons = [0.0, 0.5]\nseeds = [0, 1]\n",
    )
    .unwrap();
    d
}

fn sweep(d: &Path, out: &str, jobs: &str) -> Command {
    let mut c = Command::new(PBRL);
    c.arg("sweep")
        .arg(d.join("study.toml"))
        .arg("--out")
        .arg(d.join(out))
        .args(["--jobs", jobs]);
    c
}

fn run_ok(mut c: Command) -> String {
    let o = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{c:?} failed:\n{err}");
    err
}

const CELLS: [&str; 8] = [
    "CartPole-v1/eps-0/seed-0",
    "CartPole-v1/eps-0/seed-1",
    "CartPole-v1/eps-0.5/seed-0",
    "CartPole-v1/eps-0.5/seed-1",
    "InvertedPendulum-v4/eps-0/seed-0",
    "InvertedPendulum-v4/eps-0/seed-1",
    "InvertedPendulum-v4/eps-0.5/seed-0",
    "InvertedPendulum-v4/eps-0.5/seed-1",
];

fn cell(root: &Path, c: &str) -> PathBuf {
    root.join("cells").join(c)
}

fn done(root: &Path) -> Vec<&'static str> {
    CELLS
        .iter()
        .copied()
        .filter(|c| cell(root, c).join("DONE").is_file())
        .collect()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_tiny_study_runs_resumes_after_ctrl_c_and_reproduces_byte_for_byte() {
    let d = setup("sweep");
    // Uninterrupted, two workers, then figures and table.
    let mut c = sweep(&d, "a", "2");
    c.arg("--plot");
    run_ok(c);
    let a = d.join("a");
    assert_eq!(done(&a).len(), CELLS.len());
    for c in CELLS {
        for f in [
            "config.toml",
            "ppo.csv",
            "outer.csv",
            "timing.csv",
            "meta.json",
            "DONE",
        ] {
            assert!(cell(&a, c).join(f).is_file(), "{c}/{f}");
        }
    }
    let ppo = String::from_utf8(read(&cell(&a, CELLS[0]).join("ppo.csv"))).unwrap();
    // 2 outer × 2 PPO iterations for the PbRL agent and for the baseline (ε = 0), + header.
    assert_eq!(ppo.lines().count(), 1 + 4 + 4, "{ppo}");
    // In each outer iteration the baseline trains first (docs/protocol.md §1), then the
    // PbRL agent.
    assert!(ppo.lines().nth(1).unwrap().starts_with("baseline,0,1,64,"));
    assert!(ppo.lines().nth(3).unwrap().starts_with("pbrl,0,1,64,"));
    let ppo_eps = String::from_utf8(read(&cell(&a, CELLS[2]).join("ppo.csv"))).unwrap();
    assert_eq!(ppo_eps.lines().count(), 1 + 4, "no baseline at ε > 0");
    let outer = String::from_utf8(read(&cell(&a, CELLS[2]).join("outer.csv"))).unwrap();
    assert_eq!(outer.lines().count(), 1 + 2);
    let meta = String::from_utf8(read(&cell(&a, CELLS[0]).join("meta.json"))).unwrap();
    for k in [
        "\"backend\": \"flex\"",
        "\"threads\": 1",
        "pair_collection",
        "reward_training",
        "rollout",
        "\"update\"",
        "evaluation",
    ] {
        assert!(meta.contains(k), "meta.json lacks {k}: {meta}");
    }
    // The cell's CPU time (Linux's /proc): spent, and no more than its wall time allows on
    // this machine's cores (both are the cell process's own readings).
    if cfg!(target_os = "linux") {
        let m: pbrl_results::Meta = serde_json::from_str(&meta).unwrap();
        let cpu = m.cpu_secs.expect("meta.json records cpu_secs on Linux");
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
        assert!(
            cpu > 0.0 && cpu <= m.wall_secs * cores + 0.02,
            "cpu_secs {cpu} against wall_secs {} on {cores} cores",
            m.wall_secs
        );
    }
    for f in ["fig1", "fig3", "fig5", "fig8", "final-returns"] {
        for ext in ["png", "svg"] {
            let p = a.join("figures").join(format!("{f}.{ext}"));
            assert!(read(&p).len() > 1000, "{} is missing or empty", p.display());
        }
    }
    let svg = String::from_utf8(read(&a.join("figures/fig1.svg"))).unwrap();
    assert!(
        svg.contains("CartPole") && svg.contains("InvertedPendulum") && svg.contains("ε = 0.5")
    );
    // The statistics drawn: the slope against ε in each panel's title, the baseline a line.
    let finals = String::from_utf8(read(&a.join("figures/final-returns.svg"))).unwrap();
    assert!(
        finals.contains("CartPole: slope") && finals.contains("PPO with task reward"),
        "final-returns.svg lacks the slope or the baseline"
    );
    let md = String::from_utf8(read(&a.join("results.md"))).unwrap();
    assert!(
        md.contains("| CartPole-v1 |") && md.contains("PPO with task reward"),
        "{md}"
    );
    // The floating-point kernel level the cells were computed at, recorded and reported: at
    // another level the same seed gives other last digits.
    let m: pbrl_results::Meta = serde_json::from_str(&meta).unwrap();
    assert_eq!(m.kernels, pbrl_nn::backend::kernel_level());
    assert!(
        md.contains(&format!("{} [{}]", m.machine, m.kernels)),
        "the provenance line lacks the kernel level: {md}"
    );
    let csv = String::from_utf8(read(&a.join("results.csv"))).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 2 * 3,
        "2 tasks × (2 ε + baseline): {csv}"
    );
    // Every complete cell holds TensorBoard's view of its CSVs, a run per agent (the ε = 0
    // cells train a baseline); crates/pbrl-results/tests/tensorboard.rs reads such files back.
    for c in CELLS {
        let tb = cell(&a, c).join("tb");
        let agents: &[&str] = if c.contains("/eps-0/") {
            &["baseline", "pbrl"]
        } else {
            &["pbrl"]
        };
        for agent in agents {
            let files: Vec<_> = std::fs::read_dir(tb.join(agent))
                .unwrap_or_else(|e| panic!("{c}: no tb/{agent}: {e}"))
                .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
                .collect();
            assert!(
                files.len() == 1 && files[0].starts_with("events.out.tfevents."),
                "{c}/tb/{agent}: {files:?}"
            );
        }
    }
    live_events_are_what_pbrl_tensorboard_makes_of_the_csvs(
        &cell(&a, CELLS[0]),
        &[
            "reward_model/val_accuracy",
            "charts/SPS",
            "charts/episodic_length",
            "charts/episodic_return",
            "losses/value_loss",
            "eval/episodic_return",
        ],
    );

    // Interrupted with SIGINT once a cell is complete, one worker at a time.
    let b = d.join("b");
    let child = sweep(&d, "b", "1")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while done(&b).is_empty() {
        assert!(t.elapsed() < Duration::from_secs(300), "no cell completed");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "an interrupted sweep reports failure"
    );
    assert!(
        err.contains("run the same command again to resume"),
        "{err}"
    );
    let finished = done(&b);
    assert!(
        !finished.is_empty() && finished.len() < CELLS.len(),
        "stopped mid-way: {finished:?}"
    );
    let before: Vec<_> = finished
        .iter()
        .map(|c| {
            let m = std::fs::metadata(cell(&b, c).join("DONE")).unwrap();
            (
                c,
                m.modified().unwrap(),
                read(&cell(&b, c).join("timing.csv")),
            )
        })
        .collect();
    let err = run_ok(sweep(&d, "b", "2"));
    assert!(
        err.contains(&format!("{} already complete", finished.len())),
        "{err}"
    );
    for (c, mtime, timing) in before {
        let m = std::fs::metadata(cell(&b, c).join("DONE")).unwrap();
        assert_eq!(m.modified().unwrap(), mtime, "{c} was recomputed");
        assert_eq!(
            read(&cell(&b, c).join("timing.csv")),
            timing,
            "{c} was recomputed"
        );
    }
    assert_eq!(done(&b).len(), CELLS.len());
    for c in CELLS {
        for f in ["ppo.csv", "outer.csv", "config.toml"] {
            assert_eq!(
                read(&cell(&a, c).join(f)),
                read(&cell(&b, c).join(f)),
                "{c}/{f} differs between the interrupted and the uninterrupted sweep"
            );
        }
    }
    // A third run has nothing to do.
    let err = run_ok(sweep(&d, "b", "2"));
    assert!(err.contains("8 already complete, 0 to run"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_sweep_with_a_failed_unit_finishes_the_others_and_records_itself() {
    let d = setup("fail");
    let out = d.join("f");
    // MuJoCo's models where there are none: the InvertedPendulum workers fail (a unit per
    // seed, §6.6), the CartPole ones do not.
    let o = sweep(&d, "f", "2")
        .env("PBRL_MUJOCO_ASSETS", d.join("no-such-assets"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("2 unit(s) of work failed") && err.contains("InvertedPendulum-v4 ε=0 seed 1"),
        "{err}"
    );
    assert_eq!(done(&out), CELLS[..4], "the CartPole cells");
    // The sweep's line counts the 4 cells it computed, so the report's provenance counts
    // them.
    let tsv = String::from_utf8(read(&out.join("sweeps.tsv"))).unwrap();
    let lines: Vec<&str> = tsv.lines().collect();
    assert_eq!(lines.len(), 2, "{tsv}");
    let fields: Vec<&str> = lines[1].split('\t').collect();
    assert_eq!(fields[2..], ["4", "false"], "{tsv}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn pbrl_run_twice_gives_byte_identical_csvs_and_refuses_a_changed_config() {
    let d = setup("run");
    let run = |out: &str| {
        let mut c = Command::new(PBRL);
        // Clean: under the paper protocol an ε > 0 cell needs its seed group (§6.6).
        c.args([
            "run",
            "--seed",
            "5",
            "--epsilon",
            "0.2",
            "--protocol",
            "clean",
            "--task",
        ])
        .arg(d.join("pendulum.toml"))
        .arg("--out")
        .arg(d.join(out));
        run_ok(c)
    };
    run("x");
    run("y");
    let rel = "cells/InvertedPendulum-v4/eps-0.2/seed-5";
    for f in ["ppo.csv", "outer.csv"] {
        let x = read(&d.join("x").join(rel).join(f));
        assert!(!x.is_empty());
        assert_eq!(x, read(&d.join("y").join(rel).join(f)), "{f}");
    }
    let again = run("x");
    assert!(again.contains("already complete"), "{again}");
    // A sweep into a directory whose completed cell came from another configuration.
    let cells = d.join("x/cells/CartPole-v1/eps-0/seed-0");
    std::fs::create_dir_all(&cells).unwrap();
    let mut other = tiny_task("CartPole-v1");
    other.pairs = 9;
    let spec = pbrl_study::config::CellSpec {
        study: "tiny".into(),
        baseline: true,
        ..pbrl_study::config::CellSpec::new(other, 0, 0.0, pbrl_study::config::Protocol::Paper)
    };
    std::fs::write(cells.join("config.toml"), to_toml(&spec).unwrap()).unwrap();
    std::fs::write(cells.join("DONE"), "complete\n").unwrap();
    let o = sweep(&d, "x", "1").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("different configuration") && err.contains("seed-0"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_tiny_sac_study_writes_its_curves_and_fig9() {
    let d = setup("sac");
    std::fs::write(
        d.join("sac.toml"),
        "name = \"tiny-sac\"\nprotocol = \"paper\"\nlearner = \"sac\"\n\
         tasks = [\"pendulum.toml\"]\nepsilons = [0.0, 0.5]\nseeds = [0]\n\
         [sac]\nsteps_per_outer = 120\neval_every = 40\neval_episodes = 2\nbaseline_steps = 161\n\
         [sac.config]\nbuffer_size = 1000\ngamma = 0.99\ntau = 0.005\nbatch_size = 16\n\
         learning_starts = 50\npolicy_lr = 0.0003\nq_lr = 0.001\npolicy_frequency = 4\n\
         target_network_frequency = 1\nalpha = 0.2\nautotune = true\nhidden = [16, 16]\n\
         log_std_min = -5.0\nlog_std_max = 2.0\nadam_epsilon = 1e-8\n",
    )
    .unwrap();
    let mut c = Command::new(PBRL);
    c.arg("sweep")
        .arg(d.join("sac.toml"))
        .arg("--out")
        .arg(d.join("s"))
        .args(["--jobs", "2", "--plot"]);
    run_ok(c);
    let s = d.join("s");
    let cell0 = s.join("cells/InvertedPendulum-v4/eps-0/seed-0");
    let sac = String::from_utf8(read(&cell0.join("sac.csv"))).unwrap();
    // 2 outer × 120 steps evaluated every 40 agent steps, and a 161-step baseline.
    assert_eq!(
        sac.lines().filter(|l| l.starts_with("pbrl,")).count(),
        6,
        "{sac}"
    );
    assert_eq!(
        sac.lines().filter(|l| l.starts_with("baseline,")).count(),
        4,
        "{sac}"
    );
    assert!(sac.lines().nth(1).unwrap().starts_with("pbrl,0,40,"));
    assert!(!cell0.join("ppo.csv").exists());
    live_events_are_what_pbrl_tensorboard_makes_of_the_csvs(
        &cell0,
        &[
            "losses/qf_loss",
            "losses/alpha",
            "charts/SPS",
            "charts/episodic_length",
            "eval/episodic_return",
            "reward_model/val_accuracy",
        ],
    );
    let svg = String::from_utf8(read(&s.join("figures/fig9.svg"))).unwrap();
    assert!(svg.contains("InvertedPendulum") && svg.contains("SAC with task reward"));
    assert!(read(&s.join("figures/fig9.png")).len() > 1000);
    assert!(read(&s.join("figures/final-returns.svg")).len() > 1000);
    let md = String::from_utf8(read(&s.join("results.md"))).unwrap();
    assert!(md.contains("SAC with task reward"), "{md}");
    assert!(
        md.contains("First evaluation (after the first evaluation interval of SAC steps)")
            && !md.contains("PPO"),
        "a SAC study's report speaks of SAC only:\n{md}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// The event files a cell wrote as it ran hold, record for record (wall times aside), what
/// `pbrl tensorboard` makes of its finished CSVs, as TensorBoard's own reader sees them
/// (`assets/tensorboard/read_events.py`; the Python of `PBRL_TENSORBOARD_PYTHON`, else
/// `target/tensorboard-venv`, which `cargo xtask test` makes and then requires).
fn live_events_are_what_pbrl_tensorboard_makes_of_the_csvs(cell: &Path, tags: &[&str]) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = std::env::var_os("PBRL_TENSORBOARD_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/tensorboard-venv/bin/python"));
    if !python.is_file() {
        assert!(
            std::env::var("PBRL_REQUIRE_TENSORBOARD").as_deref() != Ok("1"),
            "PBRL_REQUIRE_TENSORBOARD=1 but {} is missing",
            python.display()
        );
        eprintln!("SKIPPED: no Python with tensorboard for the live event files' comparison");
        return;
    }
    let read = |logdir: &Path| {
        let o = Command::new(&python)
            .arg(root.join("assets/tensorboard/read_events.py"))
            .arg(logdir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let live = read(&cell.join("tb"));
    // Tests run in parallel threads of one process: a scratch directory per cell.
    let tag: String = cell
        .to_string_lossy()
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    let copy = std::env::temp_dir().join(format!("pbrl-tb-live-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&copy);
    let dest = copy.join("cells/x/seed-0");
    std::fs::create_dir_all(&dest).unwrap();
    for e in std::fs::read_dir(cell).unwrap() {
        let p = e.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, dest.join(p.file_name().unwrap())).unwrap();
        }
    }
    let o = Command::new(PBRL)
        .arg("tensorboard")
        .arg(&copy)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let exported = read(&dest.join("tb"));
    assert!(live.lines().count() > 20, "{live}");
    for tag in tags {
        assert!(
            live.contains(&format!("\"{tag}\"")),
            "no {tag} in the live files"
        );
    }
    assert_eq!(live, exported, "live and exported event files differ");
    let _ = std::fs::remove_dir_all(&copy);
}
