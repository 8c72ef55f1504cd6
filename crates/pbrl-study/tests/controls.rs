//! A study's `controls`: PPO on an untrained reward model and on a constant reward, as cells of
//! their own beside the ε grid, run by a sweep and shown by the report; bad values refused
//! with an error naming the key.

use pbrl_reward::OutputScale;
use pbrl_study::cell::midpoint;
use pbrl_study::config::{CellReward, load_study, to_toml};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod common;
use common::{cell_dirs, scratch_study, sweep_ok};

const PBRL: &str = env!("CARGO_BIN_EXE_pbrl");

/// A scratch directory with a tiny CartPole `task.toml` and a paper-protocol `study.toml`
/// (§6.6 on) ending in `extra`.
fn setup(name: &str, extra: &str) -> PathBuf {
    scratch_study(
        "controls",
        name,
        &format!(
            "name = \"c\"\nprotocol = \"paper\"\ntasks = [\"task.toml\"]\nseeds = [0]\n\
             baseline = false\n{extra}"
        ),
    )
}

fn error(d: &Path) -> String {
    format!("{:#}", load_study(&d.join("study.toml")).unwrap_err())
}

#[test]
fn controls_are_cells_of_their_own_and_leave_the_grid_unchanged() {
    let d = setup(
        "cells",
        "epsilons = [0.0, 0.5]\ncontrols = [\"untrained\", \"constant\"]\n",
    );
    let study = load_study(&d.join("study.toml")).unwrap();
    let dirs = cell_dirs(&study);
    assert_eq!(
        dirs,
        [
            "CartPole-v1/eps-0/seed-0",
            "CartPole-v1/eps-0.5/seed-0",
            "CartPole-v1/untrained/seed-0",
            "CartPole-v1/constant/seed-0",
        ]
    );
    // The grid's cells are what a study without controls gives, and say nothing of a reward.
    let plain = setup("plain", "epsilons = [0.0, 0.5]\n");
    let grid = load_study(&plain.join("study.toml")).unwrap();
    for (a, b) in study.cells.iter().zip(&grid.cells) {
        let (ta, tb) = (to_toml(a).unwrap(), to_toml(b).unwrap());
        assert_eq!(
            ta.replace("name = \"c\"", ""),
            tb.replace("name = \"c\"", "")
        );
        assert!(!ta.contains("reward = "), "{ta}");
    }
    // A control trains on an environment of its own: its own unit of work, not the seed
    // group's (§6.6 chains the two ε cells).
    for c in &study.cells[2..] {
        assert!(!c.quirks.shared_training_env && c.continues.is_none() && !c.baseline);
        assert!(
            to_toml(c)
                .unwrap()
                .contains(&format!("reward = \"{}\"", c.reward.name()))
        );
    }
    assert_eq!(study.units().len(), 3, "one seed group and two controls");
}

#[test]
fn the_constant_is_the_middle_of_the_output_range() {
    assert_eq!(midpoint(OutputScale::Sigmoid { min: 0.0, max: 1.0 }), 0.5);
    assert_eq!(
        midpoint(OutputScale::Sigmoid {
            min: -10.0,
            max: 10.0
        }),
        0.0
    );
    assert_eq!(midpoint(OutputScale::NegSigmoid), -0.5);
}

/// Under the learning protocol (r̂ standardised) the constant control pays 0, the standardised
/// reward's mean, whatever the model's range; under the clean protocol the range's middle
/// (CartPole's sigmoid [0, 1]: 0.5). Read from what the agent was paid (`reward.csv`).
#[test]
fn under_a_standardised_reward_the_constant_control_pays_zero() {
    use pbrl_study::cell::{constant_reward, run_cell};
    use pbrl_study::config::{CellSpec, LearningTable, Protocol};
    use pbrl_study::task::TaskConfig;
    let scale = OutputScale::Sigmoid { min: 0.0, max: 1.0 };
    assert_eq!(constant_reward(scale, false), 0.5);
    assert_eq!(constant_reward(scale, true), 0.0);
    assert_eq!(constant_reward(OutputScale::NegSigmoid, true), 0.0);
    let (device, _) = pbrl_nn::select_device(None).unwrap();
    let paid = |protocol: Protocol| {
        let mut task = TaskConfig::paper("CartPole-v1").unwrap();
        if protocol == Protocol::Learning {
            LearningTable {
                pairs_per_round: 2,
                label_budget: 2,
                ..LearningTable::default()
            }
            .apply(&mut task)
            .unwrap();
        } else {
            task.outer_iterations = 1;
        }
        task.ppo_iterations = 1;
        task.ppo.num_steps = 32;
        task.ppo.num_minibatches = 2;
        task.ppo.update_epochs = 1;
        task.eval_episodes = 1;
        let mut spec = CellSpec::new(task, 0, 0.0, protocol);
        spec.reward = CellReward::Constant;
        let r = run_cell(&spec, None, &device, &mut |_: &str| {}).unwrap();
        let csv = String::from_utf8(r.learner.reward.expect("reward.csv").csv).unwrap();
        let row: Vec<String> = csv
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .map(String::from)
            .collect();
        // reward_mean, reward_std
        (
            row[3].parse::<f64>().unwrap(),
            row[4].parse::<f64>().unwrap(),
        )
    };
    assert_eq!(paid(Protocol::Clean), (0.5, 0.0));
    assert_eq!(paid(Protocol::Learning), (0.0, 0.0));
}

