//! `cargo xtask bench floor [--tasks ID,ID] [--runs N] [--jobs J] [--rate-passes P] [--fresh]
//! [--protocol learning]`: how far each task's paper cell is from what this machine allows
//! (docs/benchmarks.md, "The floor"). With `--protocol learning`, the learning protocol's cell
//! instead (docs/protocol.md §8, its default `[learning]` table: 1,000 labels in rounds of
//! 100, PPO at published settings), on the action-type study's tasks by default, into
//! `target/bench/floor-learning/`, with that study's grid for the projection.
//!
//! 1. Runs the paper cell of each task (seed 0, ε = 0, the PbRL agent alone) `--runs` times
//!    (default 3) through `pbrl run`, `--jobs` at a time (default 2, one core each, as a sweep
//!    runs them), into `target/bench/floor/<task>/run-<k>`; a complete run there is reused
//!    unless `--fresh`.
//! 2. Measures this machine's rates, single-threaded: the simulator's cost per step alone
//!    (MuJoCo: `mj_step` × frame skip + `mj_rnePostConstraint`; classic control: the step
//!    function), on random actions with a reset whenever the episode would end; and the time
//!    of every matrix product the cells compute, at its shape, with the kernel library Burn's
//!    `flex` backend calls (`gemm`, no parallelism). Each rate is the fastest of
//!    `--rate-passes` passes (default 3): the machine's speed drifts over minutes.
//! 3. Counts each cell's work exactly (`pbrl_study::floor`), prices it, and prints per task
//!    the floor per phase against the measured median, and the study's projected core-hours.

use pbrl_envs::classic::{Acrobot, CartPole, Pendulum};
use pbrl_envs::mujoco::{MujocoEnv, MujocoTask};
use pbrl_envs::{Action, Env, TimeLimit, make};
use pbrl_ppo::agent::ActionSpec;
use pbrl_reward::model::ActionEncoding;
use pbrl_study::floor::{PHASES, PhaseWork, Product, Recorded, Shapes, agent_work, phase_secs};
use pbrl_study::task::TaskConfig;
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// mimalloc, as `pbrl` itself uses (see the workspace's Cargo.toml).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// The paper's tasks, most expensive first (the order runs are started in), with their files;
/// then the tasks whose reward varies every step (issue 31), at the paper's settings by action
/// type (configs/tasks/). `--tasks` picks among them; the default is the paper's four.
const TASKS: [(&str, &str); 9] = [
    ("HalfCheetah-v4", "half_cheetah.toml"),
    ("InvertedPendulum-v4", "inverted_pendulum.toml"),
    ("Acrobot-v1", "acrobot.toml"),
    ("CartPole-v1", "cartpole.toml"),
    ("Swimmer-v4", "swimmer.toml"),
    ("Reacher-v4", "reacher.toml"),
    ("LunarLanderContinuous-v3", "lunar_lander_continuous.toml"),
    ("LunarLander-v3", "lunar_lander.toml"),
    ("Pendulum-v1", "pendulum.toml"),
];

/// How many of [`TASKS`] the default run covers (the paper's).
const PAPER_TASKS: usize = 4;

/// The action-type study's tasks (configs/studies/action-type.toml), the default of
/// `--protocol learning`, with their seeds there.
const ACTION_TYPE: [(&str, f64); 6] = [
    ("HalfCheetah-v4", 5.0),
    ("Swimmer-v4", 5.0),
    ("Reacher-v4", 5.0),
    ("LunarLanderContinuous-v3", 10.0),
    ("LunarLander-v3", 10.0),
    ("Pendulum-v1", 5.0),
];

/// Agents per task in the paper study: 40 PbRL agents (4 ε × 10 seeds) and 10 baselines,
/// each counted at the PbRL agent's cost (docs/benchmarks.md says what that leaves out).
const AGENTS_PER_TASK: f64 = 50.0;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn cell_dir(run: &Path, id: &str) -> PathBuf {
    run.join("cells").join(id).join("eps-0").join("seed-0")
}

fn main() {
    if !pbrl_nn::bench_args::measuring() {
        return;
    }
    let args = pbrl_nn::bench_args::BenchArgs::from_env();
    let runs: usize = args.parse_or("--runs", 3);
    let jobs: usize = args.parse_or("--jobs", 2);
    assert!(runs >= 1 && jobs >= 1, "--runs and --jobs must be ≥ 1");
    let rate_passes: usize = args.parse_or("--rate-passes", 3);
    assert!(rate_passes >= 1, "--rate-passes must be ≥ 1");
    let fresh = args.flag("--fresh");
    let learning = match args.value("--protocol").as_deref() {
        None | Some("paper") => false,
        Some("learning") => true,
        Some(other) => panic!("--protocol {other}: paper (default) or learning"),
    };
    let tasks: Vec<(&str, &str)> = match args.value("--tasks") {
        None if learning => ACTION_TYPE
            .iter()
            .map(|(id, _)| *TASKS.iter().find(|(t, _)| t == id).expect("a task"))
            .collect(),
        None => TASKS[..PAPER_TASKS].to_vec(),
        Some(list) => list
            .split(',')
            .map(|id| {
                *TASKS.iter().find(|(t, _)| *t == id).unwrap_or_else(|| {
                    panic!(
                        "--tasks: {id} is not one of {:?}",
                        TASKS.iter().map(|t| t.0).collect::<Vec<_>>()
                    )
                })
            })
            .collect(),
    };
    let out = repo().join(if learning {
        "target/bench/floor-learning"
    } else {
        "target/bench/floor"
    });
    // The cell's task as `pbrl run` resolves it.
    let task_of = |id: &str| {
        let mut task = TaskConfig::paper(id).expect("a paper task");
        if learning {
            pbrl_study::config::LearningTable::default()
                .apply(&mut task)
                .unwrap_or_else(|e| panic!("{id}: {e:#}"));
        }
        task
    };

    // 1. The runs.
    let mut pending = Vec::new();
    for k in 0..runs {
        for &(id, file) in &tasks {
            let run = out.join(id).join(format!("run-{k}"));
            if fresh {
                let _ = std::fs::remove_dir_all(&run);
            }
            if !pbrl_study::cell_dir::is_done(&cell_dir(&run, id)) {
                pending.push((id, file, run));
            }
        }
    }
    run_all(pending, jobs, learning);

    // 2. The rates, measured after the runs so that nothing else runs beside them.
    let mut cells = Vec::new();
    for &(id, _) in &tasks {
        let task = task_of(id);
        let env = make(id).expect("a registered task");
        let obs_dim = env.observation_space().flat_dim();
        let space = env.action_space().clone();
        let shapes = Shapes::of(
            &task,
            obs_dim,
            ActionSpec::from_space(&space).actor_outputs(),
            ActionEncoding::from_space(&space).width(),
        );
        let recorded: Vec<Recorded> = (0..runs)
            .map(|k| {
                let dir = cell_dir(&out.join(id).join(format!("run-{k}")), id);
                Recorded::read(&dir).unwrap_or_else(|e| panic!("{e:#}"))
            })
            .collect();
        // Same code, same seed: every run did the same work; the first one is counted.
        let work = agent_work(&task, &shapes, &recorded[0]);
        for r in &recorded[1..] {
            assert_eq!(
                agent_work(&task, &shapes, r),
                work,
                "{id}: two runs of the same cell did different work"
            );
        }
        cells.push((id, work, recorded));
    }
    let mut shapes: BTreeMap<Product, f64> = BTreeMap::new();
    for (_, work, _) in &cells {
        for phase in work {
            for &p in phase.products.0.keys() {
                shapes.insert(p, 0.0);
            }
        }
    }
    // The machine's speed drifts by 10–30 % over minutes (a shared virtual machine): each
    // rate is the fastest of `--rate-passes` passes, so that the floor is what the machine
    // allows at its best, not at the moment of one pass.
    let mut sim = vec![f64::INFINITY; cells.len()];
    for pass in 1..=rate_passes {
        eprintln!(
            "rates, pass {pass}/{rate_passes}: {} matrix-product shapes, {} simulators…",
            shapes.len(),
            cells.len()
        );
        for (p, secs) in shapes.iter_mut() {
            let t = product_secs(*p);
            *secs = if pass == 1 { t } else { secs.min(t) };
        }
        for ((id, ..), best) in cells.iter().zip(&mut sim) {
            *best = best.min(sim_secs_per_step(id));
        }
    }

    // 3. The report.
    println!(
        "## The floor of each {} cell's PbRL agent (seed 0, ε = 0)\n",
        if learning {
            "learning-protocol"
        } else {
            "paper"
        }
    );
    println!("Rates: the fastest of {rate_passes} passes, single-threaded, after the runs.\n");
    println!(
        "Simulator cost per step (µs): {}",
        cells
            .iter()
            .zip(&sim)
            .map(|((id, ..), s)| format!("{id} {:.2}", s * 1e6))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut rate_rows: Vec<(f64, Product, f64)> = shapes
        .iter()
        .map(|(&p, &s)| (p.flops() / s, p, s))
        .collect();
    rate_rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let gflops =
        |r: &(f64, Product, f64)| format!("{}×{}×{} {:.1}", r.1.m, r.1.k, r.1.n, r.0 / 1e9);
    println!(
        "Matrix-product rate (GFLOP/s at m×k×n): lowest {}, highest {}\n",
        gflops(&rate_rows[0]),
        gflops(rate_rows.last().expect("shapes"))
    );
    let price = |p: Product| shapes[&p];
    let mut summary = Vec::new();
    for ((id, work, recorded), &sim) in cells.iter().zip(&sim) {
        let floor: Vec<(f64, f64)> = work
            .iter()
            .map(|w: &PhaseWork| (w.env_steps as f64 * sim, w.products.price(&price)))
            .collect();
        let per_run: Vec<[f64; 5]> = recorded.iter().map(|r| phase_secs(&r.times)).collect();
        let median_phase = |i: usize| median(per_run.iter().map(|p| p[i]).collect());
        let totals: Vec<f64> = per_run.iter().map(|p| p.iter().sum()).collect();
        println!("### {id}\n");
        println!(
            "| phase | env steps | GFLOP | floor: simulator s | floor: products s | floor s | measured s (median) | ratio |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (i, name) in PHASES.iter().enumerate() {
            let (s, f) = floor[i];
            let m = median_phase(i);
            println!(
                "| {name} | {} | {:.1} | {s:.1} | {f:.1} | {:.1} | {m:.1} | {} |",
                work[i].env_steps,
                work[i].products.flops() / 1e9,
                s + f,
                ratio(m, s + f)
            );
        }
        let floor_total: f64 = floor.iter().map(|(s, f)| s + f).sum();
        let measured = median(totals.clone());
        println!(
            "| **agent** | | | | | **{floor_total:.1}** | **{measured:.1}** | **{}** |\n",
            ratio(measured, floor_total)
        );
        summary.push((id, floor_total, measured, totals));
    }
    println!("## Summary\n");
    println!("| task | floor s | measured s (runs) | median | ratio |");
    println!("|---|---|---|---|---|");
    let (mut floor_h, mut measured_h) = (0.0, 0.0);
    for (id, floor, measured, totals) in &summary {
        println!(
            "| {id} | {floor:.1} | {} | {measured:.1} | {} |",
            totals
                .iter()
                .map(|t| format!("{t:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
            ratio(*measured, *floor)
        );
        // The action-type study: per seed 4 ε and the constant control, and a baseline.
        let agents = if learning {
            ACTION_TYPE
                .iter()
                .find(|(t, _)| t == *id)
                .map_or(5.0, |(_, seeds)| *seeds)
                * 6.0
        } else {
            AGENTS_PER_TASK
        };
        floor_h += floor * agents / 3600.0;
        measured_h += measured * agents / 3600.0;
    }
    if learning {
        println!(
            "\nThe action-type study (per seed 4 ε, the constant control and the baseline, each \
             counted at the PbRL agent's cost; seeds: {}): {measured_h:.2} core-hours measured, \
             {floor_h:.2} at the floor ({}); ≈ {:.2} h of wall time on 2 cores.",
            ACTION_TYPE
                .iter()
                .map(|(t, n)| format!("{t} {n}"))
                .collect::<Vec<_>>()
                .join(", "),
            ratio(measured_h, floor_h),
            measured_h / 2.0
        );
        return;
    }
    let paper =
        summary.len() == PAPER_TASKS && summary.iter().zip(&TASKS).all(|(s, t)| *s.0 == t.0);
    println!(
        "\n{} ({AGENTS_PER_TASK} agents per task at these costs, the paper's grid: 4 ε × 10 seeds \
         and 10 baselines): {measured_h:.2} core-hours measured, {floor_h:.2} at the floor ({}); \
         ≈ {:.2} h of wall time on 2 cores.",
        if paper {
            "The paper study"
        } else {
            "A study of these tasks"
        },
        ratio(measured_h, floor_h),
        measured_h / 2.0
    );
}

fn ratio(measured: f64, floor: f64) -> String {
    if floor > 0.0 {
        format!("{:.2}", measured / floor)
    } else {
        "–".into()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Runs the pending cells through `pbrl run`, `jobs` at a time, each single-threaded.
fn run_all(pending: Vec<(&str, &str, PathBuf)>, jobs: usize, learning: bool) {
    let pbrl = env!("CARGO_BIN_EXE_pbrl");
    let total = pending.len();
    let start = Instant::now();
    let mut queue = pending.into_iter();
    let mut running: Vec<(String, Child)> = Vec::new();
    let mut done = 0;
    loop {
        while running.len() < jobs {
            let Some((id, file, run)) = queue.next() else {
                break;
            };
            std::fs::create_dir_all(&run).expect("create the run directory");
            let log = std::fs::File::create(run.join("log.txt")).expect("create log.txt");
            let child = Command::new(pbrl)
                .args(["run", "--task"])
                .arg(repo().join("configs/tasks").join(file))
                .args(["--seed", "0", "--epsilon", "0", "--out"])
                .arg(&run)
                .args(if learning {
                    &["--protocol", "learning"][..]
                } else {
                    &[]
                })
                .stdout(log.try_clone().expect("log"))
                .stderr(log)
                .stdin(Stdio::null())
                .spawn()
                .expect("start pbrl run");
            eprintln!(
                "[{:>5.0} s] started {id} {}",
                start.elapsed().as_secs_f64(),
                run.display()
            );
            running.push((format!("{id} {}", run.display()), child));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        running.retain_mut(|(name, child)| match child.try_wait().expect("wait") {
            None => true,
            Some(status) => {
                assert!(status.success(), "{name} failed: see its log.txt");
                done += 1;
                eprintln!(
                    "[{:>5.0} s] {done}/{total} done: {name}",
                    start.elapsed().as_secs_f64()
                );
                false
            }
        });
    }
}

/// Seconds per call of `f`, over at least `budget` and 3 calls.
fn per_call(budget: Duration, mut f: impl FnMut()) -> f64 {
    let start = Instant::now();
    let mut n = 0u64;
    while n < 3 || start.elapsed() < budget {
        f();
        n += 1;
    }
    start.elapsed().as_secs_f64() / n as f64
}

/// The best of 5 rounds of `[m, k] · [k, n]` in float32, row-major, through `gemm` exactly as
/// `burn-flex` calls it (no parallelism).
fn product_secs(p: Product) -> f64 {
    let lhs: Vec<f32> = (0..p.m * p.k).map(|i| (i % 7) as f32 * 0.1).collect();
    let rhs: Vec<f32> = (0..p.k * p.n).map(|i| (i % 5) as f32 * 0.1).collect();
    let mut dst = vec![0f32; p.m * p.n];
    let budget = Duration::from_millis(8);
    (0..5)
        .map(|_| per_call(budget, || gemm_f32(p, &lhs, &rhs, &mut dst)))
        .fold(f64::INFINITY, f64::min)
}

/// `dst = lhs · rhs` (row-major, `[m, k] · [k, n]`) with `gemm`, the matrix kernel of Burn's
/// `flex` backend; unsafe because `gemm` takes raw pointers and strides.
#[allow(unsafe_code)]
fn gemm_f32(p: Product, lhs: &[f32], rhs: &[f32], dst: &mut [f32]) {
    assert!(lhs.len() == p.m * p.k && rhs.len() == p.k * p.n && dst.len() == p.m * p.n);
    // SAFETY: the three slices hold exactly m·k, k·n and m·n elements (checked above), laid
    // out row-major with the strides given; `dst` does not alias the inputs (&mut).
    unsafe {
        gemm::gemm(
            p.m,
            p.n,
            p.k,
            dst.as_mut_ptr(),
            1,
            p.n as isize,
            false,
            lhs.as_ptr(),
            1,
            p.k as isize,
            rhs.as_ptr(),
            1,
            p.n as isize,
            0.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
    std::hint::black_box(&dst);
}

/// Seconds per call of `step` on `env`, over 200,000 uniformly random actions drawn in
/// advance, resetting (untimed) whenever `step` says the episode would end.
fn timed<E: Env>(env: &mut E, mut step: impl FnMut(&mut E, &Action) -> bool) -> f64 {
    let mut rng = StdRng::seed_from_u64(0);
    let actions: Vec<Action> = (0..200_000)
        .map(|_| env.action_space().sample(&mut rng))
        .collect();
    env.reset(Some(0));
    let mut secs = 0.0;
    for a in &actions {
        let t = Instant::now();
        let ended = step(env, a);
        secs += t.elapsed().as_secs_f64();
        if ended {
            env.reset(None);
        }
    }
    secs / actions.len() as f64
}

/// The simulator's seconds per environment step of task `id` alone: the classic-control and
/// LunarLander step function (for LunarLander, Box2D's world step with the lander's logic
/// around it); MuJoCo's calls of one step (`MujocoEnv::simulate`).
fn sim_secs_per_step(id: &str) -> f64 {
    fn gym_step<E: Env>(env: &mut E, a: &Action) -> bool {
        let s = env.step(a);
        s.terminated || s.truncated
    }
    let task = match id {
        "CartPole-v1" => return timed(&mut CartPole::new(), gym_step),
        "Acrobot-v1" => return timed(&mut Acrobot::new(), gym_step),
        "Pendulum-v1" => return timed(&mut Pendulum::new(), gym_step),
        // The 1000-step time limit, as the task's episodes have it.
        "LunarLander-v3" | "LunarLanderContinuous-v3" => {
            return timed(
                &mut TimeLimit::new(make(id).expect("registered"), 1000),
                gym_step,
            );
        }
        "InvertedPendulum-v4" => MujocoTask::InvertedPendulum,
        "HalfCheetah-v4" => MujocoTask::HalfCheetah,
        "Swimmer-v4" => MujocoTask::Swimmer,
        "Reacher-v4" => MujocoTask::Reacher,
        other => panic!("no simulator price for {other}"),
    };
    let limit = if task == MujocoTask::Reacher {
        50
    } else {
        1000
    };
    let mut env = MujocoEnv::new(task).expect("model loads");
    let mut k = 0usize;
    timed(&mut env, |env, a| {
        let Action::Continuous(ctrl) = a else {
            unreachable!("MuJoCo tasks act continuously")
        };
        env.simulate(ctrl);
        k += 1;
        // Where Gymnasium's episode would end: the pole past 0.2 rad (InvertedPendulum), or
        // the time limit (Reacher 50 steps, the others 1000).
        let fallen = task == MujocoTask::InvertedPendulum && env.state()[1].abs() > 0.2;
        if fallen || k == limit {
            k = 0;
            return true;
        }
        false
    })
}