#[test]
fn a_sweep_runs_the_controls_and_the_report_shows_them() {
    let d = setup(
        "sweep",
        "epsilons = [0.0]\ncontrols = [\"untrained\", \"constant\"]\n",
    );
    let out = d.join("out");
    let run = || sweep_ok(&d, &out, &["--jobs", "2", "--plot"]);
    let log = run();
    // Its progress names the controls, not an ε they do not have.
    for c in [
        "CartPole-v1 untrained seed 0",
        "CartPole-v1 constant seed 0",
    ] {
        assert!(log.contains(c), "the sweep's output lacks {c:?}:\n{log}");
    }
    let cells = out.join("cells/CartPole-v1");
    let ppo = |c: &str| std::fs::read(cells.join(c).join("ppo.csv")).unwrap();
    for c in ["eps-0/seed-0", "untrained/seed-0", "constant/seed-0"] {
        assert!(cells.join(c).join("DONE").is_file(), "{c} not done");
    }
    // `pbrl status` reads the local sweep's units.
    let st = Command::new(PBRL).arg("status").arg(&out).output().unwrap();
    let st = String::from_utf8_lossy(&st.stdout).to_string();
    assert!(
        st.contains("3 units of work: 3 done, 0 running, 0 failed, 0 missing"),
        "{st}"
    );
    // A control collects no pairs: its outer.csv holds no row (the learned cell's two).
    let rows = |c: &str| {
        let outer = std::fs::read_to_string(cells.join(c).join("outer.csv")).unwrap();
        outer.lines().count().saturating_sub(1)
    };
    assert_eq!(rows("eps-0/seed-0"), 2);
    assert_eq!((rows("untrained/seed-0"), rows("constant/seed-0")), (0, 0));
    // The three rewards train three different agents.
    let (learned, untrained, constant) = (
        ppo("eps-0/seed-0"),
        ppo("untrained/seed-0"),
        ppo("constant/seed-0"),
    );
    assert_ne!(learned, untrained);
    assert_ne!(untrained, constant);
    assert_ne!(learned, constant);
    // Deterministic: the same study in a fresh directory gives the same bytes.
    std::fs::rename(&out, d.join("first")).unwrap();
    run();
    assert_eq!(
        std::fs::read(d.join("first/cells/CartPole-v1/constant/seed-0/ppo.csv")).unwrap(),
        constant
    );
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for s in [
        "PPO on an untrained reward model",
        "PPO on a constant reward",
    ] {
        assert!(md.contains(s), "results.md lacks {s}:\n{md}");
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert!(csv.contains("CartPole-v1,untrained,") && csv.contains("CartPole-v1,constant,"));
    // `pbrl compare` draws two directories side by side, and names a malformed argument.
    let compare = |args: &[&str]| {
        Command::new(PBRL)
            .arg("compare")
            .args(args)
            .arg("--out")
            .arg(d.join("cmp"))
            .output()
            .unwrap()
    };
    let first = format!("first={}", d.join("first").display());
    let again = format!("again={}", out.display());
    let o = compare(&[&first, &again]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["compare.png", "compare.svg"] {
        assert!(
            d.join("cmp").join(f).metadata().unwrap().len() > 1000,
            "{f}"
        );
    }
    // Its tables: a row per task and series with each directory's median, and a row per task
    // and series testing the difference from the first; two runs of one study differ by
    // exactly nothing (a shift of 0, every arrangement of the ranks as extreme: p = 1).
    let md = std::fs::read_to_string(d.join("cmp/compare.md")).unwrap();
    assert!(md.contains("| task | series | first | again |"), "{md}");
    for series in [
        "ε = 0",
        "PPO on an untrained reward model",
        "PPO on a constant reward",
    ] {
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| CartPole-v1 | {series}: again − first |")))
            .unwrap_or_else(|| panic!("compare.md lacks {series}:\n{md}"));
        assert!(
            row.contains("| 0.0 ") && row.contains("| 1.000 |") && !row.contains("above"),
            "{row}"
        );
    }
    let o = compare(&[out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("LABEL=DIR"));
}

#[test]
fn bad_controls_are_errors_naming_the_key() {
    let d = setup("learned", "epsilons = [0.0]\ncontrols = [\"learned\"]\n");
    assert!(error(&d).contains("controls"), "{}", error(&d));
    let d = setup(
        "twice",
        "epsilons = [0.0]\ncontrols = [\"constant\", \"constant\"]\n",
    );
    assert!(error(&d).contains("listed twice"), "{}", error(&d));
    let d = setup("unknown", "epsilons = [0.0]\ncontrols = [\"random\"]\n");
    assert!(error(&d).contains("random"), "{}", error(&d));
    let d = setup("none", "epsilons = []\n");
    assert!(error(&d).contains("epsilons or controls"), "{}", error(&d));
    // Controls alone are a study.
    let d = setup("alone", "epsilons = []\ncontrols = [\"constant\"]\n");
    let s = load_study(&d.join("study.toml")).unwrap();
    assert_eq!(s.cells.len(), 1);
    assert_eq!(s.cells[0].reward, CellReward::Constant);
}

#[test]
fn the_reward_probe_measures_the_model_before_and_after_its_first_round() {
    let d = setup("probe", "epsilons = [0.0]\n");
    let probe = |task: &str| {
        Command::new(PBRL)
            .args(["probe-reward"])
            .arg(d.join("study.toml"))
            .args(["--task", task])
            .output()
            .unwrap()
    };
    let o = probe("CartPole-v1");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    let row = |model: &str| -> Vec<f64> {
        let line = table
            .lines()
            .find(|l| l.starts_with(&format!("| 0 | {model} |")))
            .unwrap_or_else(|| panic!("no {model} row:\n{table}"));
        line.split('|')
            .skip(3)
            .filter_map(|x| x.trim().parse().ok())
            .collect()
    };
    let (before, after) = (row("untrained"), row("after round 1"));
    assert_eq!(
        before.len(),
        8,
        "min, 10 %, median, 90 %, max, std, near an end, elsewhere"
    );
    // CartPole's scaled output is a sigmoid: in [0, 1], ordered quantiles, varying by state.
    for r in [&before, &after] {
        assert!(r[0] >= 0.0 && r[4] <= 1.0 && r.windows(2).take(4).all(|w| w[0] <= w[1]));
        assert!(r[5] > 0.0, "{r:?}");
        // A random policy's CartPole episodes end within 50 steps: both means exist, inside
        // the range.
        assert!(
            r[6] >= r[0] && r[6] <= r[4] && r[7] >= r[0] && r[7] <= r[4],
            "{r:?}"
        );
    }
    assert_ne!(before, after, "the first round trains the model");
    // The same streams: the same table every time.
    assert_eq!(
        String::from_utf8(probe("CartPole-v1").stdout).unwrap(),
        table
    );
    let o = probe("Pong-v5");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("\"Pong-v5\""));
    let o = Command::new(PBRL)
        .args(["probe-reward"])
        .arg(d.join("study.toml"))
        .args(["--task", "CartPole-v1", "--epsilon", "0.3"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("ε = 0.3"));
}

#[test]
fn the_published_reward_probes_are_what_the_probe_computes() {
    // Each table in docs/results/probes/ is `pbrl probe-reward configs/studies/STUDY.toml
    // --task TASK --epsilon E` for the study, task and ε its first line names; its seed-0 rows,
    // recomputed.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut tables: Vec<_> = std::fs::read_dir(root.join("docs/results/probes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    tables.sort();
    assert!(!tables.is_empty());
    // Each table's probe is a process of its own: they all start first and run side by side
    // (each is single-threaded; run one after another they were over a minute of the suite).
    let probes: Vec<_> = tables
        .iter()
        .map(|table| {
            let published = std::fs::read_to_string(table).unwrap();
            let head = published.lines().next().unwrap().to_string();
            let inner = head
                .split_once("pairs (")
                .and_then(|(_, r)| r.split_once(')'))
                .unwrap_or_else(|| panic!("{}: no (task, ε, study) in {head:?}", table.display()))
                .0
                .to_string();
            let fields: Vec<&str> = inner.split(", ").collect();
            let [task, eps, study] = fields[..] else {
                panic!("{}: {inner:?}", table.display())
            };
            let eps = eps.strip_prefix("ε = ").unwrap();
            let study = study.strip_prefix("study ").unwrap();
            let child = Command::new(PBRL)
                .arg("probe-reward")
                .arg(root.join(format!("configs/studies/{study}.toml")))
                .args(["--task", task, "--epsilon", eps, "--seeds", "0"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            (table, published, head, child)
        })
        .collect();
    for (table, published, head, child) in probes {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = |t: &str| -> Vec<String> {
            t.lines()
                .filter(|l| l.starts_with("| 0 |"))
                .map(String::from)
                .collect()
        };
        let now = String::from_utf8(o.stdout).unwrap();
        assert_eq!(
            now.lines().next(),
            Some(head.as_str()),
            "{}",
            table.display()
        );
        assert_eq!(rows(&now).len(), 2);
        assert_eq!(rows(&now), rows(&published), "{}", table.display());
    }
}
